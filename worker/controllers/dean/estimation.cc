#include "worker/controllers/dean/estimation.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"
#include "worker/common/field_error.h"
#include "worker/stats/stats.h"

namespace alicebench {
namespace {

// Caps of the bootstrap: 10 re-fits make the 0.9 quantile meaningless below; 1e5 re-fits of a
// 64-dimensional system per epoch would take longer than any experiment should.
constexpr int64_t kMinBootstrapSamples = 10;
constexpr int64_t kMaxBootstrapSamples = 100'000;
constexpr int kDefaultBootstrapSamples = 100;
constexpr double kDefaultBootstrapDelta = 0.05;

// Symmetric PSD square-root factor F with F F' = S (eigenvalues clamped at 0 against rounding).
Mat PsdFactor(const Mat& S) {
  Eigen::SelfAdjointEigenSolver<Mat> es(0.5 * (S + S.transpose()));
  return es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
}

}  // namespace

RidgeRegression::RidgeRegression(int n, int m, double reg) : n_(n), m_(m), reg_(reg) {
  Clear();
}

void RidgeRegression::Clear() {
  const int d = n_ + m_;
  count_ = 0;
  ZtZ_ = Mat::Zero(d, d);
  ZtY_ = Mat::Zero(d, n_);
  YtY_ = Mat::Zero(n_, n_);
  z_.resize(d);
}

void RidgeRegression::Add(const Vec& x, const Vec& u, const Vec& x_next) {
  z_.head(n_) = x;
  z_.tail(m_) = u;
  ZtZ_.noalias() += z_ * z_.transpose();
  ZtY_.noalias() += z_ * x_next.transpose();
  YtY_.noalias() += x_next * x_next.transpose();
  ++count_;
}

Mat RidgeRegression::V() const {
  Mat V = ZtZ_;
  V.diagonal().array() += reg_;
  return V;
}

double RidgeRegression::LogDetV() const {
  const Eigen::LLT<Mat> llt(V());
  if (llt.info() != Eigen::Success) return std::nan("");
  return 2.0 * llt.matrixL().toDenseMatrix().diagonal().array().log().sum();
}

absl::StatusOr<RidgeEstimate> RidgeRegression::Estimate() const {
  if (count_ == 0) return absl::FailedPreconditionError("ridge least squares: no data");
  RidgeEstimate est;
  est.V = V();
  const Eigen::LLT<Mat> llt(est.V);
  if (llt.info() != Eigen::Success || !est.V.allFinite())
    return absl::FailedPreconditionError("ridge least squares: V is not positive definite");
  // Their utils.solve_least_squares: Theta_hat = solve(X'X + reg I, X'Y)', X = [states inputs].
  est.theta = llt.solve(ZtY_).transpose();
  if (!est.theta.allFinite())
    return absl::FailedPreconditionError("ridge least squares: non-finite estimate");
  est.A_hat = est.theta.leftCols(n_);
  est.B_hat = est.theta.rightCols(m_);
  est.N = count_;
  // Their "emp_cov /= inputs.shape[0]  # normalize by T to improve numerics".
  est.V_n = est.V / static_cast<double>(count_);
  return est;
}

Mat RidgeRegression::ResidualCovariance(const RidgeEstimate& est) const {
  // E'E = Y'Y - theta Z'Y - (theta Z'Y)' + theta Z'Z theta'.
  const Mat thetaZtY = est.theta * ZtY_;
  Mat EtE = YtY_ - thetaZtY - thetaZtY.transpose() + est.theta * ZtZ_ * est.theta.transpose();
  const double dof = std::max<double>(1.0, static_cast<double>(count_ - (n_ + m_)));
  Mat S = 0.5 * (EtE + EtE.transpose()) / dof;
  Eigen::SelfAdjointEigenSolver<Mat> es(S);
  return es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).asDiagonal() *
         es.eigenvectors().transpose();
}

double SpectralNorm(const Mat& M) {
  if (M.size() == 0) return 0.0;
  // ||M||_2 = sqrt(lambda_max(M'M)) on the smaller Gram matrix.
  const Mat G = M.rows() < M.cols() ? Mat(M * M.transpose()) : Mat(M.transpose() * M);
  Eigen::SelfAdjointEigenSolver<Mat> es(G, Eigen::EigenvaluesOnly);
  return std::sqrt(std::max(0.0, es.eigenvalues().maxCoeff()));
}

ErrorBounds ErrorOracle::Of(const RidgeEstimate& est) const {
  const int n = static_cast<int>(A_.rows());
  Mat delta(est.theta.rows(), est.theta.cols());
  delta.leftCols(n) = est.A_hat - A_;
  delta.rightCols(B_.cols()) = est.B_hat - B_;
  ErrorBounds b;
  // Their adaptive.py: eps_A = np.linalg.norm(Ahat - A_star, ord=2), eps_B likewise.
  b.eps_A = SpectralNorm(delta.leftCols(n));
  b.eps_B = SpectralNorm(delta.rightCols(B_.cols()));
  // Their ofu.py / ts.py: actual_error = np.trace(delta.dot(emp_cov.dot(delta.T))).
  b.weighted = (delta * est.V_n * delta.transpose()).trace();
  return b;
}

ErrorBounds BootstrapErrorBounds(const RidgeRegression& data, const RidgeEstimate& est,
                                 const RandomStream& rs, uint64_t step, uint64_t slot_base,
                                 int samples, double delta, bool spectral) {
  const int n = data.n(), m = data.m(), d = n + m;
  const Mat F_G = PsdFactor(data.ZtZ());                    // F_G F_G' = Z'Z
  const Mat F_S = PsdFactor(data.ResidualCovariance(est));  // F_S F_S' = Sigma_hat
  const Eigen::LLT<Mat> V_llt(est.V);
  // theta* - theta_hat = -reg theta_hat V^{-1} + W*'Z V^{-1}: the ridge shrinkage of the
  // re-fit plus the noise term, with vec(Z'W*) ~ N(0, Sigma_hat (x) Z'Z) = F_G Xi F_S'.
  const Mat bias_t = -data.reg() * V_llt.solve(est.theta.transpose());  // d x n
  std::vector<double> eA, eB, ew;
  eA.reserve(samples);
  eB.reserve(samples);
  ew.reserve(samples);
  Vec xi(d * n);
  for (int b = 0; b < samples; ++b) {
    rs.Normals(step, &xi, slot_base + static_cast<uint64_t>(b));
    const Eigen::Map<const Mat> Xi(xi.data(), d, n);
    const Mat dt = V_llt.solve(F_G * Xi * F_S.transpose()) + bias_t;  // d x n, theta* - theta_hat transposed
    const Mat D = dt.transpose();
    ew.push_back((D * est.V_n * dt).trace());
    if (spectral) {
      eA.push_back(SpectralNorm(D.leftCols(n)));
      eB.push_back(SpectralNorm(D.rightCols(m)));
    }
  }
  auto quantile = [&](std::vector<double>& v) {
    if (v.empty()) return 0.0;
    std::sort(v.begin(), v.end());
    return stats::QuantileSorted(v, 1.0 - delta);
  };
  ErrorBounds out;
  out.weighted = quantile(ew);
  out.eps_A = quantile(eA);
  out.eps_B = quantile(eB);
  return out;
}

absl::StatusOr<ErrorBoundSource> ErrorBoundSource::Create(const v1::ErrorBoundParams& p,
                                                          const std::string& field,
                                                          std::optional<ErrorOracle> oracle) {
  ErrorBoundSource s;
  if (p.has_multiplier()) {
    if (!std::isfinite(p.multiplier()) || p.multiplier() <= 0.0)
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".multiplier"),
                        absl::StrCat("must be finite and > 0, got ", p.multiplier()));
    s.multiplier_ = p.multiplier();
  }
  if (IsOracle(p)) {
    if (p.has_bootstrap_samples() || p.has_bootstrap_delta())
      return FieldError(absl::StatusCode::kInvalidArgument, field,
                        "bootstrap_samples / bootstrap_delta need mode BOOTSTRAP");
    if (!oracle.has_value())
      return FieldError(absl::StatusCode::kInternal, field, "ORACLE mode without the true system");
    s.oracle_ = std::move(oracle);
    return s;
  }
  s.samples_ = kDefaultBootstrapSamples;
  if (p.has_bootstrap_samples()) {
    if (p.bootstrap_samples() < kMinBootstrapSamples ||
        p.bootstrap_samples() > kMaxBootstrapSamples)
      return FieldError(absl::StatusCode::kInvalidArgument,
                        absl::StrCat(field, ".bootstrap_samples"),
                        absl::StrCat("must be in [", kMinBootstrapSamples, ", ",
                                     kMaxBootstrapSamples, "], got ", p.bootstrap_samples()));
    s.samples_ = static_cast<int>(p.bootstrap_samples());
  }
  s.delta_ = kDefaultBootstrapDelta;
  if (p.has_bootstrap_delta()) {
    if (!(p.bootstrap_delta() > 0.0 && p.bootstrap_delta() < 1.0))
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".bootstrap_delta"),
                        absl::StrCat("must be in (0, 1), got ", p.bootstrap_delta()));
    s.delta_ = p.bootstrap_delta();
  }
  return s;
}

ErrorBounds ErrorBoundSource::Bounds(const RidgeRegression& data, const RidgeEstimate& est,
                                     const RandomStream& rs, uint64_t step, uint64_t slot_base,
                                     bool spectral) const {
  ErrorBounds b = oracle_.has_value()
                      ? oracle_->Of(est)
                      : BootstrapErrorBounds(data, est, rs, step, slot_base, samples_, delta_,
                                             spectral);
  // Their eps = actual_error_multiplier * actual_error (1 in the notebook).
  b.eps_A *= multiplier_;
  b.eps_B *= multiplier_;
  b.weighted *= multiplier_;
  return b;
}

}  // namespace alicebench
