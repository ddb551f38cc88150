#include "worker/controllers/alice.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "worker/model/proto_eigen.h"

namespace alicebench {

AliceConfig MakeAliceConfig(const v1::AliceParams& p, const Mat& Q, const Mat& R) {
  AliceConfig c;
  if (p.has_alpha()) c.alpha = p.alpha();
  if (p.has_lambda()) c.lambda = p.lambda();
  if (p.has_gamma()) c.gamma = p.gamma();
  if (p.has_t_w()) c.t_w = p.t_w();
  if (p.has_t_c()) c.t_c = p.t_c();
  if (p.has_explore_scale()) c.explore_scale = p.explore_scale();
  c.deadband_hold = p.deadband_action() == v1::AliceParams::HOLD;
  c.norm = p.lambda_norm() == v1::AliceParams::SPECTRAL ? LambdaNorm::kSpectral
                                                        : LambdaNorm::kFrobenius;
  if (p.has_warmup_actions()) c.warmup_actions = FromProto(p.warmup_actions());
  c.eta = p.has_eta() ? p.eta() : Q(0, 0);
  c.beta = p.has_beta() ? p.beta() : R(0, 0);
  return c;
}

AliceController::AliceController(const AliceConfig& config, const Mat& B, const Vec& sigma)
    : config_(config), B_(B), threshold_(3.0 * config.gamma * sigma.norm()), solver_(B) {
  const int n = static_cast<int>(B.rows()), m = static_cast<int>(B.cols());
  problem_.eta = config.eta;
  problem_.beta = config.beta;
  problem_.lambda = config.lambda;
  problem_.norm = config.norm;
  problem_.S = Mat::Zero(n, n);
  problem_.x_prev_in_S = true;  // Observe adds x_{t-1} x_{t-1}' before the step that uses it
  problem_.Z = Mat::Zero(n, n);
  problem_.K_prev = Mat::Zero(m, n);
  problem_.z_t = Vec::Zero(n);
  problem_.x_prev = Vec::Zero(n);
  solution_.K = Mat::Zero(m, n);
  K_ = Mat::Zero(m, n);
  x_t_ = Vec::Zero(n);
  u_t_ = Vec::Zero(m);
  x_prev_ = Vec::Zero(n);
  z_last_ = Vec::Zero(n);
}

void AliceController::Reset(const RandomStream& own) {
  own_ = std::make_unique<RandomStream>(own);
  counters_ = Counters{};
  problem_.S.setZero();
  problem_.Z.setZero();
  problem_.c = 0.0;
  problem_.s_terms = 0;
  solves_.clear();
  K_.setZero();  // K_0 = 0: the K_t of the lambda term before the first solve
}

void AliceController::Act(int64_t t, const Vec& x_t, Vec* u_t) {
  x_t_ = x_t;
  if (t < config_.t_w) {
    // Warm-up: "Alice takes a random action"; u_t ~ N(0, explore_scale^2 I) from her own
    // stream, or the spec's explicit actions (so an independent implementation can replay).
    if (config_.warmup_actions.size() > 0) {
      *u_t = config_.warmup_actions.row(t).transpose();
    } else {
      own_->Normals(static_cast<uint64_t>(t), u_t);
      *u_t *= config_.explore_scale;
    }
  } else if (x_t.norm() <= threshold_) {
    // Dead band ||x_t|| <= 3 gamma ||sigma||: K unchanged (SPEC section 3).
    ++counters_.deadband_steps;
    if (config_.deadband_hold) {
      u_t->noalias() = K_.lazyProduct(x_t);
    } else {
      u_t->setZero();
    }
  } else {
    // Eq. (9) [k]: K_{t+1} = argmin_K J_{1:t}(K) + lambda ||B K - B K_t||
    //              s.t. ||x_hat_t(K)|| <= alpha ||x_{t-1}|| when t >= t_c,
    // with x_hat_t(K) = z_t + B K x_{t-1} (Eq. (5) [xhat]).
    problem_.K_prev = K_;
    problem_.constrained = t >= config_.t_c;
    problem_.z_t = z_last_;
    problem_.x_prev = x_prev_;
    problem_.radius = config_.alpha * x_prev_.norm();
    solver_.Solve(problem_, &solution_);
    ++counters_.solver_calls;
    if (solution_.status == StepStatus::kInfeasible) ++counters_.infeasible_steps;
    if (solution_.status == StepStatus::kMaxIter) ++counters_.max_iter_steps;
    // Invalid input (non-finite statistics) leaves K_t as it was: counted as a fallback.
    if (solution_.status == StepStatus::kInvalidInput) ++counters_.fallbacks;
    solves_.push_back({t, solution_.status, solution_.iterations, solution_.constraint_active,
                       solution_.certified_objective, solution_.optimality_gap,
                       solution_.kkt_residual, solution_.certified});
    K_ = solution_.K;
    u_t->noalias() = K_.lazyProduct(x_t);  // Eq. (10) [u]: u_t = K_{t+1} x_t
  }
  u_t_ = *u_t;
}

void AliceController::Observe(int64_t /*t*/, const Vec& x_next) {
  // The pair i = t+1 of the sufficient statistics (SPEC section 3):
  // z_i = x_i - B u_{i-1};  S += x_{i-1} x_{i-1}',  Z += z_i x_{i-1}',  c += ||z_i||^2.
  z_last_ = x_next;
  z_last_.noalias() -= B_.lazyProduct(u_t_);
  problem_.S.noalias() += x_t_ * x_t_.transpose();
  problem_.Z.noalias() += z_last_ * x_t_.transpose();
  problem_.c += z_last_.squaredNorm();
  ++problem_.s_terms;  // one more product summed into S: its rounding bound (alice_solver.h)
  x_prev_ = x_t_;
}

Controller::DesignLog AliceController::design_log() const {
  DesignLog log;
  log.columns = {"step",      "status",         "iterations",   "constraint_active",
                 "objective", "optimality_gap", "kkt_residual", "certified"};
  for (const SolveRecord& r : solves_) {
    const char* status = r.status == StepStatus::kOptimal      ? "OPTIMAL"
                         : r.status == StepStatus::kInfeasible ? "INFEASIBLE"
                         : r.status == StepStatus::kMaxIter    ? "MAX_ITER"
                                                               : "INVALID_INPUT";
    log.rows.push_back({absl::StrCat(r.t), status, absl::StrCat(r.iterations),
                        r.constraint_active ? "1" : "0", absl::StrFormat("%.17g", r.objective),
                        absl::StrFormat("%.3g", r.optimality_gap),
                        absl::StrFormat("%.3g", r.kkt_residual), r.certified ? "1" : "0"});
  }
  return log;
}

}  // namespace alicebench
