#include "worker/solvers/riccati.h"

#include <cmath>
#include <complex>
#include <string>

#include "absl/strings/str_cat.h"

namespace alicebench {
namespace {

// Relative asymmetry / negative-eigenvalue slack accepted in Q, R, W: inputs come from spec
// files written with ~16 significant digits, so anything beyond a few ulps is a real error.
constexpr double kSymmetryTol = 1e-10;
// PBH test: a mode counts as unstable when |lambda| >= 1 - kUnitCircleTol, and as uncontrollable
// when the smallest singular value of [A - lambda I, B] is below kRankTol times its scale.
// Marginal modes (|lambda| = 1 exactly) must be controllable for a stabilising solution.
constexpr double kUnitCircleTol = 1e-10;
constexpr double kRankTol = 1e-10;
// Doubling converges quadratically: the error after k steps is ~ rho(A + BK)^(2^k). 64 steps
// cover rho up to 1 - 1e-15; stop when the relative change is at the level of rounding.
constexpr int kMaxDoublingSteps = 64;
constexpr double kDoublingRelTol = 1e-14;
// A solution is accepted when the DARE residual is small relative to P; larger than the
// doubling tolerance because the residual accumulates the rounding of A'PA and the inverse.
constexpr double kResidualTol = 1e-9;

bool IsSymmetric(const Mat& M) {
  const double scale = std::max(1.0, M.norm());
  return (M - M.transpose()).norm() <= kSymmetryTol * scale;
}

double MinEigenvalue(const Mat& M) {
  Eigen::SelfAdjointEigenSolver<Mat> es(0.5 * (M + M.transpose()), Eigen::EigenvaluesOnly);
  return es.eigenvalues().minCoeff();
}

}  // namespace

double SpectralRadius(const Mat& A) {
  if (A.size() == 0) return 0.0;
  Eigen::EigenSolver<Mat> es(A, false);
  return es.eigenvalues().cwiseAbs().maxCoeff();
}

bool IsStabilizable(const Mat& A, const Mat& B) {
  const int n = static_cast<int>(A.rows());
  Eigen::EigenSolver<Mat> es(A, false);
  const double scale = std::max(1.0, std::max(A.norm(), B.norm()));
  for (int i = 0; i < n; ++i) {
    const std::complex<double> lambda = es.eigenvalues()(i);
    if (std::abs(lambda) < 1.0 - kUnitCircleTol) continue;
    Eigen::MatrixXcd M(n, n + B.cols());
    M.leftCols(n) = A.cast<std::complex<double>>();
    M.leftCols(n).diagonal().array() -= lambda;
    M.rightCols(B.cols()) = B.cast<std::complex<double>>();
    Eigen::JacobiSVD<Eigen::MatrixXcd> svd(M);
    if (svd.singularValues()(n - 1) <= kRankTol * scale) return false;
  }
  return true;
}

absl::StatusOr<DareSolution> SolveDare(const Mat& A, const Mat& B, const Mat& Q, const Mat& R) {
  const int n = static_cast<int>(A.rows());
  const int m = static_cast<int>(B.cols());
  if (A.cols() != n || B.rows() != n || Q.rows() != n || Q.cols() != n || R.rows() != m ||
      R.cols() != m) {
    return absl::InvalidArgumentError("DARE: inconsistent shapes");
  }
  if (!A.allFinite() || !B.allFinite() || !Q.allFinite() || !R.allFinite())
    return absl::InvalidArgumentError("DARE: non-finite input");
  if (!IsSymmetric(Q) || MinEigenvalue(Q) < -kSymmetryTol * std::max(1.0, Q.norm()))
    return absl::FailedPreconditionError("DARE: Q is not symmetric positive semidefinite");
  if (!IsSymmetric(R) || MinEigenvalue(R) <= 0.0)
    return absl::FailedPreconditionError("DARE: R is not symmetric positive definite");
  if (!IsStabilizable(A, B))
    return absl::FailedPreconditionError("(A, B) is not stabilisable");

  // Structure-preserving doubling (Chu, Fan, Lin 2005) on X = A' X (I + G X)^{-1} A + H with
  // G = B R^{-1} B', H = Q, which is the DARE above:
  //   A_{k+1} = A_k (I + G_k H_k)^{-1} A_k
  //   G_{k+1} = G_k + A_k (I + G_k H_k)^{-1} G_k A_k'
  //   H_{k+1} = H_k + A_k' H_k (I + G_k H_k)^{-1} A_k       -> P
  const Mat I = Mat::Identity(n, n);
  Mat Ak = A;
  Mat G = B * R.llt().solve(B.transpose());
  G = 0.5 * (G + G.transpose());
  Mat H = Q;
  int k = 0;
  bool converged = false;
  for (; k < kMaxDoublingSteps; ++k) {
    Eigen::PartialPivLU<Mat> lu(I + G * H);
    const Mat WinvA = lu.solve(Ak);  // (I + G H)^{-1} A_k
    const Mat WinvG = lu.solve(G);   // (I + G H)^{-1} G
    Mat H_next = H + Ak.transpose() * H * WinvA;
    Mat G_next = G + Ak * WinvG * Ak.transpose();
    Ak = Ak * WinvA;
    H_next = 0.5 * (H_next + H_next.transpose());
    G = 0.5 * (G_next + G_next.transpose());
    const double change = (H_next - H).norm();
    H = std::move(H_next);
    if (!H.allFinite()) break;
    if (change <= kDoublingRelTol * std::max(1.0, H.norm())) {
      converged = true;
      ++k;
      break;
    }
  }
  if (!converged) return absl::InternalError("DARE: doubling did not converge");

  DareSolution sol;
  sol.P = H;
  sol.iterations = k;
  const Mat BtP = B.transpose() * sol.P;
  const Eigen::LLT<Mat> S(R + BtP * B);
  sol.K = -S.solve(BtP * A);  // u = K x
  const Mat AtPB = A.transpose() * sol.P * B;
  const Mat residual =
      A.transpose() * sol.P * A - sol.P - AtPB * S.solve(AtPB.transpose()) + Q;
  sol.residual = residual.norm() / std::max(1.0, sol.P.norm());
  if (sol.residual > kResidualTol)
    return absl::InternalError(absl::StrCat("DARE: residual ", sol.residual, " too large"));
  if (SpectralRadius(A + B * sol.K) >= 1.0)
    return absl::FailedPreconditionError("DARE: no stabilising solution");
  return sol;
}

absl::StatusOr<Mat> SolveDlyap(const Mat& A, const Mat& W) {
  const int n = static_cast<int>(A.rows());
  if (A.cols() != n || W.rows() != n || W.cols() != n)
    return absl::InvalidArgumentError("DLYAP: inconsistent shapes");
  if (!A.allFinite() || !W.allFinite()) return absl::InvalidArgumentError("DLYAP: non-finite input");
  if (SpectralRadius(A) >= 1.0)
    return absl::FailedPreconditionError("DLYAP: A is not Schur stable");
  // Smith's doubling: X = sum_k A^k W A'^k, summed 2^k terms at a time.
  Mat X = W;
  Mat Ak = A;
  for (int k = 0; k < kMaxDoublingSteps; ++k) {
    const Mat term = Ak * X * Ak.transpose();
    X += term;
    Ak = Ak * Ak;
    if (term.norm() <= kDoublingRelTol * std::max(1.0, X.norm())) return X;
  }
  return absl::InternalError("DLYAP: doubling did not converge");
}

}  // namespace alicebench
