#include "worker/controllers/dean/dean_protocol.h"

#include <utility>

#include "worker/common/status_macros.h"

namespace alicebench {

DeanAdaptiveController::DeanAdaptiveController(int n, int m, double reg, Mat Q, Mat R)
    : n_(n), m_(m), Q_(std::move(Q)), R_(std::move(R)), data_(n, m, reg), x_t_(n), u_t_(m) {}

void DeanAdaptiveController::Reset(const RandomStream& own) {
  own_ = own;
  data_.Clear();
  has_K_ = false;
  K_ = Mat::Zero(m_, n_);
  epoch_ = 0;
  within_ = 0;
  counters_ = Counters{};
}

void DeanAdaptiveController::Prime(const PriorData& prior) {
  Vec x(n_), u(m_), x_next(n_);
  for (int64_t s = 0; s < prior.length(); ++s) {
    x = prior.X.row(s).transpose();
    u = prior.U.row(s).transpose();
    x_next = prior.X_next.row(s).transpose();
    data_.Add(x, u, x_next);
  }
  // Their prime(): the design on the prime's data (epoch 0 starts; _epoch_idx stays 0).
  OnEpochEnd();
  Redesign(prior.stream, prior.design_step);
}

void DeanAdaptiveController::Act(int64_t t, const Vec& x_t, Vec* u_t) {
  Feedback(t, x_t, u_t);
  Explore(t, u_t);
  x_t_ = x_t;
  u_t_ = *u_t;
}

void DeanAdaptiveController::Observe(int64_t t, const Vec& x_next) {
  // Their step(): record the transition, count it, then test the epoch's end.
  data_.Add(x_t_, u_t_, x_next);
  ++within_;
  if (EpochEnds()) {
    OnEpochEnd();
    Redesign(own_, static_cast<uint64_t>(t));
    ++epoch_;
    within_ = 0;
    ++counters_.epochs;
  }
}

void DeanAdaptiveController::Redesign(const RandomStream& rs, uint64_t step) {
  ++counters_.solver_calls;
  absl::StatusOr<Mat> K = Design(rs, step);
  if (K.ok()) {
    K_ = *std::move(K);
    has_K_ = true;
  } else {
    // Their code raises (and the notebook drops the trial); we keep the current controller and
    // count it. Without any controller the trial ends ALGORITHM_FAILED (failed()).
    ++counters_.fallbacks;
  }
}

DeanBoundedController::DeanBoundedController(int n, int m, double reg, ErrorBoundSource bounds,
                                             Mat Q, Mat R)
    : DeanAdaptiveController(n, m, reg, std::move(Q), std::move(R)), bounds_(std::move(bounds)) {}

absl::StatusOr<DeanBoundedController::BoundedEstimate> DeanBoundedController::EstimateWithBounds(
    const RandomStream& rs, uint64_t step, bool spectral) const {
  AB_ASSIGN_OR_RETURN(RidgeEstimate est, data_.Estimate());
  const ErrorBounds eb = bounds_.Bounds(data_, est, rs, step, kBootstrapSlotBase, spectral);
  return BoundedEstimate{std::move(est), eb};
}

}  // namespace alicebench
