// The protocol of Dean et al. 2018's regret comparison (SPEC section 4) as its baselines see it:
// the prime's data, the random-stream slots, and the epoch loop they share. The prime rollout
// itself is worker/experiment/prime.h.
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

// The prime's transitions (PrimePlan::Run), handed to Controller::Prime before t = 0.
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
  // its dynamic controller (worker/controllers/dean/sls.h).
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

// The baselines that design from the estimate and the size of its error (ofu, ts, sls_fir,
// sls_cl) share this prologue of every design: the ridge estimate on all data so far, then its
// error bounds from the algorithm's ErrorBoundSource.
class DeanBoundedController : public DeanAdaptiveController {
 protected:
  DeanBoundedController(int n, int m, double reg, ErrorBoundSource bounds, Mat Q, Mat R);

  struct BoundedEstimate {
    RidgeEstimate estimate;
    ErrorBounds bounds;
  };
  // The estimate's error (RidgeRegression::Estimate) when there is none. Bootstrap draws come
  // from (rs, step, slots from kBootstrapSlotBase); `spectral` as ErrorBoundSource::Bounds.
  absl::StatusOr<BoundedEstimate> EstimateWithBounds(const RandomStream& rs, uint64_t step,
                                                     bool spectral) const;

 private:
  ErrorBoundSource bounds_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_CONTROLLERS_DEAN_DEAN_PROTOCOL_H_
