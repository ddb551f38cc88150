#include "worker/controllers/dean/ofu.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

// The secular equation g(lambda) = eps: g is decreasing, and 1/sqrt(g) is nearly linear in
// lambda (exactly so for one eigenvalue), so Newton on it converges in a few steps; the bracket
// keeps every step safe. Stop when g is within kProjRelTol of eps (a few thousand ulps: the
// projection then lies on the boundary to that precision), or the bracket has collapsed.
constexpr double kProjRelTol = 1e-12;
constexpr double kBracketRelTol = 1e-15;
// Newton converges quadratically; bisection, the fallback, gains a bit per step: 200 steps
// exhaust a double's range.
constexpr int kMaxRootIters = 200;
// Doubling the upper end from 1: g(lambda) ~ 1/lambda^2, so 2^1100 exceeds any double range.
constexpr int kMaxBracketDoublings = 1100;
// The radial pull-in: tr(D V D') has rounding error ~d^2 ulp; 1e-14 covers it for d <= 72,
// and a second pass can only be needed after a pathological first.
constexpr int kMaxShrinks = 3;
constexpr double kShrinkRelTol = 1e-14;

// The descent solves a DARE and a Lyapunov equation at every iterate. For small n they are
// solved directly: X = F X F' + W as the n^2 x n^2 linear system (I - F (x) F) vec X = vec W,
// and the DARE by Newton-Kleinman (Hewer 1971) warm-started from the previous iterate's gain,
// which stabilises the next iterate (a step moves theta by ~step_size ||grad||). Beyond
// kMaxKroneckerN the n^2 x n^2 system costs more than the doubling solvers of riccati.h.
constexpr int kMaxKroneckerN = 8;
// Newton-Kleinman converges quadratically from a stabilising gain: a warm start 1e-2 away needs
// 3 Lyapunov solves (errors 1e-2, 1e-4, 1e-8). P(K) - P* is second order in K - K* (K*
// minimises P(K) in the PSD order) and the next gain's error is the square of this one's, so
// once the gain moves by less than kNewtonGainTol = 1e-7 (relative), P and the returned K are
// exact to ~1e-14 relative, the accuracy of SolveDare's doubling.
constexpr int kMaxNewtonSteps = 50;
constexpr double kNewtonGainTol = 1e-7;
// Accept the Newton solution when its DARE residual passes SolveDare's own acceptance test.
constexpr double kNewtonResidualTol = 1e-9;

// X = F X F' + W by the Kronecker system; false if it is singular. The n^2 x n^2 system lives
// on the stack (at most 64 x 64 doubles, 32 KiB): the descent calls this a few times per step.
bool KroneckerStein(const Mat& F, const Mat& W, Mat* X) {
  using KronMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0,
                                kMaxKroneckerN * kMaxKroneckerN, kMaxKroneckerN * kMaxKroneckerN>;
  using KronVec = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxKroneckerN * kMaxKroneckerN, 1>;
  const int n = static_cast<int>(F.rows());
  // vec(F X F') = (F (x) F) vec X (column-major vec): block (j, l) of F (x) F is F(j, l) F.
  KronMat M(n * n, n * n);
  for (int l = 0; l < n; ++l)
    for (int j = 0; j < n; ++j) M.block(n * j, n * l, n, n) = -F(j, l) * F;
  M.diagonal().array() += 1.0;
  const Eigen::PartialPivLU<KronMat> lu(M);
  const KronVec x = lu.solve(Eigen::Map<const Vec>(W.data(), n * n));
  if (!x.allFinite()) return false;
  *X = Eigen::Map<const Mat>(x.data(), n, n);
  *X = 0.5 * (*X + X->transpose());
  return true;
}

// X = F X F' + W, F Schur stable (the caller knows).
absl::StatusOr<Mat> StableStein(const Mat& F, const Mat& W) {
  if (F.rows() <= kMaxKroneckerN) {
    Mat X;
    if (KroneckerStein(F, W, &X)) return X;
  }
  return SolveDlyap(F, W);
}

// The DARE of (A, B, Q, R) by Newton-Kleinman from K0. False when K0 does not stabilise A + B K0
// or the iteration fails; the caller then uses SolveDare. REQUIRES: Q symmetric PD, so that
// M = Q + K'RK is PD and, by Lyapunov's theorem, a PD solution of P = A_c'P A_c + M certifies
// that A_c is Schur stable.
bool NewtonDare(const Mat& A, const Mat& B, const Mat& Q, const Mat& R, const Mat& K0,
                DareSolution* out) {
  if (A.rows() > kMaxKroneckerN) return false;
  Mat K = K0, K_next, P;
  for (int it = 0; it < kMaxNewtonSteps; ++it) {
    const Mat A_c = A + B * K;
    const Mat M = Q + K.transpose() * R * K;
    if (!KroneckerStein(A_c.transpose(), M, &P)) return false;  // P = A_c' P A_c + M
    if (Eigen::LLT<Mat>(P).info() != Eigen::Success) return false;  // A_c not stable
    const Mat BtP = B.transpose() * P;
    K_next = -(R + BtP * B).llt().solve(BtP * A);
    const bool converged = (K_next - K).norm() <= kNewtonGainTol * std::max(1.0, K.norm());
    K.swap(K_next);
    if (converged) {
      const Mat AtPB = A.transpose() * P * B;
      const Mat res = A.transpose() * P * A - P -
                      AtPB * (R + BtP * B).llt().solve(AtPB.transpose()) + Q;
      const double residual = res.norm() / std::max(1.0, P.norm());
      if (!(residual <= kNewtonResidualTol)) return false;
      out->P = std::move(P);
      out->K = std::move(K);
      out->iterations = it + 1;
      out->residual = residual;
      return true;
    }
  }
  return false;
}

bool IsPositiveDefinite(const Mat& S) {
  return Eigen::LLT<Mat>(0.5 * (S + S.transpose())).info() == Eigen::Success;
}

// Eq. (13) of Abeille & Lazaric (their ofu.gradient) closed-form; see the header.
Mat IK(const Mat& K) {
  const int n = static_cast<int>(K.cols()), m = static_cast<int>(K.rows());
  Mat out(n + m, n);
  out.topRows(n).setIdentity();
  out.bottomRows(m) = K;
  return out;
}

}  // namespace

absl::StatusOr<Mat> TracePGradient(const Mat& A, const Mat& B, const DareSolution& s) {
  const int n = static_cast<int>(A.rows());
  const Mat A_c = A + B * s.K;
  // L = A_c L A_c' + I; A_c is Schur stable because s is the stabilising DARE solution.
  AB_ASSIGN_OR_RETURN(Mat L, StableStein(A_c, Mat::Identity(n, n)));
  return Mat(2.0 * s.P * A_c * L * IK(s.K).transpose());
}

absl::StatusOr<Mat> TracePGradientPerEntry(const Mat& A, const Mat& B, const DareSolution& s) {
  const int n = static_cast<int>(A.rows()), m = static_cast<int>(B.cols());
  const Mat A_c = A + B * s.K;
  const Mat ik = IK(s.K);
  Mat grad(n, n + m);
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n + m; ++j) {
      Mat U = Mat::Zero(n, n + m);
      U(i, j) = 1.0;
      Mat target = A_c.transpose() * s.P * U * ik;
      target += Mat(target.transpose());
      // Their utils.solve_discrete_lyapunov(A_c, target): A_c' D A_c - D + target = 0.
      AB_ASSIGN_OR_RETURN(Mat D, SolveDlyap(A_c.transpose(), target));
      grad(i, j) = D.trace();
    }
  }
  return grad;
}

WeightedBallProjector::WeightedBallProjector(Mat c, const Mat& V, double eps)
    : c_(std::move(c)), V_(V), eps_(eps) {
  Eigen::SelfAdjointEigenSolver<Mat> es(0.5 * (V + V.transpose()));
  Qv_ = es.eigenvectors();
  w_ = es.eigenvalues();
}

double WeightedBallProjector::Distance2(const Mat& theta) const {
  const Mat D = theta - c_;
  return (D * V_ * D.transpose()).trace();
}

Mat WeightedBallProjector::Project(const Mat& M) const {
  const Mat D = M - c_;
  if ((D * V_ * D.transpose()).trace() <= eps_) return M;
  if (eps_ <= 0.0) return c_;
  const Mat DQ = D * Qv_;
  const Vec t = DQ.colwise().squaredNorm().transpose();
  auto g = [&](double lambda) {
    return (w_.array() * t.array() / (1.0 + lambda * w_.array()).square()).sum();
  };
  auto dg = [&](double lambda) {
    return (-2.0 * w_.array().square() * t.array() / (1.0 + lambda * w_.array()).cube()).sum();
  };
  double lo = 0.0, hi = 1.0;
  for (int k = 0; k < kMaxBracketDoublings && g(hi) > eps_; ++k) {
    lo = hi;
    hi *= 2.0;
  }
  double lambda = lo;
  const double inv_sqrt_eps = 1.0 / std::sqrt(eps_);
  for (int it = 0; it < kMaxRootIters; ++it) {
    const double gl = g(lambda);
    if (std::abs(gl - eps_) <= kProjRelTol * eps_) break;
    if (gl > eps_) {
      lo = lambda;
    } else {
      hi = lambda;
    }
    if (hi - lo <= kBracketRelTol * hi) break;
    // Newton on h(lambda) = g^{-1/2} - eps^{-1/2}: h' = -g'/(2 g^{3/2}).
    const double h = 1.0 / std::sqrt(gl) - inv_sqrt_eps;
    const double dh = -0.5 * dg(lambda) / (gl * std::sqrt(gl));
    double next = lambda - h / dh;
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    lambda = next;
  }
  // theta* = c + (M - c) Q diag(1 / (1 + lambda w)) Q'.
  Mat theta = c_ + DQ * (1.0 / (1.0 + lambda * w_.array())).matrix().asDiagonal() * Qv_.transpose();
  // lambda is the root to kProjRelTol, from either side, and g is evaluated in V's eigenbasis
  // while the consumers (ts's containment test, ofu's checks) evaluate tr(D V D') directly. Pull
  // the point in radially by that much so that it is feasible as they measure it.
  for (int k = 0; k < kMaxShrinks; ++k) {
    const double r = Distance2(theta);
    if (r <= eps_) break;
    theta = c_ + (std::sqrt(eps_ / r) * (1.0 - kShrinkRelTol)) * (theta - c_);
  }
  return theta;
}

absl::StatusOr<OfuSolution> OfuProjectedGradient(const Mat& theta_hat,
                                                 const WeightedBallProjector& ball, const Mat& Q,
                                                 const Mat& R, const OfuConfig& c) {
  const int n = static_cast<int>(theta_hat.rows());
  OfuSolution sol;
  sol.theta = theta_hat;
  AB_ASSIGN_OR_RETURN(
      sol.dare, SolveDare(theta_hat.leftCols(n), theta_hat.rightCols(theta_hat.cols() - n), Q, R));
  // Their function_value: tr P (no noise factor).
  double f_cur = sol.dare.P.trace();
  sol.f_start = f_cur;
  // Newton-Kleinman's certificate of stability needs Q PD (NewtonDare).
  const bool q_pd = IsPositiveDefinite(Q);
  bool stopped = false;
  int it = 0;
  for (; it < c.max_iters; ++it) {
    absl::StatusOr<Mat> grad =
        TracePGradient(sol.theta.leftCols(n), sol.theta.rightCols(sol.theta.cols() - n), sol.dare);
    if (!grad.ok()) {
      stopped = true;
      break;
    }
    const Mat next = ball.Project(sol.theta - c.step_size * *grad);
    const Mat A_next = next.leftCols(n), B_next = next.rightCols(next.cols() - n);
    absl::StatusOr<DareSolution> dn = DareSolution{};
    if (!q_pd || !NewtonDare(A_next, B_next, Q, R, sol.dare.K, &*dn))
      dn = SolveDare(A_next, B_next, Q, R);
    if (!dn.ok()) {  // their scipy call would raise here; we stop at the last good iterate
      stopped = true;
      break;
    }
    const double f_next = dn->P.trace();
    const double rel_decrease = (f_cur - f_next) / f_cur;
    if (std::abs(rel_decrease) <= c.rel_tol) {
      stopped = true;
      break;
    }
    sol.theta = next;
    sol.dare = *std::move(dn);
    f_cur = f_next;
  }
  sol.iterations = it;
  sol.hit_cap = !stopped;
  sol.f_end = f_cur;
  return sol;
}

absl::StatusOr<OfuConfig> MakeOfuConfig(const v1::OfuParams& p, const std::string& field) {
  OfuConfig c;
  auto positive = [&](bool has, double v, const char* name, double* out) -> absl::Status {
    if (!has) return absl::OkStatus();
    if (!std::isfinite(v) || v <= 0.0)
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".", name),
                        absl::StrCat("must be finite and > 0, got ", v));
    *out = v;
    return absl::OkStatus();
  };
  AB_RETURN_IF_ERROR(positive(p.has_reg(), p.reg(), "reg", &c.reg));
  AB_RETURN_IF_ERROR(positive(p.has_step_size(), p.step_size(), "step_size", &c.step_size));
  if (p.has_det_factor()) {
    if (!std::isfinite(p.det_factor()) || p.det_factor() < 1.0)
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".det_factor"),
                        absl::StrCat("must be finite and >= 1, got ", p.det_factor()));
    c.det_factor = p.det_factor();
  }
  if (p.has_rel_tol()) {
    if (!std::isfinite(p.rel_tol()) || p.rel_tol() < 0.0)
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".rel_tol"),
                        absl::StrCat("must be finite and >= 0, got ", p.rel_tol()));
    c.rel_tol = p.rel_tol();
  }
  // 10^4 descent steps per design is already far beyond their 100; more would only burn time.
  constexpr int64_t kMaxOfuIters = 10'000;
  if (p.has_max_iters()) {
    if (p.max_iters() < 1 || p.max_iters() > kMaxOfuIters)
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".max_iters"),
                        absl::StrCat("must be in [1, ", kMaxOfuIters, "], got ", p.max_iters()));
    c.max_iters = p.max_iters();
  }
  if (p.has_min_epoch_length()) {
    if (p.min_epoch_length() < 1)
      return FieldError(absl::StatusCode::kInvalidArgument,
                        absl::StrCat(field, ".min_epoch_length"),
                        absl::StrCat("must be >= 1, got ", p.min_epoch_length()));
    c.min_epoch_length = p.min_epoch_length();
  }
  return c;
}

OfuController::OfuController(const OfuConfig& c, ErrorBoundSource bounds, int n, int m, Mat Q,
                             Mat R)
    : DeanBoundedController(n, m, c.reg, std::move(bounds), std::move(Q), std::move(R)),
      config_(c),
      log_det_factor_(std::log(c.det_factor)) {}

absl::StatusOr<Mat> OfuController::Design(const RandomStream& rs, uint64_t step) {
  AB_ASSIGN_OR_RETURN(const BoundedEstimate be, EstimateWithBounds(rs, step, /*spectral=*/false));
  const RidgeEstimate& est = be.estimate;
  const WeightedBallProjector ball(est.theta, est.V_n, be.bounds.weighted);
  AB_ASSIGN_OR_RETURN(OfuSolution sol, OfuProjectedGradient(est.theta, ball, Q_, R_, config_));
  if (sol.hit_cap) ++counters_.max_iter_steps;
  return std::move(sol.dare.K);
}

bool OfuController::EpochEnds() const {
  // Their _should_terminate_epoch: >= min_epoch_time steps and det V > 2 det V_last (as logs).
  return within_ >= config_.min_epoch_length &&
         data_.LogDetV() > log_det_last_ + log_det_factor_;
}

void OfuController::OnEpochEnd() { log_det_last_ = data_.LogDetV(); }

}  // namespace alicebench
