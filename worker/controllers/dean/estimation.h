// Ridge least squares of theta = [A B] and the size of its error (SPEC section 4), for the
// Dean et al. 2018 baselines (nominal, ofu, ts, sls_fir, sls_cl).
//
// Data z_s = (x_s, u_s) -> y_s = x_{s+1}, s over the prime rollout and every step so far.
//   V         = Z'Z + reg I                           ((n+m) x (n+m), their emp_cov)
//   theta_hat = ((V^{-1} Z'Y))'                       (n x (n+m), their solve_least_squares)
//   V_n       = V / N                                 (N data points; "normalise by T")
// kept as sufficient statistics (Z'Z, Z'Y, Y'Y), O((n+m)^2) per step whatever N is.
//
// Error bounds:
//   ORACLE     eps_A = ||A_hat - A||_2, eps_B = ||B_hat - B||_2,
//              weighted = tr((theta_hat - theta) V_n (theta_hat - theta)')   (their code; needs
//              the true A and B, so the contract says knows_true_error)
//   BOOTSTRAP  a fixed-design parametric bootstrap that needs neither A nor sigma: with the
//              regressors Z fixed, y*_s = theta_hat z_s + w*_s, w* ~ N(0, Sigma_hat) (the residual
//              covariance), re-fit theta*, and take the (1 - delta) quantile over the re-fits of
//              each error of theta* about theta_hat. Dean et al. 2017 (Alg. 2) re-simulates whole
//              rollouts instead; with one closed-loop trajectory we keep the observed regressors.
#ifndef ALICEBENCH_WORKER_CONTROLLERS_DEAN_ESTIMATION_H_
#define ALICEBENCH_WORKER_CONTROLLERS_DEAN_ESTIMATION_H_

#include <cstdint>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "alicebench/v1/spec.pb.h"
#include "worker/linalg.h"
#include "worker/model/rng.h"

namespace alicebench {

// Their reg = 1e-5 (every constructor in notebooks/regret_comparison.ipynb).
inline constexpr double kDefaultRidge = 1e-5;

struct RidgeEstimate {
  Mat theta;  // n x (n+m): [A_hat B_hat]
  Mat A_hat;  // n x n
  Mat B_hat;  // n x m
  Mat V;      // Z'Z + reg I
  Mat V_n;    // V / N
  int64_t N = 0;
};

class RidgeRegression {
 public:
  // REQUIRES: n >= 1, m >= 1, reg > 0.
  RidgeRegression(int n, int m, double reg);

  void Clear();
  // One transition x_next = A x + B u + w.
  void Add(const Vec& x, const Vec& u, const Vec& x_next);

  int n() const { return n_; }
  int m() const { return m_; }
  double reg() const { return reg_; }
  int64_t count() const { return count_; }
  const Mat& ZtZ() const { return ZtZ_; }
  const Mat& ZtY() const { return ZtY_; }
  const Mat& YtY() const { return YtY_; }
  // V = Z'Z + reg I.
  Mat V() const;
  // log det V (Cholesky; V is PD since reg > 0).
  double LogDetV() const;

  // theta_hat = (V^{-1} Z'Y)'. FailedPrecondition without data (N = 0) or when V is not
  // numerically PD (non-finite data).
  absl::StatusOr<RidgeEstimate> Estimate() const;

  // Residual covariance Sigma_hat = E'E / max(1, N - (n+m)), E = Y - Z theta_hat', from the
  // sufficient statistics (clamped to PSD against rounding).
  Mat ResidualCovariance(const RidgeEstimate& est) const;

 private:
  int n_, m_;
  double reg_;
  int64_t count_ = 0;
  Mat ZtZ_, ZtY_, YtY_;
  Vec z_;  // scratch
};

struct ErrorBounds {
  double eps_A = 0.0;     // ||A_hat - A||_2 (or its bootstrap quantile)
  double eps_B = 0.0;     // ||B_hat - B||_2
  double weighted = 0.0;  // tr((theta_hat - theta) V_n (theta_hat - theta)')
};

// The true errors of an estimate: holds the true system, so only oracle-informed algorithms
// get one (their information contract says knows_true_error).
class ErrorOracle {
 public:
  ErrorOracle(Mat A, Mat B) : A_(std::move(A)), B_(std::move(B)) {}
  ErrorBounds Of(const RidgeEstimate& est) const;

 private:
  Mat A_, B_;
};

// Spectral norm ||M||_2.
double SpectralNorm(const Mat& M);

// The fixed-design parametric bootstrap (see the file comment). Draw b uses
// rs.Normals(step, ., slot_base + b). `spectral` = false skips eps_A, eps_B (left 0), which
// ofu and ts do not use. REQUIRES: samples >= 1, 0 < delta < 1.
ErrorBounds BootstrapErrorBounds(const RidgeRegression& data, const RidgeEstimate& est,
                                 const RandomStream& rs, uint64_t step, uint64_t slot_base,
                                 int samples, double delta, bool spectral);

// One algorithm's error-bound source, from its ErrorBoundParams.
class ErrorBoundSource {
 public:
  // Checks the parameters; `field` names them in errors ("algorithms[2].ofu.error_bound").
  // `oracle` must be given for ORACLE mode (the factory builds it from the truth).
  static absl::StatusOr<ErrorBoundSource> Create(const v1::ErrorBoundParams& p,
                                                 const std::string& field,
                                                 std::optional<ErrorOracle> oracle);

  bool is_oracle() const { return oracle_.has_value(); }
  // The bounds times the multiplier. Bootstrap draws come from (rs, step, slots from slot_base).
  ErrorBounds Bounds(const RidgeRegression& data, const RidgeEstimate& est,
                     const RandomStream& rs, uint64_t step, uint64_t slot_base,
                     bool spectral) const;

 private:
  ErrorBoundSource() = default;
  std::optional<ErrorOracle> oracle_;
  double multiplier_ = 1.0;
  int samples_ = 100;
  double delta_ = 0.05;
};

// True when ContractFor should say knows_true_error for these parameters.
inline bool IsOracle(const v1::ErrorBoundParams& p) {
  return p.mode() != v1::ErrorBoundParams::BOOTSTRAP;
}

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_CONTROLLERS_DEAN_ESTIMATION_H_
