// The discrete algebraic Riccati equation and the discrete Lyapunov equation.
//
// DARE:  P = A'PA - A'PB (R + B'PB)^{-1} B'PA + Q,   K = -(R + B'PB)^{-1} B'PA   (u = K x)
// DLYAP: X = A X A' + W            (scipy.linalg.solve_discrete_lyapunov(A, W))
//
// Solved by the structure-preserving doubling algorithm (quadratic convergence, no eigenvector
// reordering, which Eigen lacks), then checked: P symmetric PSD, residual small, A + BK Schur
// stable. Tested against scipy.linalg.solve_discrete_are / solve_discrete_lyapunov.
#ifndef ALICEBENCH_WORKER_SOLVERS_RICCATI_H_
#define ALICEBENCH_WORKER_SOLVERS_RICCATI_H_

#include "absl/status/statusor.h"
#include "worker/linalg.h"

namespace alicebench {

struct DareSolution {
  Mat P;  // n x n, symmetric PSD
  Mat K;  // m x n, our sign: u = K x
  int iterations = 0;
  double residual = 0.0;  // ||DARE(P)||_F / max(1, ||P||_F)
};

// Prechecks: shapes, Q symmetric PSD, R symmetric PD, (A, B) stabilisable (PBH on the modes
// with |lambda| >= 1). FailedPrecondition naming what failed ("(A, B) is not stabilisable:
// mode 1.2 uncontrollable"); Internal when the iteration does not converge.
absl::StatusOr<DareSolution> SolveDare(const Mat& A, const Mat& B, const Mat& Q, const Mat& R);

// X = A X A' + W. REQUIRES: A Schur stable (FailedPrecondition otherwise), W symmetric.
absl::StatusOr<Mat> SolveDlyap(const Mat& A, const Mat& W);

// Spectral radius of A.
double SpectralRadius(const Mat& A);

// True when (A, B) is stabilisable (PBH test on every eigenvalue with |lambda| >= 1 - tol).
bool IsStabilizable(const Mat& A, const Mat& B);

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_SOLVERS_RICCATI_H_
