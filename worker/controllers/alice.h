// Alice, the follow-the-leader controller of the paper (Section 3), exactly as SPEC section 3.
#ifndef ALICEBENCH_WORKER_CONTROLLERS_ALICE_H_
#define ALICEBENCH_WORKER_CONTROLLERS_ALICE_H_

#include <memory>
#include <vector>

#include "alicebench/v1/spec.pb.h"
#include "worker/controllers/controller.h"
#include "worker/linalg.h"
#include "worker/model/validate.h"
#include "worker/solvers/alice_solver.h"

namespace alicebench {

struct AliceConfig {
  double alpha = kAliceDefaultAlpha;    // Eq. (9) [k] constraint factor, in (1/gamma, 1)
  double lambda = kAliceDefaultLambda;  // weight of the lambda ||B K - B K_t|| term
  double gamma = kAliceDefaultGamma;    // dead band: ||x_t|| <= 3 gamma ||sigma||
  int64_t t_w = kAliceDefaultTw;        // warm-up steps with random actions
  int64_t t_c = kAliceDefaultTc;        // the hard constraint acts for t >= t_c
  double explore_scale = kAliceDefaultExploreScale;
  bool deadband_hold = false;  // HOLD: u_t = K_t x_t in the dead band; ZERO (paper): u_t = 0
  LambdaNorm norm = LambdaNorm::kFrobenius;
  Mat warmup_actions;  // t_w x m, or empty: random
  double eta = 1.0, beta = 1.0;
};

// The paper's defaults overridden by `p`; eta and beta from the cost (Q = eta I, R = beta I)
// unless given. REQUIRES: `p` passed ValidateSpec, which checks Alice's parameters (their
// ranges, and Q and R multiples of I where eta or beta are absent) in the order of the spec.
AliceConfig MakeAliceConfig(const v1::AliceParams& p, const Mat& Q, const Mat& R);

class AliceController final : public Controller {
 public:
  // Alice knows B, sigma (for her threshold), eta and beta; never A or w (SPEC section 3).
  AliceController(const AliceConfig& config, const Mat& B, const Vec& sigma);

  void Reset(const RandomStream& own) override;
  void Act(int64_t t, const Vec& x_t, Vec* u_t) override;
  void Observe(int64_t t, const Vec& x_next) override;

  const Mat& K() const { return K_; }  // K_t, the last solved gain

  // One row per solve of this trial: the step, the solver's status, and the step's
  // certificate (alice_solver.h): objective recomputed in long double, duality-gap bound,
  // relative KKT measure, certified 1/0.
  DesignLog design_log() const override;

 private:
  struct SolveRecord {
    int64_t t = 0;
    StepStatus status = StepStatus::kOptimal;
    int iterations = 0;
    bool constraint_active = false;
    double objective = 0.0, optimality_gap = 0.0, kkt_residual = 0.0;
    bool certified = false;
  };
  AliceConfig config_;
  Mat B_;
  double threshold_;  // 3 gamma ||sigma||_2
  AliceStepSolver solver_;
  AliceStepProblem problem_;  // holds S, Z, c (the sufficient statistics) between steps
  AliceStepSolution solution_;
  std::unique_ptr<RandomStream> own_;
  Mat K_;
  Vec x_t_, u_t_;    // this step's state and action
  Vec x_prev_;       // x_{t-1}
  Vec z_last_;       // z_t = x_t - B u_{t-1}
  std::vector<SolveRecord> solves_;  // this trial's; capacity kept across trials
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_CONTROLLERS_ALICE_H_
