// A validated spec plus everything derived from it once per job: the A_t schedule, the DARE
// solution and J*, the comparator's gains, the checkpoint grid and the algorithm slots.
// Immutable and shared by every trial and thread.
#ifndef ALICEBENCH_WORKER_EXPERIMENT_EXPERIMENT_H_
#define ALICEBENCH_WORKER_EXPERIMENT_EXPERIMENT_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "alicebench/v1/spec.pb.h"
#include "worker/controllers/controller.h"
#include "worker/linalg.h"
#include "worker/model/dynamics.h"
#include "worker/model/rng.h"

namespace alicebench {

enum class Convention { kDean, kAlice };

class PrimePlan;  // worker/experiment/prime.h

struct AlgorithmSlot {
  std::string label;
  v1::AlgorithmSpec spec;
  v1::InformationContract contract;
  uint64_t stream_id = 0;  // the algorithm's own random stream, derived from its label
  int dynamics = 0;        // index into Experiment::dynamics(): its own schedule, or 0
  // A fresh controller of this algorithm, from the parameters Create checked once
  // (worker/experiment/algorithms.h). Valid while the experiment lives.
  std::function<std::unique_ptr<Controller>()> make_controller;
};

class Experiment {
 public:
  // Validates (ValidateSpec, then the protocol and every algorithm's own parameters) and
  // derives. InvalidArgument names the field, e.g. "system: (A, B) is not stabilisable" when an
  // LQR quantity is needed. With `prepare`, also
  // runs Prepare() and returns its error; without it, the work done is bounded by the size of
  // the spec (plus kMaxDriftWork / kMaxDriftBytes, checked, not paid): what a server does while
  // it answers a request.
  static absl::StatusOr<std::shared_ptr<const Experiment>> Create(const v1::ExperimentSpec& spec,
                                                                  bool prepare = true);

  // The per-step schedule of drifting dynamics (A_t and the tracking oracle's DARE per step),
  // computed once whichever thread calls first; later calls return the same status. Every
  // trial needs it: RunTrial, RunBlock and RunExperiment REQUIRE it to have succeeded. The
  // error names the field and the step, e.g. "system.schedule.D: A_t at t = 57: no LQR
  // comparator: ...". Thread-safe.
  absl::Status Prepare() const;

  const v1::ExperimentSpec& spec() const { return spec_; }
  int n() const { return n_; }
  int m() const { return m_; }
  int64_t horizon() const { return horizon_; }
  int64_t trials() const { return trials_; }
  uint64_t seed() const { return spec_.seed(); }
  Convention convention() const { return convention_; }
  const Mat& B() const { return B_; }
  const Mat& Q() const { return Q_; }
  const Mat& R() const { return R_; }
  const Vec& sigma() const { return sigma_; }
  double divergence_cap() const { return divergence_cap_; }

  // The experiment's schedule is dynamics(0); algorithms with their own `system` add more.
  const Dynamics& dynamics(int index) const { return dynamics_[index]; }
  const Dynamics& dynamics_of(int algorithm) const {
    return dynamics_[algorithms_[algorithm].dynamics];
  }
  int dynamics_count() const { return static_cast<int>(dynamics_.size()); }

  // Checkpoint steps k, ascending, 1 <= k <= T, always ending at T.
  const std::vector<int64_t>& checkpoints() const { return checkpoints_; }

  const std::vector<AlgorithmSlot>& algorithms() const { return algorithms_; }
  int FindAlgorithm(const std::string& label) const;  // -1 when absent

  // The environment's draws for a trial, from its stream (kEnvironmentStream), SPEC section 1:
  // x_0 at step 0, w_t at step t (1 <= t <= T). `x` and `w` must have size n.
  void DrawInitialState(const RandomStream& env, Vec* x) const;
  void DrawDisturbance(const RandomStream& env, int64_t t, Vec* w) const;

  // EXPLICIT disturbance: row t-1 is w_t. Empty otherwise.
  const Mat& explicit_w() const { return explicit_w_; }

  // The Dean protocol's prime rollout (spec.protocol, SPEC section 4), or nullptr when none.
  const PrimePlan* prime() const { return prime_.get(); }

 private:
  Experiment() = default;

  v1::ExperimentSpec spec_;
  int n_ = 0, m_ = 0;
  int64_t horizon_ = 0, trials_ = 0;
  Convention convention_ = Convention::kDean;
  Mat B_, Q_, R_;
  Vec sigma_;
  double divergence_cap_ = 1e12;
  // Prepare() fills A_, gain_ and index_ of the time-varying ones (nothing else), once.
  mutable std::vector<Dynamics> dynamics_;
  std::vector<int64_t> checkpoints_;
  std::vector<AlgorithmSlot> algorithms_;
  Mat explicit_w_;
  std::shared_ptr<const PrimePlan> prime_;
  // Prepare(): the per-step dynamics are written once, under the once_flag.
  mutable std::unique_ptr<std::once_flag> prepared_ = std::make_unique<std::once_flag>();
  mutable absl::Status prepare_status_;
  v1::Disturbance::Kind noise_kind_ = v1::Disturbance::GAUSSIAN;
  double dof_ = 0.0;
  double student_scale_ = 1.0;  // sqrt((dof-2)/dof): unit variance per coordinate
  bool x0_random_ = false;
  Vec x0_mean_;
  Mat x0_factor_;  // L with L L' = P0
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_EXPERIMENT_EXPERIMENT_H_
