// Optimism in the face of uncertainty: Dean et al.'s OFUStrategy (SPEC section 4), the
// algorithm of Abbasi-Yadkori & Szepesvari (2011) as their python/ofu.py implements it.
//
// At each epoch end (and after the prime):
//   theta_hat = [A_hat B_hat] (ridge), V_n = (Z'Z + reg I) / N,
//   eps = multiplier * error,  error = tr((theta_hat - theta) V_n (theta_hat - theta)')  (oracle)
//   C = { theta : tr((theta - theta_hat) V_n (theta - theta_hat)') <= eps }
//   theta_ofu ~ argmin_{theta in C} tr P(theta)   by projected gradient from theta_hat
//   K = LQR gain of theta_ofu; u = K x, no exploration.
// A new epoch starts once >= 10 steps have passed and det V > 2 det V_last.
#ifndef ALICEBENCH_WORKER_CONTROLLERS_DEAN_OFU_H_
#define ALICEBENCH_WORKER_CONTROLLERS_DEAN_OFU_H_

#include <cstdint>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "worker/controllers/dean/dean_protocol.h"
#include "worker/controllers/dean/estimation.h"
#include "worker/solvers/riccati.h"

namespace alicebench {

// d tr P(theta) / d theta (n x (n+m)) at theta = [A B] with the DARE solution `s` of (A, B, Q, R).
// Their gradient (ofu.py, Eq. (13) of Abeille & Lazaric 2017) solves, for every entry U = e_i e_j',
//   D_U = A_c' D_U A_c + A_c' P U [I; K] + (A_c' P U [I; K])',  A_c = A + B K,
// and takes tr D_U (K held at its optimum: the envelope theorem). Summing the Lyapunov series,
//   tr D_U = 2 tr(A_c' P U [I; K] L),  L = A_c L A_c' + I,
// so the whole gradient is 2 P A_c L [I, K'] from one Lyapunov solve.
absl::StatusOr<Mat> TracePGradient(const Mat& A, const Mat& B, const DareSolution& s);
// The same by one Lyapunov solve per entry, as theirs (the cross-check in tests).
// TracePGradient solves its Lyapunov equation as the n^2 x n^2 Kronecker system for n <= 8
// (ofu.cc); this route uses riccati.h's SolveDlyap, so the two also cross-check the solvers.
absl::StatusOr<Mat> TracePGradientPerEntry(const Mat& A, const Mat& B, const DareSolution& s);

// Euclidean (Frobenius) projection onto C = { theta : tr((theta - c) V (theta - c)') <= eps }.
// Outside C the projection is c + (M - c)(I + lambda V)^{-1} with lambda > 0 the root of
//   g(lambda) = sum_k w_k t_k / (1 + lambda w_k)^2 = eps,   V = Q diag(w) Q',  t = col norms^2 of
//   (M - c) Q,
// found by a safeguarded Newton iteration on 1/sqrt(g) - 1/sqrt(eps) inside a doubling bracket
// (their utils.project_weighted_ball uses brentq on g), then pulled in radially by the last-bit
// rounding so that tr((theta - c) V (theta - c)') <= eps holds as Distance2 computes it.
class WeightedBallProjector {
 public:
  // REQUIRES: V symmetric PD (n+m) x (n+m), c n x (n+m), eps >= 0.
  WeightedBallProjector(Mat c, const Mat& V, double eps);
  Mat Project(const Mat& M) const;
  // tr((theta - c) V (theta - c)').
  double Distance2(const Mat& theta) const;
  double eps() const { return eps_; }

 private:
  Mat c_, V_, Qv_;
  Vec w_;
  double eps_;
};

struct OfuSolution {
  Mat theta;     // the optimistic [A B]
  DareSolution dare;  // its LQR solution
  int iterations = 0;
  bool hit_cap = false;  // max_iters without the relative-decrease stop
  double f_start = 0.0;  // tr P(theta_hat)
  double f_end = 0.0;    // tr P(theta)
};

struct OfuConfig {
  double reg = kDefaultRidge;
  double step_size = 0.01;
  int64_t max_iters = 100;
  double rel_tol = 1e-6;
  int64_t min_epoch_length = 10;
  double det_factor = 2.0;
};

// Their ofu_pgd (num_restarts = 0): from theta_hat, theta <- Proj(theta - step grad tr P);
// stop when |relative decrease| <= rel_tol (keeping the iterate before that step) or after
// max_iters. An iterate where the DARE has no stabilising solution ends the descent at the
// previous iterate. FailedPrecondition when theta_hat itself has none.
absl::StatusOr<OfuSolution> OfuProjectedGradient(const Mat& theta_hat,
                                                 const WeightedBallProjector& ball, const Mat& Q,
                                                 const Mat& R, const OfuConfig& c);

absl::StatusOr<OfuConfig> MakeOfuConfig(const v1::OfuParams& p, const std::string& field);

class OfuController final : public DeanBoundedController {
 public:
  OfuController(const OfuConfig& c, ErrorBoundSource bounds, int n, int m, Mat Q, Mat R);

 protected:
  absl::StatusOr<Mat> Design(const RandomStream& rs, uint64_t step) override;
  bool EpochEnds() const override;
  void OnEpochEnd() override;

 private:
  OfuConfig config_;
  double log_det_last_ = 0.0;
  double log_det_factor_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_CONTROLLERS_DEAN_OFU_H_
