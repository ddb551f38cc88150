// The per-step problem of Alice, Eq. (9) [k], solved exactly.
//
//   K_{t+1} = argmin_K  J_{1:t}(K) + lambda ||B K - B K_t||
//             s.t.      ||x_hat_t(K)||_2 <= alpha ||x_{t-1}||_2      (when `constrained`)
//
// with, from the sufficient statistics (SPEC section 3, Eqs. (5) [xhat], (7) [fhat], (8)):
//   J(K)       = eta/2 c + eta tr(Z' B K) + (eta + beta)/2 tr(K' B'B K S)
//   x_hat_t(K) = z_t + B K x_{t-1}
//
// J, the lambda term and the constraint depend on K only through Y = B K, so the solver works in
// the coordinates of range(B) and returns the minimum-norm K = B^+ Y. Edge cases (SPEC section 3):
//   - S singular: the minimum-norm minimiser (directions of null(S) are fixed by the lambda term
//     when lambda > 0, and are zero when lambda = 0).
//   - no K meets the constraint (x_{t-1} = 0, or z_t has a part outside range(B) longer than the
//     radius): the K of least ||x_hat_t(K)||, ties broken by the Eq. (9) objective; reported as
//     `infeasible`.
#ifndef ALICEBENCH_WORKER_SOLVERS_ALICE_SOLVER_H_
#define ALICEBENCH_WORKER_SOLVERS_ALICE_SOLVER_H_

#include <cstdint>
#include <memory>

#include "worker/linalg.h"

namespace alicebench {

enum class LambdaNorm { kFrobenius, kSpectral };

struct AliceStepProblem {
  // Sufficient statistics over i = 1..t: S = sum x_{i-1} x_{i-1}', Z = sum z_i x_{i-1}',
  // c = sum ||z_i||^2, z_i = x_i - B u_{i-1}.
  Mat S;  // n x n, symmetric PSD
  Mat Z;  // n x n
  double c = 0.0;
  double eta = 1.0;     // > 0
  double beta = 1.0;    // > 0
  double lambda = 0.0;  // >= 0
  LambdaNorm norm = LambdaNorm::kFrobenius;
  Mat K_prev;  // m x n: K_t, the last solved gain (0 before the first solve)
  bool constrained = false;
  Vec z_t;      // x_t - B u_{t-1}
  Vec x_prev;   // x_{t-1}
  double radius = 0.0;  // alpha ||x_{t-1}||_2
  // How many rank-one terms x x' were summed into S in double precision (0: S is exact data).
  // It sets the rank decision: an eigenvalue of S counts as 0 only when it is below the bound
  // on the rounding that summation can leave (docs/alice-solver.md R2), never for being small.
  int64_t s_terms = 0;
  // x_prev x_prev' is one of the terms of S (the controller's case): then S >= x x' exactly,
  // so along an eigenvector v of null(S) the curvature is at least (v'x)^2, which S's
  // rounding can hide once ||x|| is large. The solver and the certificate then read S as
  // S' = S + sum over null(S) of ((v'x)^2 - s_v)_+ v v' (within S's rounding of S), so that
  // such a direction does not meet the constraint "for free" (issue 10, diverging trials).
  bool x_prev_in_S = false;
};

enum class StepStatus {
  kOptimal,     // met the optimality conditions to kStepTolerance
  kInfeasible,  // closest-to-feasible point returned (counted by the caller)
  kMaxIter,     // iteration cap hit; the best iterate is returned (counted by the caller)
  kInvalidInput,  // a REQUIRES violation (shape, non-finite entry, eta/beta <= 0, lambda < 0):
                  // K = K_prev when that is usable, else 0; objective = +inf. Never NaN.
};

struct AliceStepSolution {
  Mat K;  // m x n
  StepStatus status = StepStatus::kOptimal;
  bool constraint_active = false;
  double objective = 0.0;       // J(K) + lambda ||B K - B K_t||
  double constraint_value = 0.0;  // ||x_hat_t(K)||_2
  int iterations = 0;
  // The optimality certificate (tests check it; the controller may ignore it). With Y = B K,
  // Delta = Y - B K_t and x = x_{t-1}, the solution satisfies
  //   B' (eta Z + (eta + beta) Y S + lambda Lambda + p x') = 0,
  //   Lambda in the subdifferential of ||.|| at Delta (Lambda = 0 when lambda = 0),
  // with p = nu x_hat_t(K), nu >= 0, nu (||x_hat|| - radius) = 0 on a feasible step (p = 0
  // when unconstrained), and p in range(B) on an infeasible one (the multiplier of
  // U'x_hat = 0, U a basis of range(B)).
  Mat norm_subgradient;       // Lambda, n x n
  Vec constraint_multiplier;  // p, n
  // The certificate every returned step carries, recomputed in long double from the returned
  // K and the problem's own data (S, Z, c, B), not from the solver's reduced coordinates:
  double certified_objective = 0.0;   // the Eq. (9) objective at K
  double certified_constraint = 0.0;  // ||x_hat_t(K)||_2
  // An upper bound on (objective at K) - (the true minimum), by Lagrangian duality at
  // (K, Lambda, p), valid for any K (so it also convicts a non-minimiser). With Lambda scaled
  // to dual norm <= 1 and p = nu x_hat (nu >= 0), on the feasible set the objective is at
  // least the convex quadratic
  //   q(Y') = J(Y') + lambda <Lambda, Y' - B K_t> + nu/2 (||x_hat(Y')||^2 - radius^2)
  // (on an infeasible step <p, x_hat(Y')>, which is 0 on the least-violation set), whose
  // minimum over Y' in range(B) is q(Y) - 1/2 sum_rows m H^+ m' with m the rows of U'M,
  // M = eta Z + (eta + beta) Y S + lambda Lambda + p x' (the stationarity matrix) and
  // H = (eta + beta) S + nu x x'. Hence
  //   gap = lambda (||Delta|| - <Lambda, Delta>) + nu/2 (radius^2 - ||x_hat||^2)
  //         + 1/2 sum_rows m H^+ m',
  // +inf when m has a part beyond rounding on a null direction of H.
  double optimality_gap = 0.0;
  // max((optimality_gap - its rounding floor)_+ / the objective's scale, infeasibility
  // ||x_hat|| / radius - 1 on a feasible step, dual norm of Lambda - 1): a relative measure, 0
  // at an exact minimiser. The floor, (eps st)^2 / (2 h_min) with st the size of the
  // stationarity terms and h_min H's least kept eigenvalue, is the gap a rounding-sized
  // stationarity residual implies (docs/alice-solver.md, "The certificate of every step").
  double kkt_residual = 0.0;
  bool certified = false;
};

// Set up once per (B, n): factorises B; Solve() then allocates nothing on the hot path.
class AliceStepSolver {
 public:
  explicit AliceStepSolver(const Mat& B);

  // REQUIRES: p's shapes match B (S, Z: n x n; K_prev: m x n; z_t, x_prev: n), entries finite,
  // eta, beta > 0, lambda >= 0 (else status kInvalidInput, never a crash).
  // `out` is reused across calls, so a trial's loop does not allocate on the FROBENIUS path
  // (SPECTRAL with lambda > 0 runs an interior-point method that allocates; it is not hot).
  void Solve(const AliceStepProblem& p, AliceStepSolution* out);

  // Recomputes s's certificate (certified_objective ... certified) for its K, norm_subgradient
  // and constraint_multiplier as given, with s->status saying whether the step was infeasible.
  // Solve() calls it on every step; tests call it on a perturbed or foreign K. Shapes must
  // match p's (else certified = false).
  void Certify(const AliceStepProblem& p, AliceStepSolution* s);

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_SOLVERS_ALICE_SOLVER_H_
