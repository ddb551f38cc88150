// The protocol of Dean et al. 2018's regret comparison (SPEC section 4) and the epoch loop its
// adaptive baselines share.
//
// Their notebook (notebooks/regret_comparison.ipynb): K_init = dlqr(A, B, 1e-3 I, I) on the true
// system; a "prime" rollout of 100 steps from x = 0 with u = K_init x + 1.0 N(0, I) whose data
// every method keeps; the state is then reset to x = 0 and the regret starts. With
// prime_fixed=True every trial replays the same prime (one seed, 45727): SHARED here.
//
// Their sign is ours: utils.dlqr returns K = -(B'PB + R)^{-1} B'PA and the methods play
// u = K.dot(x), i.e. u = K x. No conversion is needed anywhere in the Dean baselines.
#ifndef ALICEBENCH_WORKER_CONTROLLERS_DEAN_DEAN_PROTOCOL_H_
#define ALICEBENCH_WORKER_CONTROLLERS_DEAN_DEAN_PROTOCOL_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "worker/controllers/controller.h"
#include "worker/controllers/dean/estimation.h"
#include "worker/experiment/experiment.h"
#include "worker/linalg.h"
#include "worker/model/rng.h"

namespace alicebench {

// The prime rollout's own random stream (never an algorithm's: labels hash with FNV-1a, a
// collision with this constant has probability 2^-64).
inline constexpr uint64_t kPrimeStream = 0x7072696d65ULL;  // "prime"
// The trial key of a SHARED prime (no trial index uses it: trials < 2^63).
inline constexpr uint64_t kSharedPrimeTrial = ~uint64_t{0};
// Slots of the prime stream at each prime step s.
inline constexpr uint64_t kPrimeExcitationSlot = 0;
inline constexpr uint64_t kPrimeNoiseSlot = 1;

// Slots of an algorithm's randomness at one step (RandomStream: a slot is a 32-bit block range,
// so every range below stays under 2^32 and never overlaps another).
inline constexpr uint64_t kExploreSlot = 0;           // nominal's exploration at step t
inline constexpr uint64_t kBootstrapSlotBase = 1;     // bootstrap re-fit b: slot 1 + b (< 2^17)
inline constexpr uint64_t kSamplingSlotBase = 1ULL << 24;  // TS try k: slots base + 2k, 2k + 1
inline constexpr int64_t kMaxSamplingTries = 1'000'000;    // keeps base + 2 tries < 2^32

// The prime's transitions, handed to Controller::Prime before t = 0.
struct PriorData {
  Mat X;       // L x n: x_s
  Mat U;       // L x m: u_s
  Mat X_next;  // L x n: x_{s+1}
  // Randomness for a design made on the prior data alone. Their notebook draws it from the
  // prime's generator, so with a SHARED prime every trial starts from the same design; we keep
  // that: this is the prime stream, at step `design_step` (after the rollout's steps).
  RandomStream stream{0, 0, kPrimeStream};
  uint64_t design_step = 0;
  int64_t length() const { return X.rows(); }
};

// The validated protocol of an experiment with K_init designed for each of its schedules.
class PrimePlan {
 public:
  // Validates spec().protocol() (InvalidArgument naming "protocol.<field>") and designs K_init
  // on A_0 of every schedule of `e` (its dynamics must be built). nullptr when the spec has no
  // protocol, or a prime of length 0.
  static absl::StatusOr<std::shared_ptr<const PrimePlan>> Create(const Experiment& e);

  int64_t length() const { return length_; }
  double excitation() const { return excitation_; }
  bool shared() const { return shared_; }
  // The trial starts from the prime's last state instead of the experiment's x_0.
  bool continues() const { return continue_; }
  const Mat& K_init(int dynamics) const { return K_init_[dynamics]; }

  // The prime of `trial` on schedule `dynamics`: x_0 = 0,
  //   u_s = K_init x_s + excitation g_s,  x_{s+1} = A_0 x_s + B u_s + diag(sigma) h_s,
  // g, h standard normal from the prime stream (their AdaptiveMethod.prime), or the explicit
  // draws of the spec.
  void Run(int dynamics, int64_t trial, PriorData* out) const;

 private:
  PrimePlan() = default;
  int64_t length_ = 0;
  double excitation_ = 1.0;
  bool shared_ = true;
  bool continue_ = false;
  uint64_t seed_ = 0;
  Mat B_;
  Vec sigma_;
  Mat excitation_draws_, noise_draws_;  // explicit g_s, h_s (rows), or empty
  std::vector<Mat> A0_;      // per schedule
  std::vector<Mat> K_init_;  // per schedule
};

// The checks every Dean baseline's factory makes: the experiment runs the protocol with a
// prime (their methods start from the prime's estimate). InvalidArgument naming `field`.
absl::Status RequirePrime(const Experiment& e, const std::string& field);
// The oracle of algorithm `algorithm`'s true system, for ORACLE error bounds. InvalidArgument
// when its A_t varies (the true error of one estimate is then not defined).
absl::StatusOr<ErrorOracle> MakeErrorOracle(const Experiment& e, int algorithm,
                                            const std::string& field);
// The error-bound source of a Dean baseline from its `error_bound` parameters (`field` is the
// algorithm's parameter message, e.g. "algorithms[2].ofu"): the oracle above for ORACLE.
absl::StatusOr<ErrorBoundSource> MakeErrorBoundSource(const Experiment& e, int algorithm,
                                                      const v1::ErrorBoundParams& p,
                                                      const std::string& field);
// The information contract of a Dean baseline: it estimates A and B (knows neither), knows the
// cost, and gets the prime's data, which a stabilising K_init designed on the true system made
// (knows_K_init). With ORACLE error bounds it knows the true error.
v1::InformationContract DeanContract(bool oracle_error);

// Their AdaptiveMethod: the data of the prime and of every step, the current gain, and the
// epoch loop. After each step: add (x_t, u_t, x_{t+1}); if the epoch ends, OnEpochEnd() and a
// new design from all data so far. The prime's design starts epoch 0.
class DeanAdaptiveController : public Controller {
 public:
  void Reset(const RandomStream& own) override;
  void Prime(const PriorData& prior) override;
  void Act(int64_t t, const Vec& x_t, Vec* u_t) override;
  void Observe(int64_t t, const Vec& x_next) override;
  // No gain at all (the prime's design failed, or no prime was run): the trial cannot go on.
  bool failed() const override { return !has_K_; }

  int64_t epoch() const { return epoch_; }
  const Mat& K() const { return K_; }

 protected:
  DeanAdaptiveController(int n, int m, double reg, Mat Q, Mat R);

  // A new gain from data_ (u = K x); draws, if any, from (rs, step, slots >= 1). An error
  // keeps the current gain (counted as a fallback).
  virtual absl::StatusOr<Mat> Design(const RandomStream& rs, uint64_t step) = 0;
  // Whether the epoch ends after the step just observed (within_ steps into epoch_).
  virtual bool EpochEnds() const = 0;
  // Called before the design at an epoch end, and after the prime's data (before its design).
  virtual void OnEpochEnd() {}
  // Exploration added to K x_t at step t (none by default).
  virtual void Explore(int64_t /*t*/, Vec* /*u_t*/) {}
  // The feedback part of u_t, before Explore: u = K x by default. sls_fir overrides it with
  // its dynamic controller (worker/solvers/sls_synthesis.h).
  virtual void Feedback(int64_t /*t*/, const Vec& x_t, Vec* u_t) { u_t->noalias() = K_ * x_t; }

  const int n_, m_;
  const Mat Q_, R_;
  RidgeRegression data_;
  RandomStream own_{0, 0, 0};
  Mat K_;
  bool has_K_ = false;
  int64_t epoch_ = 0;   // their _epoch_idx
  int64_t within_ = 0;  // their _iteration_within_epoch_idx

 private:
  void Redesign(const RandomStream& rs, uint64_t step);
  Vec x_t_, u_t_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_CONTROLLERS_DEAN_DEAN_PROTOCOL_H_
