// The per-step problem of Alice, Eq. (9) [k], solved exactly. The derivation is in
// docs/alice-solver.md; the section names below (R1, R2, ...) refer to it.
//
// Reduction (R1). J, the lambda term and the constraint depend on K only through Y = B K. With
// B = U Sigma V_B' (thin SVD, rank r) write Y = U W (W is r x n). Then
//   tr(Z'Y) = tr(Zr'W)            Zr = U'Z
//   tr(Y'Y S) = tr(W S W')
//   ||Y - Y_t|| = ||W - W_t||     W_t = U'B K_t, both norms (U has orthonormal columns)
//   ||x_hat||^2 = ||U'z + W x||^2 + ||(I - UU')z||^2     (Eq. (5) [xhat])
// and K = B^+ U W = V_B Sigma^-1 W is the minimum-norm K with B K = Y.
//
// Eigen-coordinates (R2). S = V diag(s) V'. With D = (W - W_ref) V, the problem is
//   min_D  <G, D> + 1/2 sum_j a_j ||d_j||^2 + lambda ||D||     a_j = (eta + beta) s_j
//   s.t.   ||e + D x|| <= R                                       x = V' x_{t-1}
// where W_ref = W_t when lambda > 0 (the lambda term is centred there) and W_ref = 0 when
// lambda = 0 (so the minimum-norm D is the minimum-norm W), G is the gradient of the smooth
// part at W_ref in these coordinates, e = U'z + W_ref x_{t-1} and R^2 = radius^2 - ||(I-UU')z||^2.
// An infeasible step (R^2 < 0) becomes the equality e + D x = 0 ("R = 0"): the least
// ||x_hat|| is ||(I-UU')z||, reached exactly on that affine set, and J breaks the tie.
#include "worker/solvers/alice_solver.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace alicebench {
namespace {

constexpr double kEps = std::numeric_limits<double>::epsilon();
constexpr double kInf = std::numeric_limits<double>::infinity();

// Rank of B: singular values <= max(n, m) * eps * sigma_max are rounding (numpy's matrix_rank
// convention); B comes from a spec file, so a smaller singular value is not information.
constexpr double kBRankTolFactor = 1.0;
// Null space of S (R2). S is a sum of k = s_terms rank-one products x x' summed in double
// precision, so each entry's rounding is at most gamma_k sum_i |x_i| |x_i|' with
// gamma_k = k u / (1 - k u), u = eps / 2 (Higham, Accuracy and Stability of Numerical
// Algorithms, 2nd ed., eq. (3.4), the dot product bound), and the 2-norm of the whole error
// at most gamma_k tr(S) (the sum is PSD). By Weyl's theorem no eigenvalue moves further. The
// Jacobi eigensolver adds at most ~eps ||S|| per eigenvalue (Demmel and Veselic 1992);
// kJacobiEigenErrorFactor n eps ||S||_F bounds that generously. An eigenvalue at or below the
// sum of the two may be a rounded 0 and is null(S); above it the data says S is positive
// there, and its cost is kept however small it is against s_max (issue 10: a fixed 1e-12
// s_max dropped eigenvalues ~1e4 above the rounding and returned a non-minimiser).
constexpr double kJacobiEigenErrorFactor = 4.0;
// Cyclic Jacobi for S: converges quadratically; 30 sweeps is far beyond the ~6-10 a double
// precision symmetric matrix of the sizes used here needs. A rotation is skipped when the
// off-diagonal entry is below kJacobiSkipRel * ||S||_F (it cannot change any eigenvalue).
constexpr int kJacobiMaxSweeps = 30;
constexpr double kJacobiSkipRel = 1e-18;
// S singular: x_{t-1} counts as having a component in null(S) when it exceeds
// kXNullRelTol ||x_{t-1}||. Such a direction is free (lambda = 0: it meets the constraint at
// no cost), unless x_{t-1} x_{t-1}' is a term of S (x_prev_in_S, the controller's case): then
// its curvature is at least that component squared (alice_solver.h). A real component is O(1)
// and rounding is O(eps cond); 1e-8 separates the two.
constexpr double kXNullRelTol = 1e-8;
// x_{t-1} is negligible (the constraint cannot be steered by K) when ||x|| * kXNegligible <=
// ||e|| + R: meeting it would need a gain above ~1e100 times the data's scale, whose J (a
// square of it) would overflow. Such a step is treated like x_{t-1} = 0.
constexpr double kXNegligible = 1e100;
// Secular equation of the lambda term (R3): H(sigma) = lambda sigma / ||D(sigma)|| - 1 = 0 is
// solved to |H| <= kSecularTol (H is a relative quantity: the stationarity residual relative
// to ||D|| / sigma), or until the bracket is a few ulps wide. Safeguarded Newton converges in
// ~3-8 steps; 100 allows ~60 bisections of the double range on top.
constexpr double kSecularTol = 1e-13;
constexpr int kMaxSecularIter = 100;
constexpr double kBracketRelWidth = 8.0 * kEps;

// SPECTRAL (R5): a primal barrier method with the theory-based damped Newton step
// (the objective t f0 - log det F - log g is self-concordant). The duality gap at the centre
// of parameter t is theta / t, theta = r + n (+1 with the ball); stop when it is below
// kSpectralRelGap times the objective's scale. The LMI slack s - sigma_1(D) ~ 1/t is formed
// by cancellation, so the centre's certificate carries an error ~ eps theta / gap: the total
// error gap + eps theta / gap is least near gap ~ sqrt(eps theta) ~ 1e-8 (measured: KKT
// residuals ~2e-8 at 1e-8, ~1e-6 at 1e-10). The polish (R6) then takes it to rounding.
constexpr double kSpectralRelGap = 1e-8;
constexpr double kBarrierGrowth = 10.0;  // t <- 10 t: ~5-10 Newton steps per centering
constexpr int kMaxBarrierOuter = 60;     // 10^60 >> any t the gap criterion needs
constexpr int kMaxNewtonPerCentering = 200;  // damped steps each decrease f by >= 0.027
// Centred when the Newton decrement^2 / 2 <= kNewtonDecrementTol (f's error after the step is
// ~decrement^4; 1e-16 leaves it at rounding).
constexpr double kNewtonDecrementTol = 1e-16;
// Rounding floor of the decrement: inside the quadratic region (decrement < 1/4) an exact
// Newton step at least squares it (decrement+ <= (d / (1 - d))^2), so a decrement^2 that fails
// to shrink by kStagnationRatio there is at the floor set by rounding, ~eps^2 t ||g0||^2 / h,
// which at large t can exceed kNewtonDecrementTol; further steps would only move rounding.
constexpr double kStagnationRatio = 0.25;
// Full Newton steps inside the quadratic-convergence region decrement < 1/4 (self-concordance).
constexpr double kQuadraticRegion = 0.25;
// R6 polish: Newton on the KKT system converges quadratically, ~3-4 steps from the barrier's
// point; 12 is the cap. Its result is accepted when the residual is below kPolishResidualTol
// of the terms' size (~1e3 eps) and Z >= 0, s >= sigma_1(D), nu >= 0 and the objective agree
// with the barrier's certified bracket to kPolishPsdTol (a margin of ~1e4 eps).
constexpr int kMaxPolishIter = 12;
constexpr double kPolishResidualTol = 1e-12;
constexpr double kPolishPsdTol = 1e-12;
// Diagnostics only: the barrier's answer counts as on the ball when the slack R^2 - ||w||^2 is
// below 1e-6 R^2 (interior points approach an active constraint at the rate of the gap).
constexpr double kSpectralBindingRel = 1e-6;
// Halvings of a step that, by rounding, left the domain (should never trigger: the damped
// step 1/(1 + decrement) is feasible in exact arithmetic).
constexpr int kMaxFeasibilityHalvings = 60;
// The step's certificate (header: optimality_gap, kkt_residual) must be at most this, in
// units of the objective's scale (and of the radius, of the dual norm 1). The certificate is
// recomputed in long double from K, so it measures the double-precision solve: exact steps
// give ~1e-16..1e-13 on the test corpora and whole trials (docs/alice-solver.md), a
// non-minimiser O(1) or more. 1e-9 leaves four decades above the worst measured.
constexpr double kCertificateTol = 1e-9;
// The reported objective may differ from the certificate's long-double recomputation by this
// many times its rounding scale eps (eta ||Z|| ||Y|| + (eta + beta)/2 ||S|| ||Y||^2): a sum of
// O(n^2) products with eigenvalues accurate to ~eps ||S||.
constexpr double kObjectiveRoundingFactor = 100.0;

// Cyclic Jacobi eigendecomposition of the symmetric A (overwritten). On return diag(A) holds
// the eigenvalues and A = V diag V'. Accurate to ~eps ||A|| in every eigenvalue.
// Templated on the scalar: double for S, long double for the certificate's Hessian.
template <typename M>
void JacobiEigen(M* A_in, M* V_in) {
  using T = typename M::Scalar;
  M& A = *A_in;
  M& V = *V_in;
  const Eigen::Index n = A.rows();
  V.setIdentity();
  const T skip = T(kJacobiSkipRel) * A.norm();
  for (int sweep = 0; sweep < kJacobiMaxSweeps; ++sweep) {
    bool rotated = false;
    for (Eigen::Index p = 0; p < n; ++p) {
      for (Eigen::Index q = p + 1; q < n; ++q) {
        const T apq = A(p, q);
        if (std::abs(apq) <= skip) {
          A(p, q) = A(q, p) = T(0);
          continue;
        }
        // The rotation annihilating A(p, q): tan(phi) = t, the smaller root of
        // t^2 + 2 theta t - 1 = 0 (|phi| <= pi/4, the stable choice).
        const T theta = (A(q, q) - A(p, p)) / (T(2) * apq);
        const T t = (theta >= T(0) ? T(1) : T(-1)) /
                    (std::abs(theta) + std::sqrt(theta * theta + T(1)));
        if (t == T(0)) {  // |theta| overflowed: A(p, q) is negligible against the diagonal
          A(p, q) = A(q, p) = T(0);
          continue;
        }
        rotated = true;
        const T c = T(1) / std::sqrt(t * t + T(1)), s = t * c;
        for (Eigen::Index k = 0; k < n; ++k) {
          const T akp = A(k, p), akq = A(k, q);
          A(k, p) = c * akp - s * akq;
          A(k, q) = s * akp + c * akq;
        }
        for (Eigen::Index k = 0; k < n; ++k) {
          const T apk = A(p, k), aqk = A(q, k);
          A(p, k) = c * apk - s * aqk;
          A(q, k) = s * apk + c * aqk;
        }
        A(p, q) = A(q, p) = T(0);
        for (Eigen::Index k = 0; k < n; ++k) {
          const T vkp = V(k, p), vkq = V(k, q);
          V(k, p) = c * vkp - s * vkq;
          V(k, q) = s * vkp + c * vkq;
        }
      }
    }
    if (!rotated) break;
  }
}

// The rank decision of R2 (constants above): eigenvalues of S at or below it are null(S).
// gamma_k tr(S) bounds the accumulation's rounding (tr(S) = sum of the ||x_i||^2, computed
// from S's diagonal without cancellation), and Jacobi adds its own.
double SNullTolerance(const Mat& S, int64_t s_terms) {
  const double ku = 0.5 * kEps * static_cast<double>(std::max<int64_t>(s_terms, 0));
  const double gamma_k = ku < 1.0 ? ku / (1.0 - ku) : kInf;
  return gamma_k * std::max(0.0, S.trace()) +
         kJacobiEigenErrorFactor * static_cast<double>(S.rows()) * kEps * S.norm();
}

double NuclearNorm(const Mat& M) {
  if (M.size() == 0) return 0.0;
  Eigen::JacobiSVD<Mat> svd(M);
  return svd.singularValues().sum();
}

double SpectralNorm(const Mat& M) {
  if (M.size() == 0) return 0.0;
  Eigen::JacobiSVD<Mat> svd(M);
  return svd.singularValues()(0);
}

}  // namespace

// How the constraint enters the reduced problem (R2).
enum class BallMode {
  kNone,      // unconstrained, or x_{t-1} negligible (x_hat does not depend on K)
  kBall,      // ||e + D x|| <= R, R > 0
  kEquality,  // e + D x = 0: infeasible step (closest to feasible), or R = 0 exactly
};

struct AliceStepSolver::Impl {
  explicit Impl(const Mat& B);

  void Solve(const AliceStepProblem& p, AliceStepSolution* out);

  // Reduced problem in the coordinates (R2); the solvers fill D_, Lt_, mu_.
  void SolveFrobeniusPositiveLambda(int* iterations, bool* converged);
  void SolveLambdaZero();
  void SolveSpectral(int* iterations, bool* converged);
  // D(sigma) of the secular equation (R3); returns ||D||, and H, dH/dsigma.
  double EvalSecular(double sigma, bool derivative, double* H, double* dH);
  // The certificate of out's K, Lambda and p (header), in long double; s_null_tol is
  // SNullTolerance(p.S, p.s_terms), which Solve has already computed.
  void Certify(const AliceStepProblem& p, double s_null_tol, AliceStepSolution* out);

  bool valid_ = true;
  Eigen::Index n_ = 0, m_ = 0, r_ = 0;
  Mat U_;    // n x r, orthonormal basis of range(B)
  Mat UtB_;  // r x m: U'B = Sigma_r V_r'
  Mat BpU_;  // m x r: B^+ U = V_r Sigma_r^-1

  // Per-call workspace, sized once in the constructor (no allocation in Solve).
  Mat Zr_, Wp_, Sw_, V_, ZrV_, WpV_, G_, D_, Lt_, Wt_, W_, LtVt_;
  Vec s_, a_, x_, e_, w_, mu_, zr_, zperp_, xhat_r_, null_mask_;
  // x_ on the columns that can steer the constraint: 0 on null(S) columns where x's component
  // is rounding (below kXNullRelTol ||x||), so a cost-free column never absorbs the
  // correction through a rounding-sized lever (R3; issue 10, diverging trials).
  Vec xs_;
  // Secular-equation scratch.
  Vec qinv_, y_, dy_, u_, du_, dw_, Du_;
  double lambda_ = 0.0, R_ = 0.0;
  BallMode mode_ = BallMode::kNone;
  // From EvalSecular at the accepted sigma: kappa (share of w removed) and sigma * beta.
  double kappa_ = 0.0, sigma_beta_ = 0.0;
  bool binding_ = false;  // the constraint (or its equality replacement) binds at the solution

  // The certificate's workspace, in long double (sized once: no allocation in Solve).
  using LMat = Eigen::Matrix<long double, Eigen::Dynamic, Eigen::Dynamic>;
  using LVec = Eigen::Matrix<long double, Eigen::Dynamic, 1>;
  LMat Bl_, Ul_, Sl_, Zl_, Kl_, Yl_, Dl_, Ml_, Ll_, Hl_, Vl_, Mrl_, Tl_;
  LVec xl_, xhl_, pl_;
};

AliceStepSolver::Impl::Impl(const Mat& B) : n_(B.rows()), m_(B.cols()) {
  if (!B.allFinite()) {
    valid_ = false;
    return;
  }
  r_ = 0;
  if (B.size() > 0) {
    Eigen::JacobiSVD<Mat> svd(B, Eigen::ComputeFullU | Eigen::ComputeFullV);
    const Vec& sv = svd.singularValues();
    const double tol = kBRankTolFactor * static_cast<double>(std::max(n_, m_)) * kEps *
                       (sv.size() > 0 ? sv(0) : 0.0);
    for (Eigen::Index i = 0; i < sv.size(); ++i)
      if (sv(i) > tol) ++r_;
    U_ = svd.matrixU().leftCols(r_);
    UtB_ = sv.head(r_).asDiagonal() * svd.matrixV().leftCols(r_).transpose();
    BpU_ = svd.matrixV().leftCols(r_) * sv.head(r_).cwiseInverse().asDiagonal();
  } else {
    U_ = Mat::Zero(n_, 0);
    UtB_ = Mat::Zero(0, m_);
    BpU_ = Mat::Zero(m_, 0);
  }
  const Eigen::Index n = n_, r = r_;
  Zr_ = Wp_ = ZrV_ = WpV_ = G_ = D_ = Lt_ = Wt_ = W_ = Mat::Zero(r, n);
  Sw_ = V_ = LtVt_ = Mat::Zero(n, n);
  s_ = a_ = x_ = xs_ = null_mask_ = qinv_ = y_ = dy_ = u_ = du_ = zperp_ = Vec::Zero(n);
  e_ = w_ = mu_ = zr_ = xhat_r_ = dw_ = Du_ = Vec::Zero(r);
  Bl_ = B.cast<long double>();
  Ul_ = U_.cast<long double>();
  Sl_ = Zl_ = Yl_ = Dl_ = Ml_ = Ll_ = Hl_ = Vl_ = LMat::Zero(n, n);
  Kl_ = LMat::Zero(m_, n);
  Mrl_ = Tl_ = LMat::Zero(r, n);
  xl_ = xhl_ = pl_ = LVec::Zero(n);
}

// R3. For sigma = 1/rho > 0 (rho = lambda / ||D|| at the solution) the minimiser of
//   <G, D> + 1/2 sum a_j ||d_j||^2 + rho/2 ||D||^2 (+ nu/2 ||e + D x||^2)
// over the ball is, with q_j = 1 + sigma a_j, y = Q^-1 x, beta = x'y,
//   D(sigma) = -sigma G Q^-1 - kappa w u',  w = e - sigma G y,  u = y / beta,
//   kappa = max(0, 1 - R/||w||)  (kBall),  1 (kEquality),  0 (kNone)
// (Sherman-Morrison on Q + sigma nu x x': the residual e + D x = (1 - kappa) w keeps the
// direction of w, so nu has a closed form; docs R3). H(sigma) = lambda sigma/||D|| - 1 changes
// sign exactly once, at the solution.
double AliceStepSolver::Impl::EvalSecular(double sigma, bool derivative, double* H,
                                          double* dH) {
  const Eigen::Index n = n_;
  for (Eigen::Index j = 0; j < n; ++j) qinv_(j) = 1.0 / (1.0 + sigma * a_(j));
  for (Eigen::Index j = 0; j < n; ++j) D_.col(j) = (-sigma * qinv_(j)) * G_.col(j);
  kappa_ = 0.0;
  double beta = 0.0, nw = 0.0;
  if (mode_ != BallMode::kNone) {
    for (Eigen::Index j = 0; j < n; ++j) y_(j) = xs_(j) * qinv_(j);
    beta = xs_.dot(y_);
    w_ = e_;
    w_.noalias() += D_ * x_;  // e - sigma G y
    nw = w_.norm();
    if (mode_ == BallMode::kEquality) {
      kappa_ = nw > 0.0 ? 1.0 : 0.0;
    } else {
      kappa_ = nw > R_ ? 1.0 - R_ / nw : 0.0;
    }
    sigma_beta_ = sigma * beta;
    if (kappa_ > 0.0) {
      u_ = y_ / beta;
      D_.noalias() -= (kappa_ * w_) * u_.transpose();
    }
  }
  const double nD = D_.norm();
  if (!(nD > 0.0)) {
    *H = kInf;
    *dH = std::numeric_limits<double>::quiet_NaN();
    return nD;
  }
  *H = lambda_ * sigma / nD - 1.0;
  if (!derivative) return nD;
  // d/dsigma: dD0_j = -g_j q_j^-2; dy_j = -a_j xs_j q_j^-2 (xs: x on the steering columns);
  // dw = dD0 x;
  // dkappa = R <w, dw> / ||w||^3 (kBall); du = dy/beta - y dbeta/beta^2;
  // dD = dD0 - dkappa w u' - kappa dw u' - kappa w du'.
  // <D, dD> is accumulated without forming dD.
  double D_dD = 0.0;
  for (Eigen::Index j = 0; j < n; ++j) D_dD -= qinv_(j) * qinv_(j) * D_.col(j).dot(G_.col(j));
  if (kappa_ > 0.0) {
    dw_.setZero();
    for (Eigen::Index j = 0; j < n; ++j) dw_ -= (qinv_(j) * qinv_(j) * x_(j)) * G_.col(j);
    double dbeta = 0.0;
    for (Eigen::Index j = 0; j < n; ++j) {
      dy_(j) = -a_(j) * xs_(j) * qinv_(j) * qinv_(j);
      dbeta += xs_(j) * dy_(j);
    }
    du_ = dy_ / beta - (dbeta / (beta * beta)) * y_;
    const double dkappa =
        mode_ == BallMode::kBall ? R_ * w_.dot(dw_) / (nw * nw * nw) : 0.0;
    Du_.noalias() = D_ * u_;
    const double wDu = w_.dot(Du_), dwDu = dw_.dot(Du_);
    Du_.noalias() = D_ * du_;
    const double wDdu = w_.dot(Du_);
    D_dD -= dkappa * wDu + kappa_ * dwDu + kappa_ * wDdu;
  }
  const double dnD = D_dD / nD;
  *dH = lambda_ / nD - lambda_ * sigma * dnD / (nD * nD);
  return nD;
}

// lambda > 0, FROBENIUS (R3): D = 0 when 0 is optimal, else the secular equation in sigma.
void AliceStepSolver::Impl::SolveFrobeniusPositiveLambda(int* iterations, bool* converged) {
  *iterations = 0;
  *converged = true;
  mu_.setZero();
  // D = 0 (W stays at W_t) iff 0 is feasible and some nu >= 0 with nu (||e|| - R) = 0 gives
  // ||G + nu e x'||_F <= lambda (the subgradient condition at D = 0).
  const double ne = e_.norm();
  const bool zero_feasible = mode_ == BallMode::kNone ||
                             (mode_ == BallMode::kBall && ne <= R_) ||
                             (mode_ == BallMode::kEquality && ne == 0.0);
  if (zero_feasible) {
    double nu = 0.0;
    if (mode_ != BallMode::kNone && ne > 0.0 && ne >= R_) {
      // On the boundary: the best nu >= 0 minimises ||G + nu e x'||_F.
      const double exx = ne * ne * x_.squaredNorm();
      Du_.noalias() = G_ * x_;
      nu = std::max(0.0, -e_.dot(Du_) / exx);
    }
    if (mode_ == BallMode::kEquality) {
      // Any multiplier vector mu: the least ||G + mu x'||_F is at mu = -G x / ||x||^2.
      mu_.noalias() = G_ * x_;
      mu_ /= -x_.squaredNorm();
    } else {
      mu_ = nu * e_;
    }
    Lt_ = G_;
    Lt_.noalias() += mu_ * x_.transpose();
    if (Lt_.norm() <= lambda_) {
      D_.setZero();
      Lt_ /= -lambda_;
      kappa_ = 0.0;
      binding_ = mode_ == BallMode::kEquality || nu > 0.0;
      return;
    }
    mu_.setZero();
  }
  // Initial sigma: exact when all a_j are equal and there is no ball (H linear in sigma then);
  // the ball's forced move gives the other estimate ||D|| ~ (||e|| - R)/||x|| = lambda sigma.
  const double gn2 = G_.squaredNorm(), gn = std::sqrt(gn2);
  double abar = 0.0;
  for (Eigen::Index j = 0; j < n_; ++j) abar += a_(j) * G_.col(j).squaredNorm();
  double sigma = 0.0;
  if (gn > lambda_ && abar > 0.0) sigma = (gn / lambda_ - 1.0) / (abar / gn2);
  if (mode_ != BallMode::kNone) {
    const double forced =
        (mode_ == BallMode::kEquality ? ne : std::max(0.0, ne - R_)) / x_.norm();
    sigma = std::max(sigma, forced / lambda_);
  }
  if (!(sigma > 0.0) || !std::isfinite(sigma)) sigma = 1.0 / lambda_;
  double lo = 0.0, hi = kInf;  // H(lo) < 0 < H(hi)
  double H = 0.0, dH = 0.0;
  *converged = false;
  for (int it = 0; it < kMaxSecularIter; ++it) {
    ++*iterations;
    EvalSecular(sigma, true, &H, &dH);
    if (std::abs(H) <= kSecularTol) {
      *converged = true;
      break;
    }
    if (H < 0.0) {
      lo = sigma;
    } else {
      hi = sigma;
    }
    if (hi < kInf && hi - lo <= kBracketRelWidth * hi) {
      // The root is pinned to a few ulps; H's residual is rounding.
      *converged = true;
      break;
    }
    double next = sigma - H / dH;
    if (!(next > lo && next < hi)) {
      if (hi == kInf) {
        next = 4.0 * std::max(sigma, lo);
      } else if (lo == 0.0) {
        next = 0.25 * hi;
      } else {
        next = hi > 4.0 * lo ? std::sqrt(lo * hi) : 0.5 * (lo + hi);
      }
    }
    sigma = next;
  }
  // D_ holds D(sigma) of the last evaluation. Certificate: Lambda = D/||D|| and, from the
  // stationarity D (A + I/sigma) + G + mu x' = 0, mu = kappa w / (sigma beta).
  const double nD = D_.norm();
  Lt_ = D_ / nD;
  if (kappa_ > 0.0) mu_ = (kappa_ / sigma_beta_) * w_;
  binding_ = kappa_ > 0.0;
}

// lambda = 0 (R4): the minimum-norm minimiser in closed form (the sigma -> infinity limit of R3).
void AliceStepSolver::Impl::SolveLambdaZero() {
  Lt_.setZero();
  mu_.setZero();
  kappa_ = 0.0;
  double x_null2 = 0.0, sum_range = 0.0;
  for (Eigen::Index j = 0; j < n_; ++j) {
    if (null_mask_(j) > 0.0) {
      D_.col(j).setZero();
      x_null2 += x_(j) * x_(j);
    } else {
      D_.col(j) = G_.col(j) / -a_(j);
      sum_range += x_(j) * x_(j) / a_(j);
    }
  }
  if (mode_ == BallMode::kNone) return;
  w_ = e_;
  w_.noalias() += D_ * x_;
  const double nw = w_.norm();
  if (mode_ == BallMode::kEquality) {
    kappa_ = nw > 0.0 ? 1.0 : 0.0;
  } else {
    kappa_ = nw > R_ ? 1.0 - R_ / nw : 0.0;
  }
  binding_ = kappa_ > 0.0;
  if (kappa_ == 0.0) return;
  if (x_null2 > kXNullRelTol * kXNullRelTol * x_.squaredNorm()) {
    // Free directions: null(S) columns meet the constraint at no cost; the least-norm move is
    // along x_null / ||x_null||^2, and the multiplier is 0 (the constraint costs nothing).
    for (Eigen::Index j = 0; j < n_; ++j)
      if (null_mask_(j) > 0.0) D_.col(j) -= (kappa_ * x_(j) / x_null2) * w_;
  } else {
    // u_j = (x_j / a_j) / sum_i (x_i^2 / a_i): the A-weighted least move; mu = kappa w / sum.
    for (Eigen::Index j = 0; j < n_; ++j)
      if (null_mask_(j) == 0.0) D_.col(j) -= (kappa_ * x_(j) / a_(j) / sum_range) * w_;
    mu_ = (kappa_ / sum_range) * w_;
  }
}

// SPECTRAL, lambda > 0, r >= 2, n >= 2 (R5): a primal barrier method on
//   min <G, D> + 1/2 sum a_j ||d_j||^2 + lambda s
//   s.t. F = [[s I_r, D], [D', s I_n]] > 0   (||D||_2 < s),   g = R^2 - ||e + D x||^2 > 0,
// with D = D0 + Y P' (P = I; on kEquality, D0 = -e x'/||x||^2 and P an orthonormal basis of
// x-perp), to a certified gap of kSpectralRelGap; then Newton on the KKT system (R6) from the
// barrier's primal-dual point (Z = F^-1 / t, nu = 2 / (t g)). Certificate:
// Lambda = -2 Z12 / lambda, with ||Lambda||_* <= tr(Z) / lambda = 1 since Z >= 0.
void AliceStepSolver::Impl::SolveSpectral(int* iterations, bool* converged) {
  const Eigen::Index r = r_, n = n_;
  *iterations = 0;
  *converged = true;
  // The FROBENIUS solution is a good strictly-feasible start (and the D = 0 test below is
  // exact). It also fills Lt_/mu_, overwritten here.
  int frob_it = 0;
  bool frob_ok = true;
  SolveFrobeniusPositiveLambda(&frob_it, &frob_ok);
  const Mat D_frob = D_;
  // D = 0 iff 0 is feasible and ||G + nu e x'||_* <= lambda; with the ball strictly inactive
  // at 0, nu = 0.
  const double ne = e_.norm();
  if ((mode_ == BallMode::kNone || (mode_ == BallMode::kBall && ne < R_)) &&
      NuclearNorm(G_) <= lambda_) {
    D_.setZero();
    Lt_ = G_ / -lambda_;
    mu_.setZero();
    binding_ = false;
    return;
  }
  const bool ball = mode_ == BallMode::kBall;
  // The constraint is steered through xs_, not x_ (as in R3): a null(S) column whose lever is
  // rounding-sized costs nothing but the lambda term, so with x_ the barrier would meet the
  // ball there with a gain of ~1/lever. With xs_ the problem is symmetric under d_j -> -d_j on
  // such a column, so its (unique) central path and the polish keep d_j = 0, and
  // e + D x = e + D xs_. Elsewhere xs_ = x_.
  Mat P;   // n x nq
  Mat D0 = Mat::Zero(r, n);
  if (mode_ == BallMode::kEquality) {
    // Householder reflector mapping xs to a multiple of e_1: its columns 2..n span xs-perp.
    Vec v = xs_;
    const double nx = xs_.norm();
    v(0) += (xs_(0) >= 0.0 ? nx : -nx);
    Mat Hh = Mat::Identity(n, n) - (2.0 / v.squaredNorm()) * v * v.transpose();
    P = Hh.rightCols(n - 1);
    D0 = (-1.0 / xs_.squaredNorm()) * e_ * xs_.transpose();
  } else {
    P = Mat::Identity(n, n);
  }
  const Eigen::Index nq = P.cols();
  const Eigen::Index N = r * nq + 1;  // vec(Y) (column-major) and s
  const Mat PAP = P.transpose() * a_.asDiagonal() * P;
  // Start: Y from the FROBENIUS solution pulled 10% toward the ball's centre (strictly inside).
  Mat Dstart = D_frob;
  if (ball) {
    const Mat Dc = (-1.0 / xs_.squaredNorm()) * e_ * xs_.transpose();  // e + Dc xs = 0
    Dstart = 0.9 * D_frob + 0.1 * Dc;
  }
  Mat Y = (Dstart - D0) * P;
  const double dscale = std::max({D_frob.norm(), G_.norm() / (a_.maxCoeff() + lambda_),
                                  ball || mode_ == BallMode::kEquality ? ne / xs_.norm() : 0.0,
                                  std::numeric_limits<double>::min()});
  double s = 1.5 * SpectralNorm(D0 + Y * P.transpose()) + 0.5 * dscale;
  const double theta = static_cast<double>(r + n) + (ball ? 1.0 : 0.0);

  Mat D(r, n), F(r + n, r + n), X(r + n, r + n), Hs(N, N);
  Vec grad(N), step(N), xq = P.transpose() * xs_, w(r);
  // Sets D, X = F^-1, w and g at (Yc, sc); false outside the domain.
  auto feasible = [&](const Mat& Yc, double sc, double* g) {
    D = D0 + Yc * P.transpose();
    if (!(sc > 0.0)) return false;
    F.setZero();
    F.topLeftCorner(r, r).diagonal().setConstant(sc);
    F.bottomRightCorner(n, n).diagonal().setConstant(sc);
    F.topRightCorner(r, n) = D;
    F.bottomLeftCorner(n, r) = D.transpose();
    Eigen::LLT<Mat> llt(F);
    if (llt.info() != Eigen::Success) return false;
    for (Eigen::Index i = 0; i < r + n; ++i)
      if (!(llt.matrixL()(i, i) > 0.0)) return false;
    *g = 1.0;
    if (ball) {
      w = e_ + D * xs_;
      *g = R_ * R_ - w.squaredNorm();
      if (!(*g > 0.0)) return false;
    }
    X = llt.solve(Mat::Identity(r + n, r + n));
    return true;
  };
  double g = 1.0;
  if (!feasible(Y, s, &g)) {
    // Cannot happen in exact arithmetic; fall back to the FROBENIUS answer (not exact).
    D_ = D_frob;
    *converged = false;
    return;
  }
  const double f_scale =
      std::max({std::abs((G_.cwiseProduct(D)).sum()) +
                    0.5 * (D * a_.asDiagonal() * D.transpose()).trace() + lambda_ * s,
                lambda_ * s, std::numeric_limits<double>::min()});
  // Derivatives at the current point, split as t (g0, H0) + (g1, H1): objective and barrier.
  Vec g0(N), g1(N);
  Mat H0 = Mat::Zero(N, N), H1(N, N);
  for (Eigen::Index b = 0; b < nq; ++b)
    for (Eigen::Index d = 0; d < nq; ++d)
      for (Eigen::Index a = 0; a < r; ++a) H0(a + r * b, a + r * d) = PAP(b, d);
  auto derivatives = [&]() {
    const Mat X11 = X.topLeftCorner(r, r), X12P = X.topRightCorner(r, n) * P;
    const Mat PX22P = P.transpose() * X.bottomRightCorner(n, n) * P;
    const Mat X2 = X * X;
    const Mat X2_12P = X2.topRightCorner(r, n) * P;
    const Mat grad0 = (G_ + D * a_.asDiagonal()) * P;
    for (Eigen::Index b = 0; b < nq; ++b) {
      for (Eigen::Index a = 0; a < r; ++a) {
        const Eigen::Index k = a + r * b;
        g0(k) = grad0(a, b);
        g1(k) = -2.0 * X12P(a, b) + (ball ? 2.0 * w(a) * xq(b) / g : 0.0);
        for (Eigen::Index d = 0; d < nq; ++d) {
          for (Eigen::Index c = 0; c < r; ++c) {
            double h = 2.0 * (X11(a, c) * PX22P(b, d) + X12P(a, d) * X12P(c, b));
            if (ball) {
              if (a == c) h += 2.0 * xq(b) * xq(d) / g;
              h += 4.0 * w(a) * xq(b) * w(c) * xq(d) / (g * g);
            }
            H1(k, c + r * d) = h;
          }
        }
        H1(k, N - 1) = H1(N - 1, k) = 2.0 * X2_12P(a, b);
      }
    }
    g0(N - 1) = lambda_;
    g1(N - 1) = -X.trace();
    H1(N - 1, N - 1) = X.squaredNorm();  // tr(X I X I)
  };
  // t_0: the t whose centre the start is closest to, min_t ||t g0 + g1|| in the barrier's
  // H1^-1 norm (Boyd & Vandenberghe 11.3.1); at least theta / f_scale (gap ~ the scale).
  derivatives();
  double t = theta / f_scale;
  {
    Eigen::LDLT<Mat> ldlt(H1);
    const Vec h0 = ldlt.solve(g0);
    const double t_fit = -h0.dot(g1) / h0.dot(g0);
    if (std::isfinite(t_fit) && t_fit > t) t = t_fit;
  }
  bool done = false;
  for (int outer = 0; outer < kMaxBarrierOuter && !done; ++outer) {
    double prev_dec2 = kInf;
    for (int it = 0; it < kMaxNewtonPerCentering; ++it) {
      ++*iterations;
      derivatives();
      grad = t * g0 + g1;
      Hs = t * H0 + H1;
      Eigen::LDLT<Mat> ldlt(Hs);
      step = ldlt.solve(-grad);
      const double dec2 = -grad.dot(step);
      if (!std::isfinite(dec2) || dec2 < 0.0) {
        *converged = false;
        done = true;
        break;
      }
      // Centred: the decrement is at its tolerance, or at its rounding floor (see
      // kStagnationRatio).
      if (0.5 * dec2 <= kNewtonDecrementTol) break;
      if (dec2 < kQuadraticRegion * kQuadraticRegion && dec2 > kStagnationRatio * prev_dec2)
        break;
      prev_dec2 = dec2;
      const double dec = std::sqrt(dec2);
      double alpha = dec < kQuadraticRegion ? 1.0 : 1.0 / (1.0 + dec);
      Mat Ynew(r, nq);
      double snew = s;
      bool ok = false;
      for (int h = 0; h < kMaxFeasibilityHalvings; ++h, alpha *= 0.5) {
        for (Eigen::Index b = 0; b < nq; ++b)
          for (Eigen::Index a = 0; a < r; ++a) Ynew(a, b) = Y(a, b) + alpha * step(a + r * b);
        snew = s + alpha * step(N - 1);
        if (feasible(Ynew, snew, &g)) {
          ok = true;
          break;
        }
      }
      if (!ok) {
        feasible(Y, s, &g);  // restore D, X, w, g at the current point
        *converged = false;
        done = true;
        break;
      }
      Y = Ynew;
      s = snew;
      if (it + 1 == kMaxNewtonPerCentering) *converged = false;
    }
    if (done) break;
    if (theta / t <= kSpectralRelGap * f_scale) break;
    t *= kBarrierGrowth;
    if (outer + 1 == kMaxBarrierOuter) *converged = false;
  }
  // R6: polish. The barrier's accuracy is capped near sqrt(eps): the LMI slack s - sigma_1(D)
  // ~ 1/t is computed by cancellation from O(1) numbers, so F^-1 (and the Newton step) loses
  // the digits that a smaller gap would need. Newton's method on the exact KKT system, with
  // the dual matrix Z as an unknown and the complementarity written as F Z + Z F = 0 (no
  // inverse of F anywhere), converges quadratically from the barrier's point when the
  // solution is strictly complementary (AHO); it is accepted only if the result verifies.
  const Mat Zc = X / t;                          // the dual point of the last centre
  const double nu_c = ball ? 2.0 / (t * g) : 0.0;  // multiplier of (1/2)||w||^2 <= R^2/2
  const double f_barrier = (G_.cwiseProduct(D)).sum() +
                           0.5 * (D * a_.asDiagonal() * D.transpose()).trace() +
                           lambda_ * SpectralNorm(D);
  const double gap_barrier = theta / t;
  const Eigen::Index mF = r + n, nY = r * nq, nZ = mF * (mF + 1) / 2;
  // The ball is taken as active when its multiplier, in objective units, dominates its slack.
  const bool active = ball && nu_c * R_ * R_ / f_scale > g / (R_ * R_);
  const Eigen::Index nU = nY + 1 + nZ + (active ? 1 : 0);
  auto unpack = [&](const Vec& u, Mat* Du, double* su, Mat* Zu, double* nuu) {
    Mat Yu(r, nq);
    for (Eigen::Index b = 0; b < nq; ++b)
      for (Eigen::Index a = 0; a < r; ++a) Yu(a, b) = u(a + r * b);
    *Du = D0 + Yu * P.transpose();
    *su = u(nY);
    Zu->resize(mF, mF);
    Eigen::Index k = nY + 1;
    for (Eigen::Index j = 0; j < mF; ++j)
      for (Eigen::Index i = 0; i <= j; ++i, ++k) (*Zu)(i, j) = (*Zu)(j, i) = u(k);
    *nuu = active ? u(nU - 1) : 0.0;
  };
  // KKT residual of L = f0 - <Z, F> + nu/2 (||w||^2 - R^2): stationarity in (Y, s),
  // complementarity F Z + Z F = 0 (upper triangle), and ||w||^2 = R^2 when active.
  // Every entry is a polynomial of degree <= 2 in the unknowns.
  auto residual = [&](const Vec& u, Vec* E) {
    Mat Du, Zu;
    double su = 0.0, nuu = 0.0;
    unpack(u, &Du, &su, &Zu, &nuu);
    E->resize(nU);
    Mat E1 = (G_ + Du * a_.asDiagonal()) * P - 2.0 * Zu.topRightCorner(r, n) * P;
    Vec wu;
    if (ball) wu = e_ + Du * xs_;
    if (active) E1 += nuu * wu * xq.transpose();
    for (Eigen::Index b = 0; b < nq; ++b)
      for (Eigen::Index a = 0; a < r; ++a) (*E)(a + r * b) = E1(a, b);
    (*E)(nY) = lambda_ - Zu.trace();
    Mat Fu = Mat::Zero(mF, mF);
    Fu.topLeftCorner(r, r).diagonal().setConstant(su);
    Fu.bottomRightCorner(n, n).diagonal().setConstant(su);
    Fu.topRightCorner(r, n) = Du;
    Fu.bottomLeftCorner(n, r) = Du.transpose();
    const Mat C = Fu * Zu + Zu * Fu;
    Eigen::Index k = nY + 1;
    for (Eigen::Index j = 0; j < mF; ++j)
      for (Eigen::Index i = 0; i <= j; ++i, ++k) (*E)(k) = C(i, j);
    if (active) (*E)(nU - 1) = wu.squaredNorm() - R_ * R_;
  };
  Vec u(nU);
  for (Eigen::Index b = 0; b < nq; ++b)
    for (Eigen::Index a = 0; a < r; ++a) u(a + r * b) = Y(a, b);
  u(nY) = s;
  {
    Eigen::Index k = nY + 1;
    for (Eigen::Index j = 0; j < mF; ++j)
      for (Eigen::Index i = 0; i <= j; ++i, ++k) u(k) = Zc(i, j);
  }
  if (active) u(nU - 1) = nu_c;
  // Per-unknown scales for the Jacobian's differences (exact for a quadratic map up to
  // rounding, whatever the step; steps of the variables' own size keep the rounding small).
  Vec h(nU);
  const double y_scale = std::max(Y.cwiseAbs().maxCoeff(), dscale);
  for (Eigen::Index i = 0; i < nY; ++i) h(i) = y_scale;
  h(nY) = std::max(s, dscale);
  for (Eigen::Index i = nY + 1; i < nY + 1 + nZ; ++i) h(i) = lambda_;
  if (active) h(nU - 1) = std::max(nu_c, f_scale / (R_ * R_));
  Vec E, Ep, Em, En;
  residual(u, &E);
  Mat J(nU, nU);
  for (int it = 0; it < kMaxPolishIter; ++it) {
    ++*iterations;
    for (Eigen::Index j = 0; j < nU; ++j) {
      Vec up = u, um = u;
      up(j) += h(j);
      um(j) -= h(j);
      residual(up, &Ep);
      residual(um, &Em);
      J.col(j) = (Ep - Em) / (2.0 * h(j));
    }
    const Vec un = u + J.fullPivLu().solve(-E);
    residual(un, &En);
    if (!(En.norm() < E.norm())) break;  // at the rounding floor (or not converging)
    u = un;
    E = En;
  }
  Mat Dp, Zp;
  double sp = 0.0, nup = 0.0;
  unpack(u, &Dp, &sp, &Zp, &nup);
  bool polished = false;
  {
    Eigen::SelfAdjointEigenSolver<Mat> ez(Zp, Eigen::EigenvaluesOnly);
    const double sigma1 = SpectralNorm(Dp);
    const double f_pol = (G_.cwiseProduct(Dp)).sum() +
                         0.5 * (Dp * a_.asDiagonal() * Dp.transpose()).trace() +
                         lambda_ * sigma1;
    const Vec wp = ball ? Vec(e_ + Dp * xs_) : Vec();
    const double e_scale = G_.norm() + (Dp * a_.asDiagonal()).norm() + lambda_ * (1.0 + sp) +
                           (ball ? R_ * R_ + nup * R_ * xs_.norm() : 0.0);
    polished = E.allFinite() && Dp.allFinite() && E.norm() <= kPolishResidualTol * e_scale &&
               ez.eigenvalues().minCoeff() >= -kPolishPsdTol * lambda_ &&
               sp >= sigma1 * (1.0 - kPolishPsdTol) && nup >= 0.0 &&
               (!ball || active || wp.norm() <= R_) &&
               f_pol <= f_barrier + kPolishPsdTol * f_scale &&
               f_pol >= f_barrier - gap_barrier - kPolishPsdTol * f_scale;
  }
  const Mat& Zs = polished ? Zp : Zc;
  D_ = polished ? Dp : D;
  Lt_ = (-2.0 / lambda_) * Zs.topRightCorner(r, n);
  // tr Z = lambda and Z >= 0 give 2 ||Z12||_* <= tr Z, i.e. ||Lambda||_* <= 1, up to rounding.
  const double nuc = NuclearNorm(Lt_);
  if (nuc > 1.0) Lt_ /= nuc;
  if (ball) w = e_ + D_ * xs_;
  binding_ = mode_ == BallMode::kEquality ||
             (polished ? active : (ball && g <= kSpectralBindingRel * R_ * R_));
  if (ball) {
    mu_ = (polished ? nup : nu_c) * w;
  } else if (mode_ == BallMode::kEquality) {
    const Mat R0 = G_ + D_ * a_.asDiagonal() + lambda_ * Lt_;
    mu_ = (R0 * xs_) / -xs_.squaredNorm();
  } else {
    mu_.setZero();
  }
}

void AliceStepSolver::Impl::Solve(const AliceStepProblem& p, AliceStepSolution* out) {
  const Eigen::Index n = n_, m = m_, r = r_;
  out->iterations = 0;
  out->constraint_active = false;
  if (out->K.rows() != m || out->K.cols() != n) out->K.resize(m, n);
  if (out->norm_subgradient.rows() != n || out->norm_subgradient.cols() != n)
    out->norm_subgradient.resize(n, n);
  if (out->constraint_multiplier.size() != n) out->constraint_multiplier.resize(n);
  out->norm_subgradient.setZero();
  out->constraint_multiplier.setZero();

  // REQUIRES checks: a violation is reported, never a crash or a NaN.
  const bool have_zx = p.z_t.size() == n && p.x_prev.size() == n && p.z_t.allFinite() &&
                       p.x_prev.allFinite();
  const bool shapes_ok = p.S.rows() == n && p.S.cols() == n && p.Z.rows() == n &&
                         p.Z.cols() == n && p.K_prev.rows() == m && p.K_prev.cols() == n;
  const bool values_ok = shapes_ok && valid_ && p.S.allFinite() && p.Z.allFinite() &&
                         p.K_prev.allFinite() && std::isfinite(p.c) && p.eta > 0.0 &&
                         std::isfinite(p.eta) && p.beta > 0.0 && std::isfinite(p.beta) &&
                         p.lambda >= 0.0 && std::isfinite(p.lambda) &&
                         (!p.constrained || (have_zx && std::isfinite(p.radius)));
  if (!values_ok) {
    if (shapes_ok && p.K_prev.allFinite()) {
      out->K = p.K_prev;
    } else {
      out->K.setZero();
    }
    out->status = StepStatus::kInvalidInput;
    out->objective = kInf;
    out->constraint_value = kInf;
    out->certified_objective = out->certified_constraint = kInf;
    out->optimality_gap = out->kkt_residual = kInf;
    out->certified = false;
    return;
  }
  const double eta = p.eta, beta = p.beta;
  lambda_ = p.lambda;
  const bool frobenius = p.norm == LambdaNorm::kFrobenius;

  // R1: reduce to W = U'Y.
  Zr_.noalias() = U_.transpose() * p.Z;
  Wp_.noalias() = UtB_ * p.K_prev;

  // R2: eigen-coordinates of S (symmetrised; negative rounding clamped to 0).
  Sw_ = 0.5 * (p.S + p.S.transpose());
  JacobiEigen(&Sw_, &V_);
  for (Eigen::Index j = 0; j < n; ++j) s_(j) = std::max(0.0, Sw_(j, j));
  if (have_zx) x_.noalias() = V_.transpose() * p.x_prev;
  const double s_null_tol = SNullTolerance(p.S, p.s_terms);
  for (Eigen::Index j = 0; j < n; ++j) {
    const bool null = !(s_(j) > s_null_tol);
    // On null(S) the curvature is 0, or at least (v'x)^2 when x x' is a term of S (header).
    // A component below kXNullRelTol ||x|| is rounding and stays null (no floor, not used).
    const double floor = null && p.x_prev_in_S && have_zx &&
                                 std::abs(x_(j)) > kXNullRelTol * p.x_prev.norm()
                             ? x_(j) * x_(j)
                             : 0.0;
    null_mask_(j) = null && !(floor > 0.0) ? 1.0 : 0.0;
    a_(j) = null ? (eta + beta) * floor : (eta + beta) * s_(j);
    xs_(j) = null_mask_(j) > 0.0 && have_zx &&
                     !(std::abs(x_(j)) > kXNullRelTol * p.x_prev.norm())
                 ? 0.0
                 : x_(j);
  }
  ZrV_.noalias() = Zr_ * V_;
  if (lambda_ > 0.0) {
    WpV_.noalias() = Wp_ * V_;
  } else {
    WpV_.setZero();  // lambda = 0: the reference point is 0 (minimum-norm W)
  }
  // G = eta Zr V + (eta + beta) W_ref S V = eta Zr V + W_ref V diag(a). On null(S) Z v = 0
  // in exact arithmetic: only the curvature floor's part (if any) remains.
  for (Eigen::Index j = 0; j < n; ++j) {
    if (null_mask_(j) > 0.0) {
      G_.col(j).setZero();
    } else if (!(s_(j) > s_null_tol)) {
      G_.col(j) = a_(j) * WpV_.col(j);
    } else {
      G_.col(j) = eta * ZrV_.col(j) + a_(j) * WpV_.col(j);
    }
  }

  // The constraint (Eq. (9) [k]: ||x_hat_t(K)|| <= radius), reduced.
  double zperp2 = 0.0;
  if (have_zx) {
    zr_.noalias() = U_.transpose() * p.z_t;
    zperp_ = p.z_t;
    zperp_.noalias() -= U_ * zr_;
    zperp2 = zperp_.squaredNorm();
  }
  mode_ = BallMode::kNone;
  R_ = 0.0;
  binding_ = false;
  bool infeasible = false;
  if (p.constrained) {
    e_ = zr_;
    e_.noalias() += WpV_ * x_;  // U'z + W_ref x_{t-1}
    const double R2 = p.radius * p.radius - zperp2;
    const double ne = e_.norm();
    const double reach = ne + (R2 > 0.0 ? std::sqrt(R2) : 0.0);
    if (r == 0 || !(x_.norm() * kXNegligible > reach)) {
      // x_hat does not depend on K: every K is equally (in)feasible; J decides.
      infeasible = !(std::sqrt(zperp2 + ne * ne) <= p.radius);
    } else if (p.radius < 0.0 || R2 < 0.0) {
      infeasible = true;
      mode_ = BallMode::kEquality;
    } else if (R2 == 0.0) {
      mode_ = BallMode::kEquality;  // feasible, but only on the affine set
    } else {
      mode_ = BallMode::kBall;
      R_ = std::sqrt(R2);
    }
  }

  int iterations = 0;
  bool converged = true;
  const bool rank_one = r == 1 || n == 1;
  if (r == 0) {
    // B = 0 (to rounding): Y = 0 for every K; the minimum-norm K is 0.
  } else if (lambda_ == 0.0) {
    SolveLambdaZero();
  } else if (frobenius || rank_one) {
    // A Delta with one row or column has ||.||_2 = ||.||_F: the FROBENIUS solver is exact.
    SolveFrobeniusPositiveLambda(&iterations, &converged);
  } else {
    SolveSpectral(&iterations, &converged);
  }

  // Back to K (R1): W V = W_ref V + D, K = B^+ U W.
  double objective = 0.5 * eta * p.c;
  double xhat_r2 = 0.0;
  if (r > 0) {
    Wt_ = WpV_ + D_;
    W_.noalias() = Wt_ * V_.transpose();
    out->K.noalias() = BpU_ * W_;
    // J = eta/2 c + eta <Zr V, W V> + 1/2 sum_j a_j ||(W V)_j||^2 + lambda ||D||.
    double quad = 0.0;
    // On null(S) the reported objective keeps S's own (rounding-sized) curvature, which the
    // solve ignored: it is what the certificate recomputes (a pinned column may carry a
    // large W_t). Elsewhere std::max(a_j, .) is a_j itself.
    for (Eigen::Index j = 0; j < n; ++j)
      quad += std::max(a_(j), (eta + beta) * s_(j)) * Wt_.col(j).squaredNorm();
    objective += eta * ZrV_.cwiseProduct(Wt_).sum() + 0.5 * quad;
    if (lambda_ > 0.0)
      objective += lambda_ * (frobenius || rank_one ? D_.norm() : SpectralNorm(D_));
    // Certificate (see the header): Lambda = U Lt V', p from mu.
    LtVt_.topRows(r).noalias() = Lt_ * V_.transpose();
    out->norm_subgradient.noalias() = U_ * LtVt_.topRows(r);
    if (have_zx) {
      xhat_r_ = zr_;
      xhat_r_.noalias() += Wt_ * x_;  // U' x_hat = U'z + W x_{t-1}
      xhat_r2 = xhat_r_.squaredNorm();
    }
    if (mode_ == BallMode::kBall || (mode_ == BallMode::kEquality && !infeasible)) {
      // p = nu x_hat with nu from mu = nu U'x_hat.
      const double nu = xhat_r2 > 0.0 ? std::max(0.0, mu_.dot(xhat_r_) / xhat_r2) : 0.0;
      out->constraint_multiplier.noalias() = U_ * xhat_r_;
      out->constraint_multiplier += zperp_;
      out->constraint_multiplier *= nu;
    } else if (mode_ == BallMode::kEquality) {
      out->constraint_multiplier.noalias() = U_ * mu_;
    }
    out->constraint_active = binding_;
  } else {
    out->K.setZero();
  }
  out->constraint_value = have_zx ? std::sqrt(xhat_r2 + zperp2) : 0.0;
  out->objective = objective;
  out->iterations = iterations;
  out->status = infeasible   ? StepStatus::kInfeasible
                : converged  ? StepStatus::kOptimal
                             : StepStatus::kMaxIter;
  Certify(p, s_null_tol, out);
}

void AliceStepSolver::Impl::Certify(const AliceStepProblem& p, double s_null_tol,
                                    AliceStepSolution* out) {
  using LD = long double;
  const Eigen::Index n = n_, r = r_;
  // Delta with one row or column: the two norms coincide (the solver used FROBENIUS too).
  const bool frobenius_norms = p.norm == LambdaNorm::kFrobenius || r == 1 || n == 1;
  const bool infeasible = out->status == StepStatus::kInfeasible;
  const bool have_zx = p.z_t.size() == n && p.x_prev.size() == n;
  const LD eta = p.eta, beta = p.beta, lambda = p.lambda;
  // The problem's own data (S symmetrised as the solver reads it), K as returned.
  Sl_ = p.S.cast<LD>();
  for (Eigen::Index i = 0; i < n; ++i)
    for (Eigen::Index j = i + 1; j < n; ++j) Sl_(i, j) = Sl_(j, i) = (Sl_(i, j) + Sl_(j, i)) / 2;
  if (have_zx) {
    xl_ = p.x_prev.cast<LD>();
  } else {
    xl_.setZero();
  }
  if (p.x_prev_in_S && have_zx) {
    // S' (header): S plus the curvature floor (v'x)^2 on S's null directions.
    Hl_ = Sl_;
    JacobiEigen(&Hl_, &Vl_);
    for (Eigen::Index j = 0; j < n; ++j) {
      const LD xv = Vl_.col(j).dot(xl_);
      if (Hl_(j, j) > LD(s_null_tol) || !(std::abs(xv) > LD(kXNullRelTol) * xl_.norm())) continue;
      const LD lift = xv * xv - std::max(LD(0), Hl_(j, j));
      if (lift > 0) Sl_.noalias() += lift * Vl_.col(j) * Vl_.col(j).transpose();
    }
  }
  Zl_ = p.Z.cast<LD>();
  Kl_ = out->K.cast<LD>();
  Yl_.noalias() = Bl_.lazyProduct(Kl_);  // Y = B K
  Kl_ = p.K_prev.cast<LD>();
  Dl_ = Yl_;
  Dl_.noalias() -= Bl_.lazyProduct(Kl_);  // Delta = B K - B K_t
  // Eq. (9) [k] objective through the statistics (Eqs. (7) [fhat], (8)):
  // J = eta/2 c + eta tr(Z'Y) + (eta + beta)/2 tr(Y S Y').
  Ml_.noalias() = Yl_.lazyProduct(Sl_);
  const LD c_term = eta * LD(p.c) / 2;
  const LD lin = eta * Zl_.cwiseProduct(Yl_).sum();
  const LD quad = (eta + beta) * Ml_.cwiseProduct(Yl_).sum() / 2;
  Ll_ = out->norm_subgradient.cast<LD>();
  LD norm_delta = 0, dual_norm = 0;
  if (lambda > 0) {
    if (frobenius_norms) {
      norm_delta = Dl_.norm();
      dual_norm = Ll_.norm();
    } else {  // SPECTRAL with a Delta of rank > 1: not the hot path (it allocates anyway)
      norm_delta = Eigen::JacobiSVD<LMat>(Dl_).singularValues()(0);
      dual_norm = Eigen::JacobiSVD<LMat>(Ll_).singularValues().sum();
    }
  }
  const LD f = c_term + lin + quad + lambda * norm_delta;
  const LD f_scale = std::abs(c_term) + std::abs(lin) + std::abs(quad) + lambda * norm_delta +
                     lambda * (Yl_ - Dl_).norm() + std::numeric_limits<LD>::min();
  if (dual_norm > 1) Ll_ /= dual_norm;  // a dual-feasible Lambda: the bound needs <= 1
  // x_hat = z + Y x (Eq. (5) [xhat]) and the multiplier: p = nu x_hat on a feasible step.
  LD xhat_norm = 0, nu = 0;
  if (have_zx) {
    xhl_ = p.z_t.cast<LD>();
    xhl_.noalias() += Yl_.lazyProduct(xl_);
    xhat_norm = xhl_.norm();
  }
  pl_.setZero();
  if (have_zx && p.constrained) {
    if (infeasible) {
      pl_ = out->constraint_multiplier.cast<LD>();
    } else if (xhat_norm > 0) {
      nu = std::max(LD(0), out->constraint_multiplier.cast<LD>().dot(xhl_) /
                               (xhat_norm * xhat_norm));
      pl_ = nu * xhl_;
    }
  }
  // M = eta Z + (eta + beta) Y S + lambda Lambda + p x', H = (eta + beta) S + nu x x'.
  Ml_ *= eta + beta;
  Ml_ += eta * Zl_ + lambda * Ll_;
  for (Eigen::Index j = 0; j < n; ++j) Ml_.col(j) += xl_(j) * pl_;
  Hl_ = (eta + beta) * Sl_;
  for (Eigen::Index j = 0; j < n; ++j) Hl_.col(j) += (nu * xl_(j)) * xl_;
  const LD st_scale =
      Bl_.norm() * (eta * Zl_.norm() + (eta + beta) * Yl_.norm() * Sl_.norm() +
                    lambda * Ll_.norm() + pl_.norm() * xl_.norm()) +
      std::numeric_limits<LD>::min();
  JacobiEigen(&Hl_, &Vl_);
  // H's null directions: S's (its rounding, scaled) where nu x x' adds nothing beyond rounding.
  const LD h_tol = (eta + beta) * LD(s_null_tol) +
                   LD(kJacobiEigenErrorFactor) * LD(n) * LD(kEps) * Hl_.norm();
  LD gap_quad = 0, null_residual = 0, h_min = std::numeric_limits<LD>::infinity();
  if (r > 0) {
    Mrl_.noalias() = Ul_.transpose().lazyProduct(Ml_);
    Tl_.noalias() = Mrl_.lazyProduct(Vl_);
    for (Eigen::Index j = 0; j < n; ++j) {
      const LD h = Hl_(j, j), t2 = Tl_.col(j).squaredNorm();
      if (h > h_tol) {
        gap_quad += t2 / (2 * h);
        h_min = std::min(h_min, h);
      } else {
        null_residual = std::max(null_residual, std::sqrt(t2) / st_scale);
      }
    }
  }
  LD gap = gap_quad;
  if (lambda > 0) gap += lambda * (norm_delta - Ll_.cwiseProduct(Dl_).sum());
  const LD radius = p.radius;
  if (have_zx && p.constrained) {
    if (infeasible) {
      gap -= pl_.dot(xhl_);
    } else {
      gap += nu * (radius * radius - xhat_norm * xhat_norm) / 2;
    }
  }
  // The bound's resolution for a double-precision K: a stationarity residual at the rounding
  // of its terms, eps st_scale, cannot be told from 0, and along H's least kept eigenvalue it
  // bounds a gap of (eps st_scale)^2 / (2 h_min). It matters only for ill-conditioned S with a
  // large gain along a weak direction (issue 10 (b): at s_min = 1e-14 s_max, Jacobi's
  // eigenvalue error eps ||S|| leaves a real gap ~1e-8 of |f| that a double-precision
  // eigendecomposition cannot avoid); a wrong answer's gap is far above it (the exp3 test:
  // 1e14 against ~1e8 by this formula).
  const LD gap_floor =
      std::isfinite(h_min) ? LD(kEps) * st_scale * LD(kEps) * st_scale / (2 * h_min) : LD(0);
  LD kkt = std::max(std::max(LD(0), gap - gap_floor) / f_scale, null_residual);
  if (dual_norm > 1) kkt = std::max(kkt, dual_norm - 1);
  if (have_zx && p.constrained && !infeasible && xhat_norm > radius)
    kkt = std::max(kkt, (xhat_norm - radius) / (radius + LD(p.z_t.norm()) +
                                                std::numeric_limits<LD>::min()));
  out->certified_objective = static_cast<double>(f);
  out->certified_constraint = static_cast<double>(xhat_norm);
  out->optimality_gap = static_cast<double>(gap);
  out->kkt_residual = static_cast<double>(kkt);
  // The reported objective is a double-precision evaluation in S's eigen-coordinates: its
  // eigenvalues carry Jacobi's error eps ||S|| each, so it errs by up to ~eps ||S|| ||Y||^2
  // (besides eps times its other terms), however small |f| is against that.
  const LD f_rounding = LD(kEps) * (eta * Zl_.norm() * Yl_.norm() +
                                    (eta + beta) * Sl_.norm() * Yl_.squaredNorm() / 2);
  out->certified = out->status != StepStatus::kInvalidInput && std::isfinite(out->kkt_residual) &&
                   out->kkt_residual <= kCertificateTol &&
                   std::abs(f - LD(out->objective)) <=
                       LD(kCertificateTol) * f_scale + LD(kObjectiveRoundingFactor) * f_rounding &&
                   std::abs(xhat_norm - LD(out->constraint_value)) <=
                       LD(kCertificateTol) * (xhat_norm + radius + std::numeric_limits<LD>::min());
}

AliceStepSolver::AliceStepSolver(const Mat& B) : impl_(std::make_shared<Impl>(B)) {}

void AliceStepSolver::Solve(const AliceStepProblem& p, AliceStepSolution* out) {
  impl_->Solve(p, out);
}

void AliceStepSolver::Certify(const AliceStepProblem& p, AliceStepSolution* s) {
  if (!impl_->valid_ || s->K.rows() != impl_->m_ || s->K.cols() != impl_->n_ ||
      p.S.rows() != impl_->n_ || p.S.cols() != impl_->n_ || p.Z.rows() != impl_->n_ ||
      p.Z.cols() != impl_->n_ || p.K_prev.rows() != impl_->m_ || p.K_prev.cols() != impl_->n_ ||
      s->norm_subgradient.rows() != impl_->n_ || s->norm_subgradient.cols() != impl_->n_ ||
      s->constraint_multiplier.size() != impl_->n_) {
    s->certified = false;
    s->optimality_gap = s->kkt_residual = kInf;
    return;
  }
  impl_->Certify(p, SNullTolerance(p.S, p.s_terms), s);
}

}  // namespace alicebench
