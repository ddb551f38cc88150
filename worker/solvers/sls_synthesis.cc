#include "worker/solvers/sls_synthesis.h"

#include <cmath>
#include <complex>
#include <memory>
#include <optional>
#include <utility>

#include "absl/strings/str_cat.h"
#include "worker/common/status_macros.h"
#include "worker/solvers/riccati.h"

namespace alicebench {
namespace {

// Rank decisions on the controllability-type matrix [A^{F-1}B ... B] of the achievability
// constraint: singular values below kRankTolerance * sigma_max count as zero. 1e-10 sits far
// above rounding (1e-16 relative) and far below any genuinely controllable direction of the
// systems we meet (Dean's B = I gives singular values of order 1).
constexpr double kRankTolerance = 1e-10;
// The particular solution of the terminal condition must reproduce it to this relative
// accuracy, or no FIR response of this length is achievable.
constexpr double kSubspaceResidual = 1e-8;

bool Usable(SdpStatus s) { return s == SdpStatus::kOptimal || s == SdpStatus::kNearOptimal; }

Mat PsdSqrt(const Mat& M) {
  Eigen::SelfAdjointEigenSolver<Mat> eig(0.5 * (M + M.transpose()));
  const Vec d = eig.eigenvalues().cwiseMax(0.0).cwiseSqrt();
  return eig.eigenvectors() * d.asDiagonal() * eig.eigenvectors().transpose();
}

absl::Status ValidateProblem(const RobustSynthesisProblem& p) {
  const Eigen::Index n = p.A_hat.rows();
  if (n < 1 || p.A_hat.cols() != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("A_hat: expected square, got ", p.A_hat.rows(), "x", p.A_hat.cols()));
  }
  if (p.B_hat.rows() != n || p.B_hat.cols() < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("B_hat: expected ", n, "xm, got ", p.B_hat.rows(), "x", p.B_hat.cols()));
  }
  const Eigen::Index m = p.B_hat.cols();
  if (p.Q.rows() != n || p.Q.cols() != n) {
    return absl::InvalidArgumentError(absl::StrCat("Q: expected ", n, "x", n));
  }
  if (p.R.rows() != m || p.R.cols() != m) {
    return absl::InvalidArgumentError(absl::StrCat("R: expected ", m, "x", m));
  }
  if (!p.A_hat.allFinite() || !p.B_hat.allFinite() || !p.Q.allFinite() || !p.R.allFinite()) {
    return absl::InvalidArgumentError("A_hat, B_hat, Q, R: non-finite entry");
  }
  if (!(p.eps_A >= 0.0) || !std::isfinite(p.eps_A)) {
    return absl::InvalidArgumentError(
        absl::StrCat("eps_A: must be finite and >= 0, got ", p.eps_A));
  }
  if (!(p.eps_B >= 0.0) || !std::isfinite(p.eps_B)) {
    return absl::InvalidArgumentError(
        absl::StrCat("eps_B: must be finite and >= 0, got ", p.eps_B));
  }
  if (Eigen::SelfAdjointEigenSolver<Mat>(p.R).eigenvalues()(0) <= 0.0) {
    return absl::InvalidArgumentError("R: must be symmetric positive definite");
  }
  if (Eigen::SelfAdjointEigenSolver<Mat>(p.Q).eigenvalues()(0) < -1e-12 * p.Q.norm()) {
    return absl::InvalidArgumentError("Q: must be symmetric positive semidefinite");
  }
  return absl::OkStatus();
}

DesignOutcome OutcomeOf(const SdpSolution& s, int num_variables) {
  DesignOutcome o;
  o.status = s.status;
  o.library_status = s.library_status;
  o.usable = Usable(s.status);
  o.iterations = s.iterations;
  o.seconds = s.seconds;
  o.num_variables = num_variables;
  return o;
}

// Adds the upper-triangle entries of a (rows x cols) sub-matrix placed at (row0, col0) of an SDP
// block. term(r, c, add) calls add(var, coefficient) for each variable term and
// add(-1, value) for a constant. Only upper-triangle positions are emitted: the expression is
// symmetric wherever it straddles the diagonal, so that is the whole of it.
template <typename Term>
void Place(LmiProblem* lmi, int block, int row0, int col0, int rows, int cols, Term term) {
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      const int i = row0 + r, j = col0 + c;
      if (i > j) continue;
      term(r, c, [&](int var, double value) {
        if (value == 0.0) return;
        if (var < 0) {
          lmi->AddConstant(block, i, j, value);
        } else {
          lmi->AddCoefficient(var, block, i, j, value);
        }
      });
    }
  }
}

}  // namespace

namespace {

// Frequency grids of the H-infinity screen, tried in turn until the bound is conclusive: a
// coarse grid settles the usual case (norm far below gamma) in ~0.1 ms; at 4096 points the
// Lipschitz margin on Dean's taps is ~5e-4 of gamma, below which the SDP decides anyway.
constexpr int kScreenGrids[] = {64, 512, 4096};
// The grid of the bound reported with an SDP design (for checks).
constexpr int kReportGridPoints = 1024;

// The FIR problem with the achievability constraints eliminated and the H2 cost whitened.
// Column a of Phi, stacked as [x_a; u_a] = [Phi_x[1] e_a; ...; Phi_x[F] e_a; Phi_u[1] e_a; ...],
// is P.col(a) + S eta_a for eta_a in R^d, and its H2 cost is ||eta_a||^2 + a constant.
struct FirParametrization {
  int n = 0, p = 0, F = 0, d = 0;
  bool achievable = false;
  Mat X0, Gamma;  // x_a = X0 e_a + Gamma u_a (the recursion)
  Mat N, U0;      // u_a = U0 e_a + N theta_a (the terminal condition), N orthonormal
  Mat P, S;
  Mat Qh, Rh;
};

FirParametrization Parametrize(const RobustSynthesisProblem& problem, int F) {
  const Mat& A = problem.A_hat;
  const Mat& B = problem.B_hat;
  FirParametrization fp;
  const int n = fp.n = static_cast<int>(A.rows());
  const int p = fp.p = static_cast<int>(B.cols());
  fp.F = F;
  // The recursion Phi_x[1] = I, Phi_x[k+1] = A Phi_x[k] + B Phi_u[k] gives
  // x_a = X0 e_a + Gamma u_a with X0 = [I; A; ...; A^{F-1}], Gamma(k, j) = A^{k-1-j} B (j < k);
  // the terminal condition A Phi_x[F] + B Phi_u[F] = 0 reads Ctrb u_a = -A^F e_a with
  // Ctrb = [A^{F-1}B ... AB B].
  std::vector<Mat> A_pow(F + 1);
  A_pow[0] = Mat::Identity(n, n);
  for (int k = 1; k <= F; ++k) A_pow[k] = A * A_pow[k - 1];
  fp.X0 = Mat(n * F, n);
  fp.Gamma = Mat::Zero(n * F, p * F);
  Mat Ctrb(n, p * F);
  for (int k = 1; k <= F; ++k) {
    fp.X0.middleRows((k - 1) * n, n) = A_pow[k - 1];
    for (int j = 1; j < k; ++j) {
      fp.Gamma.block((k - 1) * n, (j - 1) * p, n, p) = A_pow[k - 1 - j] * B;
    }
    Ctrb.middleCols((k - 1) * p, p) = A_pow[F - k] * B;
  }
  Eigen::JacobiSVD<Mat> svd(Ctrb, Eigen::ComputeThinU | Eigen::ComputeFullV);
  const Vec& sv = svd.singularValues();
  int rank = 0;
  while (rank < sv.size() && sv(rank) > kRankTolerance * std::max(sv(0), 1e-300)) ++rank;
  const Mat V = svd.matrixV();
  fp.N = V.rightCols(p * F - rank);
  const int d = fp.d = static_cast<int>(fp.N.cols());
  // U0 = -Ctrb^+ A^F: the least-norm particular solution.
  fp.U0 = Mat::Zero(p * F, n);
  if (rank > 0) {
    fp.U0 = -V.leftCols(rank) * sv.head(rank).cwiseInverse().asDiagonal() *
            svd.matrixU().leftCols(rank).transpose() * A_pow[F];
  }
  const double residual = (Ctrb * fp.U0 + A_pow[F]).norm() / (1.0 + A_pow[F].norm());
  fp.achievable = residual <= kSubspaceResidual;
  if (!fp.achievable) return fp;

  // Whitening. With u_a = U0 e_a + N theta_a: [Q^1/2 x_a; R^1/2 u_a] = M theta_a + c_a,
  // M = [Qb Gamma N; Rb N], and with M = Q1 Rq (thin QR; Rq invertible since Rb N has full column
  // rank) ||M theta + c||^2 = ||eta||^2 + kappa, eta = Rq theta + Q1'c, kappa = ||c - Q1 Q1'c||^2.
  // Hence u_a = ubar_a + Nt eta_a, Nt = N Rq^-1, ubar_a = U0 e_a - Nt Q1'c_a.
  fp.Qh = PsdSqrt(problem.Q);
  fp.Rh = PsdSqrt(problem.R);
  Mat Qb = Mat::Zero(n * F, n * F), Rb = Mat::Zero(p * F, p * F);
  for (int k = 0; k < F; ++k) {
    Qb.block(k * n, k * n, n, n) = fp.Qh;
    Rb.block(k * p, k * p, p, p) = fp.Rh;
  }
  const int rows = (n + p) * F;
  Mat M(rows, d);
  M.topRows(n * F) = Qb * fp.Gamma * fp.N;
  M.bottomRows(p * F) = Rb * fp.N;
  Mat C0(rows, n);  // columns c_a
  C0.topRows(n * F) = Qb * (fp.X0 + fp.Gamma * fp.U0);
  C0.bottomRows(p * F) = Rb * fp.U0;
  Mat Nt = Mat::Zero(p * F, d), Ct = Mat::Zero(d, n);
  if (d > 0) {
    Eigen::HouseholderQR<Mat> qr(M);
    const Mat Q1 = qr.householderQ() * Mat::Identity(rows, d);
    const Mat Rq = qr.matrixQR().topRows(d).triangularView<Eigen::Upper>();
    Ct = Q1.transpose() * C0;
    Nt = Rq.transpose().triangularView<Eigen::Lower>().solve(fp.N.transpose()).transpose();
  }
  const Mat Ubar = fp.U0 - Nt * Ct;
  fp.P = Mat(rows, n);
  fp.S = Mat(rows, d);
  fp.P.topRows(n * F) = fp.X0 + fp.Gamma * Ubar;
  fp.P.bottomRows(p * F) = Ubar;
  fp.S.topRows(n * F) = fp.Gamma * Nt;
  fp.S.bottomRows(p * F) = Nt;
  return fp;
}

// Phi from the stacked columns [x_a; u_a] (one column per a).
void PhiFromStacked(const FirParametrization& fp, const Mat& stacked, SlsFirDesign* design) {
  const int n = fp.n, p = fp.p, F = fp.F;
  design->Phi_x.assign(F, Mat(n, n));
  design->Phi_u.assign(F, Mat(p, n));
  for (int a = 0; a < n; ++a) {
    for (int k = 0; k < F; ++k) {
      design->Phi_x[k].col(a) = stacked.col(a).segment(k * n, n);
      design->Phi_u[k].col(a) = stacked.col(a).segment(n * F + k * p, p);
    }
  }
}

std::vector<Mat> HinfTaps(const SlsFirDesign& design, double mult_x, double mult_u) {
  std::vector<Mat> taps;
  for (size_t k = 0; k < design.Phi_x.size(); ++k) {
    Mat H(design.Phi_x[k].rows() + design.Phi_u[k].rows(), design.Phi_x[k].cols());
    H << mult_x * design.Phi_x[k], mult_u * design.Phi_u[k];
    taps.push_back(std::move(H));
  }
  return taps;
}

double H2Squared(const FirParametrization& fp, const SlsFirDesign& design) {
  double h2 = 0.0;
  for (int k = 0; k < fp.F; ++k) {
    h2 += (fp.Qh * design.Phi_x[k]).squaredNorm() + (fp.Rh * design.Phi_u[k]).squaredNorm();
  }
  return h2;
}

// Linear-matrix-inequality form. Variables: eta_a (d each), s_a (n), then the free part W of
// the Gram matrix (upper triangle, row-major).
absl::StatusOr<SdpSolution> SolveFirLmiForm(const FirParametrization& fp, double mult_x,
                                            double mult_u, const SlsFirOptions& options,
                                            int* num_vars_out, Mat* stacked) {
  const int n = fp.n, p = fp.p, F = fp.F, d = fp.d;
  const int g = n * F;  // Gram size: H_0 = 0, so the taps H_1..H_F suffice (||z^-1 H|| = ||H||)
  const int eta0 = 0, s0 = n * d, w0 = n * d + n;
  const int num_vars = *num_vars_out = w0 + (g - n) * (g - n + 1) / 2;
  LmiProblem lmi(num_vars);
  // One cone per column of Phi: [[s_a, eta_a'], [eta_a, I]] >= 0  <=>  s_a >= ||eta_a||^2.
  for (int a = 0; a < n; ++a) {
    const int block = lmi.AddSdpBlock(d + 1);
    lmi.AddObjective(s0 + a, 1.0);
    lmi.AddCoefficient(s0 + a, block, 0, 0, 1.0);
    for (int i = 0; i < d; ++i) {
      lmi.AddCoefficient(eta0 + a * d + i, block, 0, i + 1, 1.0);
      lmi.AddConstant(block, i + 1, i + 1, 1.0);
    }
  }
  // [[G, Hbar], [Hbar', I]] >= 0 with G = [G_{s,t}], s, t = 1..F. The trace conditions fix the
  // first block row: G_11 = gamma^2 I - sum_{t>=2} G_tt, G_1k = -sum_{t>=2} G_{t,t+k-1}; the
  // rest, W = G(n.., n..), is free.
  const int hb = lmi.AddSdpBlock(g + n + p);
  const double gamma_sq = options.gamma * options.gamma;
  for (int a = 0; a < n; ++a) lmi.AddConstant(hb, a, a, gamma_sq);
  for (int b = 0; b < n + p; ++b) lmi.AddConstant(hb, g + b, g + b, 1.0);
  int w = w0;
  for (int r = n; r < g; ++r) {
    for (int c = r; c < g; ++c, ++w) {
      lmi.AddCoefficient(w, hb, r, c, 1.0);
      const int k = c / n - r / n;  // G_{s,s+k}(alpha, beta) enters G_{1,1+k}(alpha, beta)
      lmi.AddCoefficient(w, hb, r % n, n * k + c % n, -1.0);
    }
  }
  // Hbar block row k-1 (k = 1..F), row a, column b: mult_x Phi_x[k](b, a) or
  // mult_u Phi_u[k](b-n, a), affine in eta_a.
  for (int k = 1; k <= F; ++k) {
    for (int a = 0; a < n; ++a) {
      for (int b = 0; b < n + p; ++b) {
        const int row = b < n ? (k - 1) * n + b : g + (k - 1) * p + (b - n);
        const double mult = b < n ? mult_x : mult_u;
        if (mult == 0.0) continue;
        const int i = n * (k - 1) + a, j = g + b;
        if (fp.P(row, a) != 0.0) lmi.AddConstant(hb, i, j, mult * fp.P(row, a));
        for (int q = 0; q < d; ++q) {
          if (fp.S(row, q) != 0.0)
            lmi.AddCoefficient(eta0 + a * d + q, hb, i, j, mult * fp.S(row, q));
        }
      }
    }
  }
  absl::StatusOr<SdpSolution> sol = SolveLmi(lmi, options.sdp);
  if (!sol.ok() || !Usable(sol->status)) return sol;
  *stacked = Mat(fp.P.rows(), n);
  for (int a = 0; a < n; ++a)
    stacked->col(a) = fp.P.col(a) + fp.S * sol->x.segment(eta0 + a * d, d);
  return sol;
}

// Equality form, posed as the dual side of an LmiProblem (see SdpSolution::dual): each equality
// <A_i, Y> = b_i is a variable with F_i = A_i, c_i = b_i; the objective matrix is F_0.
// Blocks: M = [[G, H], [H', I]] (H = Psi E) and K = [[Y, Psi], [Psi', W^-1]], W = blkdiag(Q, R).
absl::StatusOr<SdpSolution> SolveFirEqualityForm(const RobustSynthesisProblem& problem,
                                                 const FirParametrization& fp, double mult_x,
                                                 double mult_u, const SlsFirOptions& options,
                                                 int* num_vars_out, Mat* stacked) {
  const int n = fp.n, p = fp.p, F = fp.F;
  const int g = n * F, q = n + p;
  const Mat& A = problem.A_hat;
  const Mat& B = problem.B_hat;
  Mat W_inv = Mat::Zero(q, q);
  W_inv.topLeftCorner(n, n) = problem.Q.inverse();
  W_inv.bottomRightCorner(p, p) = problem.R.inverse();

  // Count the equalities first (LmiProblem needs the number of variables up front).
  const int num_trace = n * (n + 1) / 2 + n * n * (F - 1);
  const int num_ident = q * (q + 1) / 2;
  const int num_link = g * q;
  const int num_achieve = n * n * (F + 1);
  const int num_eq = *num_vars_out = num_trace + 2 * num_ident + num_link + num_achieve;
  LmiProblem lmi(num_eq);
  const int bm = lmi.AddSdpBlock(g + q);
  const int bk = lmi.AddSdpBlock(g + q);
  // <A, Y> with A symmetric: an off-diagonal coefficient c on "Y(i, j)" is A(i,j) = A(j,i) = c/2.
  int eq = 0;
  auto term = [&](int block, int i, int j, double c) {
    lmi.AddCoefficient(eq, block, i, j, i == j ? c : 0.5 * c);
  };
  auto rhs = [&](double b) { lmi.AddObjective(eq, b); };
  // Objective tr Y.
  for (int r = 0; r < g; ++r) lmi.AddConstant(bk, r, r, 1.0);
  // Trace conditions: sum_t G_{t,t+k}(alpha, beta) = gamma^2 [k = 0][alpha = beta].
  const double gamma_sq = options.gamma * options.gamma;
  for (int k = 0; k < F; ++k) {
    for (int al = 0; al < n; ++al) {
      for (int be = (k == 0 ? al : 0); be < n; ++be, ++eq) {
        for (int t = 0; t + k < F; ++t) term(bm, n * t + al, n * (t + k) + be, 1.0);
        if (k == 0 && al == be) rhs(gamma_sq);
      }
    }
  }
  // The constant blocks: I in M, W^-1 in K.
  for (int b = 0; b < q; ++b) {
    for (int c = b; c < q; ++c, ++eq) {
      term(bm, g + b, g + c, 1.0);
      if (b == c) rhs(1.0);
    }
  }
  for (int b = 0; b < q; ++b) {
    for (int c = b; c < q; ++c, ++eq) {
      term(bk, g + b, g + c, 1.0);
      if (W_inv(b, c) != 0.0) rhs(W_inv(b, c));
    }
  }
  // Link: H = Psi E, entry by entry.
  for (int r = 0; r < g; ++r) {
    for (int b = 0; b < q; ++b, ++eq) {
      term(bm, r, g + b, 1.0);
      const double mult = b < n ? mult_x : mult_u;
      if (mult != 0.0) term(bk, r, g + b, -mult);
    }
  }
  // Achievability on Psi: row n(k-1) + a, column b holds Phi_x[k](b, a) (b < n) or
  // Phi_u[k](b - n, a).
  auto x_at = [&](int k, int row, int a) { return std::pair<int, int>{n * (k - 1) + a, g + row}; };
  auto u_at = [&](int k, int row, int a) {
    return std::pair<int, int>{n * (k - 1) + a, g + n + row};
  };
  for (int a = 0; a < n; ++a) {
    for (int r = 0; r < n; ++r, ++eq) {  // Phi_x[1] = I
      auto [i, j] = x_at(1, r, a);
      term(bk, i, j, 1.0);
      if (r == a) rhs(1.0);
    }
    for (int k = 1; k <= F; ++k) {  // Phi_x[k+1] - A Phi_x[k] - B Phi_u[k] = 0; k = F: terminal
      for (int r = 0; r < n; ++r, ++eq) {
        const double sign = k < F ? -1.0 : 1.0;
        if (k < F) {
          auto [i, j] = x_at(k + 1, r, a);
          term(bk, i, j, 1.0);
        }
        for (int c = 0; c < n; ++c) {
          if (A(r, c) != 0.0) {
            auto [i, j] = x_at(k, c, a);
            term(bk, i, j, sign * A(r, c));
          }
        }
        for (int c = 0; c < p; ++c) {
          if (B(r, c) != 0.0) {
            auto [i, j] = u_at(k, c, a);
            term(bk, i, j, sign * B(r, c));
          }
        }
      }
    }
  }
  if (eq != num_eq) return absl::InternalError("sls_fir: equality count mismatch");
  absl::StatusOr<SdpSolution> sol = SolveLmi(lmi, options.sdp);
  if (!sol.ok()) return sol;
  // Our problem is the library's dual side: its LMI being unbounded means ours is infeasible;
  // its LMI infeasible would mean ours unbounded, impossible for tr Y >= 0.
  if (sol->status == SdpStatus::kUnbounded || sol->status == SdpStatus::kBothInfeasible) {
    sol->status = SdpStatus::kInfeasible;
  } else if (sol->status == SdpStatus::kInfeasible) {
    sol->status = SdpStatus::kNumericalFailure;
  }
  if (!Usable(sol->status)) return sol;
  // Read Psi and restore the achievability constraints exactly (they hold to the solver's
  // tolerance): project each u_a onto the terminal condition's affine set, then rebuild x_a by
  // the recursion.
  const Mat& K = sol->dual[bk];
  *stacked = Mat(fp.P.rows(), n);
  for (int a = 0; a < n; ++a) {
    Vec u(p * F);
    for (int k = 1; k <= F; ++k) {
      for (int r = 0; r < p; ++r) {
        auto [i, j] = u_at(k, r, a);
        u((k - 1) * p + r) = K(i, j);
      }
    }
    const Vec u0 = fp.U0.col(a);
    const Vec u_proj = u0 + fp.N * (fp.N.transpose() * (u - u0));
    stacked->col(a) << fp.X0.col(a) + fp.Gamma * u_proj, u_proj;
  }
  return sol;
}

}  // namespace

double FirHinfUpperBound(const std::vector<Mat>& taps, int grid_points) {
  if (taps.empty()) return 0.0;
  const int rows = static_cast<int>(taps[0].rows()), cols = static_cast<int>(taps[0].cols());
  double lipschitz = 0.0;
  for (size_t k = 0; k < taps.size(); ++k) {
    lipschitz += static_cast<double>(k + 1) * Eigen::JacobiSVD<Mat>(taps[k]).singularValues()(0);
  }
  // Real taps: sigma(H(e^-jw)) = sigma(H(e^jw)), so [0, pi] suffices. With
  // H(e^jw) = Hc - j Hs (Hc = sum_k H_k cos kw, Hs = sum_k H_k sin kw), the real matrix
  // [[Hc, Hs], [-Hs, Hc]] has H's singular values (each twice): sigma_max^2 is the top eigenvalue
  // of its 2 cols x 2 cols Gram matrix.
  const int N = std::max(grid_points, 2);
  const double step = M_PI / (N - 1);
  Mat Hc(rows, cols), Hs(rows, cols), G(2 * cols, 2 * cols);
  Eigen::SelfAdjointEigenSolver<Mat> eig(2 * cols);
  double best = 0.0;
  for (int j = 0; j < N; ++j) {
    const double w = step * j;
    Hc.setZero();
    Hs.setZero();
    for (size_t k = 0; k < taps.size(); ++k) {
      const double kw = w * static_cast<double>(k + 1);
      Hc.noalias() += std::cos(kw) * taps[k];
      Hs.noalias() += std::sin(kw) * taps[k];
    }
    G.topLeftCorner(cols, cols).noalias() = Hc.transpose() * Hc;
    G.topLeftCorner(cols, cols).noalias() += Hs.transpose() * Hs;
    G.bottomRightCorner(cols, cols) = G.topLeftCorner(cols, cols);
    G.topRightCorner(cols, cols).noalias() = Hc.transpose() * Hs;
    G.topRightCorner(cols, cols).noalias() -= Hs.transpose() * Hc;
    G.bottomLeftCorner(cols, cols) = G.topRightCorner(cols, cols).transpose();
    eig.compute(G, Eigen::EigenvaluesOnly);
    best = std::max(best, std::sqrt(std::max(eig.eigenvalues()(2 * cols - 1), 0.0)));
  }
  return best + 0.5 * step * lipschitz;
}

absl::StatusOr<SlsFirDesign> SynthesizeSlsFir(const RobustSynthesisProblem& problem,
                                              const SlsFirOptions& options) {
  AB_RETURN_IF_ERROR(ValidateProblem(problem));
  if (options.fir_length < 2) {
    return absl::InvalidArgumentError(
        absl::StrCat("fir_length: must be >= 2, got ", options.fir_length));
  }
  if (!(options.gamma > 0.0 && options.gamma < 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("gamma: must be in (0, 1), got ", options.gamma));
  }
  if (!(options.alpha > 0.0 && options.alpha < 1.0)) {
    return absl::InvalidArgumentError(
        absl::StrCat("alpha: must be in (0, 1), got ", options.alpha));
  }
  const bool q_definite = Eigen::SelfAdjointEigenSolver<Mat>(problem.Q).eigenvalues()(0) > 0.0;
  if (options.formulation == SlsFirFormulation::kEquality && !q_definite) {
    return absl::InvalidArgumentError("formulation: EQUALITY requires Q positive definite");
  }
  const FirParametrization fp = Parametrize(problem, options.fir_length);
  SlsFirDesign design;
  if (!fp.achievable) {
    design.outcome.status = SdpStatus::kInfeasible;
    design.outcome.library_status = "no FIR response of this length meets the constraints";
    design.outcome.path = "subspace";
    return design;
  }
  const double mult_x = problem.eps_A / std::sqrt(options.alpha);
  const double mult_u = problem.eps_B / std::sqrt(1.0 - options.alpha);

  if (options.screen_inactive_hinf) {
    PhiFromStacked(fp, fp.P, &design);  // eta = 0: the H2 optimum
    const std::vector<Mat> taps = HinfTaps(design, mult_x, mult_u);
    for (int grid : kScreenGrids) {
      design.hinf_bound = FirHinfUpperBound(taps, grid);
      if (design.hinf_bound <= options.gamma) break;
    }
    if (design.hinf_bound <= options.gamma) {
      design.outcome.status = SdpStatus::kOptimal;
      design.outcome.library_status = "H2 optimum meets the H-infinity bound";
      design.outcome.usable = true;
      design.outcome.path = "closed_form";
      design.h2_squared = H2Squared(fp, design);
      return design;
    }
    design.Phi_x.clear();
    design.Phi_u.clear();
  }

  const bool equality = options.formulation == SlsFirFormulation::kEquality ||
                        (options.formulation == SlsFirFormulation::kAuto && q_definite);
  int num_vars = 0;
  Mat stacked;
  AB_ASSIGN_OR_RETURN(
      SdpSolution sol,
      equality ? SolveFirEqualityForm(problem, fp, mult_x, mult_u, options, &num_vars, &stacked)
               : SolveFirLmiForm(fp, mult_x, mult_u, options, &num_vars, &stacked));
  design.outcome = OutcomeOf(sol, num_vars);
  design.outcome.path = equality ? "sdp_equality" : "sdp_lmi";
  if (!design.outcome.usable) return design;
  PhiFromStacked(fp, stacked, &design);
  design.h2_squared = H2Squared(fp, design);
  design.hinf_bound = FirHinfUpperBound(HinfTaps(design, mult_x, mult_u), kReportGridPoints);
  return design;
}

DynamicController RealizeFirController(const std::vector<Mat>& Phi_x,
                                       const std::vector<Mat>& Phi_u) {
  const int F = static_cast<int>(Phi_x.size());
  const int n = static_cast<int>(Phi_x[0].rows());
  const int p = static_cast<int>(Phi_u[0].rows());
  const int states = n * (F - 1);
  // Rhat = [Phi_x[2] ... Phi_x[F]], Mhat = [Phi_u[2] ... Phi_u[F]], M1 = Phi_u[1].
  Mat Rhat(n, states), Mhat(p, states);
  for (int k = 1; k < F; ++k) {
    Rhat.middleCols((k - 1) * n, n) = Phi_x[k];
    Mhat.middleCols((k - 1) * n, n) = Phi_u[k];
  }
  const Mat& M1 = Phi_u[0];
  DynamicController K;
  // delta_t = x_t - Rhat psi_t;  psi_{t+1} = [delta_t; first F-2 blocks of psi_t].
  K.A_k = Mat::Zero(states, states);
  if (F > 2) K.A_k.bottomLeftCorner(states - n, states - n).setIdentity();
  K.A_k.topRows(n) -= Rhat;
  K.B_k = Mat::Zero(states, n);
  K.B_k.topRows(n).setIdentity();
  // u_t = M1 delta_t + Mhat psi_t.
  K.C_k = Mhat - M1 * Rhat;
  K.D_k = M1;
  return K;
}

absl::StatusOr<double> ClosedLoopCost(const Mat& A, const Mat& B, const DynamicController& K,
                                      const Mat& Q, const Mat& R, double sigma_w) {
  const int n = static_cast<int>(A.rows());
  const int s = K.states();
  Mat A_cl(n + s, n + s);
  A_cl << A + B * K.D_k, B * K.C_k, K.B_k, K.A_k;
  Mat W = Mat::Zero(n + s, n + s);
  W.topLeftCorner(n, n).setIdentity();
  AB_ASSIGN_OR_RETURN(Mat X, SolveDlyap(A_cl, W));
  // E[x'Qx + u'Ru] with u = D_k x + C_k psi and stationary covariance sigma_w^2 X.
  Mat C_u(K.D_k.rows(), n + s);
  C_u << K.D_k, K.C_k;
  const double cost = (Q * X.topLeftCorner(n, n)).trace() + (R * C_u * X * C_u.transpose()).trace();
  return sigma_w * sigma_w * cost;
}

absl::StatusOr<SlsClDesign> SynthesizeSlsCommonLyapunov(const RobustSynthesisProblem& problem,
                                                        const SlsClOptions& options) {
  AB_RETURN_IF_ERROR(ValidateProblem(problem));
  if (!(options.tau > 0.0 && options.tau <= 1.0)) {
    return absl::InvalidArgumentError(absl::StrCat("tau: must be in (0, 1], got ", options.tau));
  }
  const Mat& A = problem.A_hat;
  const Mat& B = problem.B_hat;
  const int n = static_cast<int>(A.rows());
  const int m = static_cast<int>(B.cols());
  // Variables: X (sym n), Z (m x n), W11 (sym n), W12 (n x m), W22 (sym m), a.
  const int sym_n = n * (n + 1) / 2, sym_m = m * (m + 1) / 2;
  const int x0 = 0, z0 = x0 + sym_n, w11 = z0 + m * n, w12 = w11 + sym_n, w22 = w12 + n * m;
  const int a_var = w22 + sym_m, num_vars = a_var + 1;
  auto sym = [](int base, int size, int i, int j) {
    if (i > j) std::swap(i, j);
    return base + i * size - i * (i - 1) / 2 + (j - i);  // row-major upper triangle
  };
  auto X = [&](int i, int j) { return sym(x0, n, i, j); };
  auto Z = [&](int i, int j) { return z0 + i * n + j; };  // Z(i, j), i < m, j < n
  auto W11 = [&](int i, int j) { return sym(w11, n, i, j); };
  auto W12 = [&](int i, int j) { return w12 + i * m + j; };  // W12(i, j), i < n, j < m
  auto W22 = [&](int i, int j) { return sym(w22, m, i, j); };

  LmiProblem lmi(num_vars);
  // Objective tr(Q W11) + tr(R W22) over the symmetric unknowns.
  for (int i = 0; i < n; ++i)
    for (int j = i; j < n; ++j)
      lmi.AddObjective(W11(i, j), i == j ? problem.Q(i, i) : problem.Q(i, j) + problem.Q(j, i));
  for (int i = 0; i < m; ++i)
    for (int j = i; j < m; ++j)
      lmi.AddObjective(W22(i, j), i == j ? problem.R(i, i) : problem.R(i, j) + problem.R(j, i));

  // H2 block [[X, X, Z'], [X, W11, W12], [Z, W12', W22]] (upper block triangle).
  const int b1 = lmi.AddSdpBlock(2 * n + m);
  Place(&lmi, b1, 0, 0, n, n, [&](int r, int c, auto add) { add(X(r, c), 1.0); });
  Place(&lmi, b1, 0, n, n, n, [&](int r, int c, auto add) { add(X(r, c), 1.0); });
  Place(&lmi, b1, 0, 2 * n, n, m, [&](int r, int c, auto add) { add(Z(c, r), 1.0); });
  Place(&lmi, b1, n, n, n, n, [&](int r, int c, auto add) { add(W11(r, c), 1.0); });
  Place(&lmi, b1, n, 2 * n, n, m, [&](int r, int c, auto add) { add(W12(r, c), 1.0); });
  Place(&lmi, b1, 2 * n, 2 * n, m, m, [&](int r, int c, auto add) { add(W22(r, c), 1.0); });

  // Robust stability block.
  const double tau_sq = options.tau * options.tau;
  const int b2 = lmi.AddSdpBlock(3 * n + m);
  Place(&lmi, b2, 0, 0, n, n, [&](int r, int c, auto add) {
    add(X(r, c), 1.0);
    if (r == c) add(-1, -1.0);
  });
  Place(&lmi, b2, 0, n, n, n, [&](int r, int c, auto add) {  // A X + B Z
    for (int k = 0; k < n; ++k) add(X(k, c), A(r, k));
    for (int k = 0; k < m; ++k) add(Z(k, c), B(r, k));
  });
  Place(&lmi, b2, n, n, n, n, [&](int r, int c, auto add) { add(X(r, c), 1.0); });
  Place(&lmi, b2, n, 2 * n, n, n, [&](int r, int c, auto add) { add(X(r, c), problem.eps_A); });
  Place(&lmi, b2, n, 3 * n, n, m, [&](int r, int c, auto add) { add(Z(c, r), problem.eps_B); });
  Place(&lmi, b2, 2 * n, 2 * n, n, n, [&](int r, int c, auto add) {
    if (r == c) add(a_var, tau_sq);
  });
  Place(&lmi, b2, 3 * n, 3 * n, m, m, [&](int r, int c, auto add) {
    if (r == c) {
      add(-1, tau_sq);
      add(a_var, -tau_sq);
    }
  });
  // 0 <= a <= 1.
  const int b3 = lmi.AddDiagonalBlock(2);
  lmi.AddCoefficient(a_var, b3, 0, 0, 1.0);
  lmi.AddConstant(b3, 1, 1, 1.0);
  lmi.AddCoefficient(a_var, b3, 1, 1, -1.0);

  AB_ASSIGN_OR_RETURN(SdpSolution sol, SolveLmi(lmi, options.sdp));
  SlsClDesign design;
  design.outcome = OutcomeOf(sol, num_vars);
  if (!design.outcome.usable) return design;
  const Vec& x = sol.x;
  design.X = Mat(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) design.X(i, j) = x(X(i, j));
  Mat Zv(m, n);
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < n; ++j) Zv(i, j) = x(Z(i, j));
  // K = Z X^-1 (X >= I at any feasible point, so the factorisation exists).
  Eigen::LLT<Mat> llt(design.X);
  if (llt.info() != Eigen::Success) {
    design.outcome.usable = false;
    design.outcome.status = SdpStatus::kNumericalFailure;
    design.outcome.library_status += " (X not positive definite)";
    return design;
  }
  design.K = llt.solve(Zv.transpose()).transpose();
  design.objective = sol.primal_objective;
  return design;
}

}  // namespace alicebench
