// The prime rollout of the Dean protocol (spec.protocol, SPEC section 4): validated once per
// experiment, with K_init designed for each of its schedules, and run before t = 0 of a trial.
// What the baselines receive from it is PriorData (worker/controllers/dean/dean_protocol.h).
#ifndef ALICEBENCH_WORKER_EXPERIMENT_PRIME_H_
#define ALICEBENCH_WORKER_EXPERIMENT_PRIME_H_

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "worker/controllers/dean/dean_protocol.h"
#include "worker/experiment/experiment.h"
#include "worker/linalg.h"

namespace alicebench {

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
  std::vector<Mat> A0_;                 // per schedule
  std::vector<Mat> K_init_;             // per schedule
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_EXPERIMENT_PRIME_H_
