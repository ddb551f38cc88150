// The robust designs of Dean, Mania, Matni, Recht and Tu, "Regret Bounds for Robust Adaptive
// Control of the Linear Quadratic Regulator" (NeurIPS 2018), as their public code
// (modestyachts/robust-adaptive-lqr, python/sls.py) poses them; SPEC section 4.
//
// Both take an estimate (A_hat, B_hat) with error bounds ||A - A_hat||_2 <= eps_A,
// ||B - B_hat||_2 <= eps_B and the cost (Q, R). Our sign throughout: u = K x. Their code uses
// the same sign (sls.py: "the K returned here is meant to be used as A + BK"; their dlqr returns
// K with A + BK stable), so nothing is converted.
//
// FIR system-level synthesis ("Robust" in their Figure 1), F = FIR length:
//   Phi_x(z) = sum_{k=1..F} Phi_x[k] z^-k,  Phi_u(z) = sum_{k=1..F} Phi_u[k] z^-k
//   minimise   h^2 = sum_k ||Q^1/2 Phi_x[k]||_F^2 + ||R^1/2 Phi_u[k]||_F^2      (H2 cost)
//   s.t.       Phi_x[1] = I,  Phi_x[k+1] = A_hat Phi_x[k] + B_hat Phi_u[k]  (k < F),
//              A_hat Phi_x[F] + B_hat Phi_u[F] = 0                             (achievability)
//              || [eps_A/sqrt(alpha) Phi_x ; eps_B/sqrt(1-alpha) Phi_u] ||_Hinf <= gamma
// The H-infinity bound is the FIR bounded-real LMI (Dumitrescu 2007, Thm. 5.8, on the transposed
// system, as their code does): a Gram matrix G >= 0 of size n(F+1) with
//   [[G, Hbar], [Hbar', I]] >= 0,   sum_t G_{t,t} = gamma^2 I,   sum_t G_{t,t+k} = 0 (k >= 1),
//   Hbar = [0; H_1'; ...; H_F'],    H_k = [eps_A/sqrt(alpha) Phi_x[k]; eps_B/sqrt(1-alpha)
//   Phi_u[k]].
//
// Formulated for an interior-point SDP solver (see docs/sdp-solvers.md):
//   - every equality is eliminated: Phi_x follows from Phi_u by the recursion, the terminal
//     condition is imposed by a null-space basis of [A^{F-1}B ... AB B], and the Gram matrix's
//     trace conditions are solved for its first block row, leaving its lower-right nF x nF part
//     free. The realised controller therefore meets the subspace constraints to rounding error
//     whatever the solver's tolerance.
//   - the problem separates by column of Phi (one disturbance direction each): column a has its
//     own parameter vector, whitened so that its H2 cost is ||eta_a||^2 + const, i.e. one small
//     second-order cone block [[s_a, eta_a'], [eta_a, I]] per column.
//
// Common-Lyapunov relaxation (their sls_common_lyapunov, tau = 0.999): with X (n x n), Z (m x n),
// W = [[W11, W12], [W12', W22]] and a scalar a in [0, 1],
//   minimise tr(Q W11) + tr(R W22)
//   s.t.  [[X, X, Z'], [X, W11, W12], [Z, W12', W22]] >= 0,
//         [[X - I, A X + B Z, 0, 0], [(A X + B Z)', X, eps_A X, eps_B Z'],
//          [0, eps_A X, a tau^2 I, 0], [0, eps_B Z, 0, (1 - a) tau^2 I]] >= 0,
//   and K = Z X^-1.
#ifndef ALICEBENCH_WORKER_SOLVERS_SLS_SYNTHESIS_H_
#define ALICEBENCH_WORKER_SOLVERS_SLS_SYNTHESIS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "worker/linalg.h"
#include "worker/solvers/sdp.h"

namespace alicebench {

struct RobustSynthesisProblem {
  Mat A_hat;           // n x n
  Mat B_hat;           // n x m
  Mat Q;               // n x n, symmetric PSD
  Mat R;               // m x m, symmetric PD
  double eps_A = 0.0;  // >= 0
  double eps_B = 0.0;  // >= 0
};

// How the FIR SDP is posed to the library (docs/sdp-solvers.md has the measurements).
enum class SlsFirFormulation {
  // kEquality when Q is positive definite, else kLmi.
  kAuto,
  // Linear-matrix-inequality form: free variables are the whitened FIR parameters (achievability
  // eliminated) and the free part of the Gram matrix: 99 + 561 + 3 = 663 at Dean's sizes.
  kLmi,
  // Equality form: the Gram matrix and the FIR taps are entries of two PSD blocks,
  //   [[G, Psi E], [E Psi', I]] >= 0  and  [[Y, Psi], [Psi', blkdiag(Q, R)^-1]] >= 0,
  // minimise tr Y, with the trace conditions, the achievability constraints and the link between
  // the two copies of Psi as equalities: 480 at Dean's sizes, all sparse. Requires Q > 0.
  kEquality,
};

struct SlsFirOptions {
  int fir_length = 12;  // F >= 2 (their truncation_length)
  double gamma = 0.98;  // in (0, 1)
  double alpha = 0.5;   // in (0, 1)
  SlsFirFormulation formulation = SlsFirFormulation::kAuto;
  // Before any SDP, take the H2-optimal FIR response (the problem without the H-infinity
  // constraint: a least-squares problem in closed form) and bound its H-infinity norm on a
  // frequency grid with a Lipschitz margin. When the bound is <= gamma, that response is
  // feasible and hence the optimum of the full problem, and no SDP is solved. Exact; off only
  // to measure the SDP path.
  bool screen_inactive_hinf = true;
  SdpOptions sdp;
};

// How a design attempt ended. `usable` designs (OPTIMAL or NEAR_OPTIMAL solves) are played;
// anything else makes the controller keep its current design.
struct DesignOutcome {
  SdpStatus status = SdpStatus::kNumericalFailure;
  std::string library_status;  // the library's own word, or "subspace" (see below)
  bool usable = false;
  int iterations = 0;
  double seconds = 0.0;
  int num_variables = 0;  // size of the SDP that was solved (0 when none was)
  // Which way the design was found: "sdp_lmi", "sdp_equality", "closed_form" (the H-infinity
  // bound was inactive, see SlsFirOptions::screen_inactive_hinf) or "subspace" (no FIR response
  // is achievable; INFEASIBLE without an SDP).
  std::string path;
};

struct SlsFirDesign {
  DesignOutcome outcome;
  // Phi_x[k-1], Phi_u[k-1] for k = 1..F (n x n and m x n). Empty unless outcome.usable.
  std::vector<Mat> Phi_x, Phi_u;
  double h2_squared = 0.0;  // h^2 at the design (their prob.value squared)
  // Upper bound on || [eps_A/sqrt(alpha) Phi_x; eps_B/sqrt(1-alpha) Phi_u] ||_Hinf at the design
  // (frequency grid plus Lipschitz margin), for checks.
  double hinf_bound = 0.0;
};

// The certified upper bound used by the screen: max over a frequency grid of sigma_max of the
// FIR H(e^jw) = sum_k H_k e^-jkw (H_k = taps[k-1]), plus (grid step / 2) sum_k k ||H_k||_2.
double FirHinfUpperBound(const std::vector<Mat>& taps, int grid_points);

// A non-OK status means the call failed: bad input (InvalidArgument naming the field) or the SDP
// library could not be run. When no FIR response of length F meets the achievability
// constraints (B_hat without enough controllability), no SDP is solved and the design is
// INFEASIBLE with library_status "subspace".
absl::StatusOr<SlsFirDesign> SynthesizeSlsFir(const RobustSynthesisProblem& problem,
                                              const SlsFirOptions& options);

// The dynamic controller u = K(z) x with K = Phi_u Phi_x^-1, realised with n(F-1) states
// (Anderson, Doyle, Low, Matni 2019, Thm. 2; their make_state_space_controller):
//   delta_t = x_t - sum_{k=2..F} Phi_x[k] delta_{t-k+1},  u_t = sum_{k=1..F} Phi_u[k] delta_{t-k+1}
//   psi_t = [delta_{t-1}; ...; delta_{t-F+1}]
//   psi_{t+1} = A_k psi_t + B_k x_t,   u_t = C_k psi_t + D_k x_t.
// (Their realisation stores -delta; the input-output map is the same.)
struct DynamicController {
  Mat A_k, B_k, C_k, D_k;
  int states() const { return static_cast<int>(A_k.rows()); }
};
// REQUIRES: Phi_x.size() == Phi_u.size() >= 2, Phi_x[0] == I.
DynamicController RealizeFirController(const std::vector<Mat>& Phi_x,
                                       const std::vector<Mat>& Phi_u);

// The average LQR cost sigma_w^2 tr(...) of (A, B) in feedback with `controller` under
// w ~ N(0, sigma_w^2 I) (their h2_squared_norm). FailedPrecondition when the loop is unstable.
absl::StatusOr<double> ClosedLoopCost(const Mat& A, const Mat& B,
                                      const DynamicController& controller, const Mat& Q,
                                      const Mat& R, double sigma_w);

struct SlsClOptions {
  double tau = 0.999;  // in (0, 1]
  SdpOptions sdp;
};

struct SlsClDesign {
  DesignOutcome outcome;
  Mat K;                   // m x n, u = K x. Empty unless outcome.usable.
  Mat X;                   // n x n
  double objective = 0.0;  // tr(Q W11) + tr(R W22)
};

absl::StatusOr<SlsClDesign> SynthesizeSlsCommonLyapunov(const RobustSynthesisProblem& problem,
                                                        const SlsClOptions& options);

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_SOLVERS_SLS_SYNTHESIS_H_
