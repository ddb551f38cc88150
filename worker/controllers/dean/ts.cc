#include "worker/controllers/dean/ts.h"

#include <cmath>
#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"
#include "worker/solvers/riccati.h"

namespace alicebench {
namespace {

// Their utils.pd_inv_sqrt: assert (w >= 1e-8).all() before inverting the square root.
constexpr double kMinEigenvalue = 1e-8;

}  // namespace

EllipsoidSampler::EllipsoidSampler(Mat center, const Mat& V, double eps)
    : c_(std::move(center)), V_(V), eps_(eps) {
  Eigen::SelfAdjointEigenSolver<Mat> es(0.5 * (V + V.transpose()));
  if (es.info() != Eigen::Success || !(es.eigenvalues().minCoeff() >= kMinEigenvalue) ||
      !std::isfinite(eps) || eps < 0.0) {
    ok_ = false;
    return;
  }
  V_inv_sqrt_ = es.eigenvectors() * es.eigenvalues().cwiseSqrt().cwiseInverse().asDiagonal() *
                es.eigenvectors().transpose();
}

double EllipsoidSampler::Distance2(const Mat& theta) const {
  const Mat D = theta - c_;
  return (D * V_ * D.transpose()).trace();
}

std::optional<Mat> EllipsoidSampler::Draw(const RandomStream& rs, uint64_t step,
                                          uint64_t slot_base, int64_t max_tries,
                                          int64_t* tries) const {
  const int rows = static_cast<int>(c_.rows()), cols = static_cast<int>(c_.cols());
  const double d = static_cast<double>(rows) * cols;
  Vec g(rows * cols);
  const double sqrt_eps = std::sqrt(eps_);
  for (int64_t k = 0; k < max_tries; ++k) {
    const uint64_t slot = slot_base + 2 * static_cast<uint64_t>(k);
    rs.Normals(step, &g, slot);
    const double u = rs.Uniform(step, 0, slot + 1);
    const double norm = g.norm();
    if (!(norm > 0.0)) continue;
    // Uniform in the unit ball: a uniform direction times a radius with CDF r^d.
    const Eigen::Map<const Mat> eta(g.data(), rows, cols);
    const Mat theta = c_ + (sqrt_eps * std::pow(u, 1.0 / d) / norm) * eta * V_inv_sqrt_;
    // Their is_contained_in_confidence_set.
    if (Distance2(theta) <= eps_) {
      if (tries != nullptr) *tries = k + 1;
      return theta;
    }
  }
  if (tries != nullptr) *tries = max_tries;
  return std::nullopt;
}

absl::StatusOr<TsConfig> MakeTsConfig(const v1::TsParams& p, const std::string& field) {
  TsConfig c;
  if (p.has_reg()) {
    if (!std::isfinite(p.reg()) || p.reg() <= 0.0)
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".reg"),
                        absl::StrCat("must be finite and > 0, got ", p.reg()));
    c.reg = p.reg();
  }
  if (p.has_det_factor()) {
    if (!std::isfinite(p.det_factor()) || p.det_factor() < 1.0)
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".det_factor"),
                        absl::StrCat("must be finite and >= 1, got ", p.det_factor()));
    c.det_factor = p.det_factor();
  }
  if (p.has_min_epoch_length()) {
    if (p.min_epoch_length() < 1)
      return FieldError(absl::StatusCode::kInvalidArgument,
                        absl::StrCat(field, ".min_epoch_length"),
                        absl::StrCat("must be >= 1, got ", p.min_epoch_length()));
    c.min_epoch_length = p.min_epoch_length();
  }
  if (p.has_tau()) c.tau = p.tau();
  // Their assert: "make tau larger, or min_epoch_time smaller".
  if (c.tau <= c.min_epoch_length)
    return FieldError(
        absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".tau"),
        absl::StrCat("must exceed min_epoch_length (", c.min_epoch_length, "), got ", c.tau));
  if (p.has_max_tries()) {
    if (p.max_tries() < 1 || p.max_tries() > kMaxSamplingTries)
      return FieldError(
          absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".max_tries"),
          absl::StrCat("must be in [1, ", kMaxSamplingTries, "], got ", p.max_tries()));
    c.max_tries = p.max_tries();
  }
  return c;
}

TsController::TsController(const TsConfig& c, ErrorBoundSource bounds, int n, int m, Mat Q, Mat R)
    : DeanBoundedController(n, m, c.reg, std::move(bounds), std::move(Q), std::move(R)),
      config_(c),
      log_det_factor_(std::log(c.det_factor)) {}

absl::StatusOr<Mat> TsController::Design(const RandomStream& rs, uint64_t step) {
  AB_ASSIGN_OR_RETURN(const BoundedEstimate be, EstimateWithBounds(rs, step, /*spectral=*/false));
  const EllipsoidSampler sampler(be.estimate.theta, be.estimate.V_n, be.bounds.weighted);
  if (!sampler.ok())
    return absl::FailedPreconditionError("ts: V_n not positive definite enough for V_n^{-1/2}");
  std::optional<Mat> theta = sampler.Draw(rs, step, kSamplingSlotBase, config_.max_tries);
  if (!theta.has_value()) {
    ++counters_.max_iter_steps;
    return absl::FailedPreconditionError("ts: rejection sampling exhausted max_tries");
  }
  AB_ASSIGN_OR_RETURN(DareSolution dare,
                      SolveDare(theta->leftCols(n_), theta->rightCols(m_), Q_, R_));
  return std::move(dare.K);
}

bool TsController::EpochEnds() const {
  // Their _should_terminate_epoch: not before more than min_epoch_time steps; then det V
  // doubled or the epoch reached tau.
  if (within_ <= config_.min_epoch_length) return false;
  return data_.LogDetV() > log_det_last_ + log_det_factor_ || within_ >= config_.tau;
}

void TsController::OnEpochEnd() { log_det_last_ = data_.LogDetV(); }

}  // namespace alicebench
