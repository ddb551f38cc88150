// Tests of the per-step solver of Alice, Eq. (9) [k]:
//   - the optimality (KKT) conditions, verified from the solution's certificate on many random
//     instances of every kind (rank of B, S singular or not, lambda = 0 or not, constraint
//     absent / inactive / active / infeasible, x_{t-1} = 0), both norms;
//   - agreement with an independent general conic solver (cvxopt, run live by
//     tests/reference/alice_socp_cvxopt.py), infeasible and degenerate instances included;
//   - Eq. (18) [regA] at the solver level; edge cases; Solve() does not allocate.
#include "worker/solvers/alice_solver.h"

#include <unistd.h>

#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

// Allocation counting for the "Solve does not allocate" test: the binary replaces malloc with
// a forwarder to glibc's own (a supported glibc interposition). Not under ASan/TSan, which
// interpose malloc themselves.
#if !defined(__SANITIZE_ADDRESS__) && !defined(__SANITIZE_THREAD__)
#define ALICEBENCH_COUNT_MALLOC 1
extern "C" void* __libc_malloc(size_t size);
namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_mallocs{0};
}  // namespace
extern "C" void* malloc(size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_mallocs.fetch_add(1);
  return __libc_malloc(size);
}
#endif

namespace alicebench {
namespace {

using nlohmann::json;

// ---------------------------------------------------------------------------------------
// Independent linear algebra for the checks (Eigen's SVD, not the solver's Jacobi).

// Rank decisions in the test: singular values below 1e-10 sigma_max are zero. The generator
// builds rank-deficient B as products, whose spurious singular values are ~1e-16 sigma_max,
// and full-rank B with sigma_min/sigma_max far above 1e-10.
constexpr double kTestRankTol = 1e-10;

Mat Pinv(const Mat& M) {
  if (M.size() == 0) return Mat::Zero(M.cols(), M.rows());
  Eigen::JacobiSVD<Mat> svd(M, Eigen::ComputeThinU | Eigen::ComputeThinV);
  const Vec& s = svd.singularValues();
  Vec sinv = Vec::Zero(s.size());
  for (int i = 0; i < s.size(); ++i)
    if (s(i) > kTestRankTol * s(0)) sinv(i) = 1.0 / s(i);
  return svd.matrixV() * sinv.asDiagonal() * svd.matrixU().transpose();
}

double Nuclear(const Mat& M) {
  return M.size() == 0 ? 0.0 : Eigen::JacobiSVD<Mat>(M).singularValues().sum();
}
double Spectral(const Mat& M) {
  return M.size() == 0 ? 0.0 : Eigen::JacobiSVD<Mat>(M).singularValues()(0);
}

// ---------------------------------------------------------------------------------------
// Random instances built like the controller builds them (SPEC section 3): S, Z, c are sums
// over samples (x_{i-1}, z_i = A x_{i-1} + w_i).

enum class Cons { kNone, kInactive, kActive, kInfeasible, kXZero };

struct Instance {
  Mat B;
  AliceStepProblem p;
  Cons cons = Cons::kNone;
  bool x_in_range_S = true;  // x_{t-1} x_{t-1}' is one of the terms of S
};

class Gen {
 public:
  explicit Gen(uint64_t seed) : rng_(seed) {}
  double N() { return normal_(rng_); }
  double U(double a, double b) { return std::uniform_real_distribution<double>(a, b)(rng_); }
  int I(int a, int b) { return std::uniform_int_distribution<int>(a, b)(rng_); }
  Mat RandN(Eigen::Index r, Eigen::Index c) {
    Mat M(r, c);
    for (Eigen::Index i = 0; i < M.size(); ++i) M.data()[i] = N();
    return M;
  }
  Vec RandV(Eigen::Index n) { return RandN(n, 1); }

 private:
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_;
};

struct InstanceSpec {
  int n = 3, m = 3;
  int rank_B = 3;    // < min(n, m): B = L R' with that inner dimension (0: B = 0)
  int samples = 6;   // < n: S singular
  double lambda_factor = 0.0;  // lambda = factor * ||gradient at K_prev||
  Cons cons = Cons::kNone;
  LambdaNorm norm = LambdaNorm::kFrobenius;
  bool x_outside_S = false;  // x_{t-1} drawn apart from the samples of S (degenerate)
  bool K_prev_zero = false;
};

Instance MakeInstance(Gen& g, const InstanceSpec& sp) {
  const int n = sp.n, m = sp.m;
  Instance in;
  in.cons = sp.cons;
  in.B = sp.rank_B >= std::min(n, m) ? g.RandN(n, m) : Mat(g.RandN(n, sp.rank_B) *
                                                           g.RandN(sp.rank_B, m));
  const Mat A = Mat::Identity(n, n) + 0.5 * g.RandN(n, n);
  AliceStepProblem& p = in.p;
  p.S = Mat::Zero(n, n);
  p.Z = Mat::Zero(n, n);
  p.c = 0.0;
  Vec x = Vec::Zero(n);
  for (int i = 0; i < sp.samples; ++i) {
    x = g.RandV(n);
    const Vec z = A * x + 0.1 * g.RandV(n);
    p.S += x * x.transpose();
    p.Z += z * x.transpose();
    p.c += z.squaredNorm();
  }
  p.s_terms = sp.samples;  // as the controller counts them: its rank tolerance
  in.x_in_range_S = !sp.x_outside_S && sp.samples > 0;
  p.x_prev = sp.x_outside_S || sp.samples == 0 ? g.RandV(n) : x;
  p.x_prev_in_S = in.x_in_range_S;  // the controller's case: x_{t-1} x_{t-1}' is in S
  p.z_t = A * p.x_prev + 0.1 * g.RandV(n);
  p.eta = g.U(0.0, 1.0) < 0.5 ? 1.0 : 10.0;
  p.beta = g.U(0.0, 1.0) < 0.5 ? 1.0 : 0.5;
  p.K_prev = sp.K_prev_zero ? Mat::Zero(m, n) : Mat(0.3 * g.RandN(m, n));
  p.norm = sp.norm;
  const Mat grad = p.eta * in.B.transpose() * p.Z +
                   (p.eta + p.beta) * in.B.transpose() * in.B * p.K_prev * p.S;
  p.lambda = sp.lambda_factor * grad.norm() / std::max(1e-300, in.B.norm());

  // The constraint's radius, chosen from the unconstrained answer (v_u) and the least
  // achievable ||x_hat|| (v_min = ||(I - B B^+) z||).
  const Vec zperp = p.z_t - in.B * (Pinv(in.B) * p.z_t);
  const double v_min = zperp.norm();
  p.constrained = sp.cons != Cons::kNone;
  if (sp.cons == Cons::kNone) return in;
  AliceStepSolver solver(in.B);
  AliceStepProblem q = p;
  q.constrained = false;
  AliceStepSolution s;
  solver.Solve(q, &s);
  const double v_u = (p.z_t + in.B * s.K * p.x_prev).norm();
  Cons c = sp.cons;
  if (c == Cons::kInfeasible && v_min < 1e-3 * p.z_t.norm()) c = Cons::kXZero;
  if (c == Cons::kActive && v_u - v_min < 1e-3 * v_u) c = Cons::kInactive;
  in.cons = c;
  switch (c) {
    case Cons::kInactive:
      p.radius = 1.5 * v_u + 0.1;
      break;
    case Cons::kActive:
      p.radius = v_min + g.U(0.2, 0.8) * (v_u - v_min);
      break;
    case Cons::kInfeasible:
      p.radius = g.U(0.3, 0.8) * v_min;
      break;
    case Cons::kXZero:
      p.x_prev.setZero();
      p.radius = 0.0;  // alpha ||x_{t-1}|| with x_{t-1} = 0
      break;
    case Cons::kNone:
      break;
  }
  return in;
}

// ---------------------------------------------------------------------------------------
// KKT conditions from the certificate (see alice_solver.h), in the original K coordinates.

struct KktTol {
  double stationarity;  // ||B'(...)|| relative to the size of its terms
  double gap;           // each complementarity product relative to the objective's scale
  double feasibility;   // ||x_hat|| <= radius (1 + feasibility)
  double dual_norm;     // dual norm of Lambda <= 1 + dual_norm
};

// FROBENIUS: the certificate is exact up to the secular-equation residual (|H| <= 1e-13) and
// the rounding of O(n^2) products, i.e. ~1e-14 relative; 1e-10 leaves a factor 1e4 for the
// conditioning of S (eigenvalue spreads up to ~1e4 in these instances).
constexpr KktTol kFrobeniusTol{1e-10, 1e-10, 1e-12, 1e-12};
// SPECTRAL: the barrier method's certified gap (1e-8 of the scale) is then polished by
// Newton on the KKT system (docs R6) to the same rounding level as FROBENIUS, so the same
// tolerances apply; a rejected polish (barrier accuracy, ~1e-7) would fail them.
constexpr KktTol kSpectralTol = kFrobeniusTol;

::testing::AssertionResult CheckKkt(const Instance& in, const AliceStepSolution& s,
                                    const KktTol& tol) {
  const Mat& B = in.B;
  const AliceStepProblem& p = in.p;
  const Eigen::Index n = B.rows(), m = B.cols();
  std::ostringstream why;
  if (s.K.rows() != m || s.K.cols() != n) return ::testing::AssertionFailure() << "K shape";
  if (!s.K.allFinite() || !s.norm_subgradient.allFinite() ||
      !s.constraint_multiplier.allFinite() || !std::isfinite(s.objective))
    return ::testing::AssertionFailure() << "non-finite output";
  const bool spectral = p.norm == LambdaNorm::kSpectral;
  const Mat Y = B * s.K, Delta = Y - B * p.K_prev;
  const double normD = spectral ? Spectral(Delta) : Delta.norm();
  const double lin = p.eta * (p.Z.cwiseProduct(Y)).sum();
  const double quad = 0.5 * (p.eta + p.beta) * (Y.transpose() * Y * p.S).trace();
  const double obj = 0.5 * p.eta * p.c + lin + quad + p.lambda * normD;
  const double obj_scale = std::abs(lin) + std::abs(quad) + p.lambda * normD +
                           p.lambda * (B * p.K_prev).norm() + 1e-300;
  const double obj_tol = 1e-12 * (obj_scale + 0.5 * p.eta * p.c);
  if (std::abs(obj - s.objective) > obj_tol)
    return ::testing::AssertionFailure() << "objective " << s.objective << " vs " << obj;

  const Mat& L = s.norm_subgradient;
  const Vec& pm = s.constraint_multiplier;
  const Vec x = p.x_prev.size() == n ? p.x_prev : Vec::Zero(n);
  // Stationarity: B'(eta Z + (eta + beta) Y S + lambda Lambda + p x') = 0.
  const Mat R = B.transpose() * (p.eta * p.Z + (p.eta + p.beta) * Y * p.S + p.lambda * L +
                                 pm * x.transpose());
  const double st_scale = B.norm() * (p.eta * p.Z.norm() + (p.eta + p.beta) * Y.norm() *
                                      p.S.norm() + p.lambda * L.norm() + pm.norm() * x.norm()) +
                          1e-300;
  if (R.norm() > tol.stationarity * st_scale)
    return ::testing::AssertionFailure()
           << "stationarity residual " << R.norm() << " > " << tol.stationarity << " * "
           << st_scale;
  // Lambda in the subdifferential of the norm at Delta.
  if (p.lambda > 0.0) {
    const double dual = spectral ? Nuclear(L) : L.norm();
    if (dual > 1.0 + tol.dual_norm)
      return ::testing::AssertionFailure() << "dual norm of Lambda " << dual << " > 1";
    const double comp = p.lambda * (normD - L.cwiseProduct(Delta).sum());
    if (std::abs(comp) > tol.gap * obj_scale)
      return ::testing::AssertionFailure()
             << "lambda (||Delta|| - <Lambda, Delta>) = " << comp << ", scale " << obj_scale;
  } else if (L.norm() != 0.0) {
    return ::testing::AssertionFailure() << "Lambda != 0 with lambda = 0";
  }
  // The constraint.
  const Vec xhat = p.z_t.size() == n ? Vec(p.z_t + Y * x) : Vec::Zero(n);
  if (p.z_t.size() == n && std::abs(s.constraint_value - xhat.norm()) > 1e-12 * (1.0 + xhat.norm()))
    return ::testing::AssertionFailure()
           << "constraint_value " << s.constraint_value << " vs " << xhat.norm();
  const Mat PB = B * Pinv(B);
  if (!p.constrained) {
    if (pm.norm() != 0.0) return ::testing::AssertionFailure() << "p != 0 unconstrained";
    if (s.status != StepStatus::kOptimal)
      return ::testing::AssertionFailure() << "status " << static_cast<int>(s.status);
  } else if (s.status != StepStatus::kInfeasible) {
    if (s.status != StepStatus::kOptimal)
      return ::testing::AssertionFailure() << "status " << static_cast<int>(s.status);
    if (xhat.norm() > p.radius * (1.0 + tol.feasibility) + 1e-300)
      return ::testing::AssertionFailure()
             << "infeasible: ||x_hat|| " << xhat.norm() << " > " << p.radius;
    const double nu = xhat.squaredNorm() > 0.0 ? pm.dot(xhat) / xhat.squaredNorm() : 0.0;
    if ((pm - nu * xhat).norm() > 1e-12 * (pm.norm() + 1e-300) || nu < 0.0)
      return ::testing::AssertionFailure() << "p is not nu x_hat with nu >= 0 (nu " << nu << ")";
    const double cs = 0.5 * nu * (p.radius * p.radius - xhat.squaredNorm());
    if (std::abs(cs) > tol.gap * obj_scale)
      return ::testing::AssertionFailure() << "complementary slackness " << cs;
  } else {
    // Infeasible: no K meets the constraint, and x_hat is the least achievable.
    const double v_min = x.norm() == 0.0 ? p.z_t.norm() : (p.z_t - PB * p.z_t).norm();
    if (!(v_min > p.radius))
      return ::testing::AssertionFailure() << "reported infeasible but v_min " << v_min
                                           << " <= radius " << p.radius;
    if (std::abs(xhat.norm() - v_min) > 1e-10 * (p.z_t.norm() + 1e-300))
      return ::testing::AssertionFailure() << "||x_hat|| " << xhat.norm() << " != least "
                                           << v_min;
    if ((pm - PB * pm).norm() > 1e-10 * (pm.norm() + 1e-300))
      return ::testing::AssertionFailure() << "p not in range(B)";
  }
  // Minimum norm: K has no part in null(B).
  const Mat K_null = s.K - Pinv(B) * B * s.K;
  if (K_null.norm() > 1e-10 * (s.K.norm() + 1e-300))
    return ::testing::AssertionFailure() << "K has a null(B) part " << K_null.norm();
  return ::testing::AssertionSuccess();
}

// A fixed, broad mix of instances: every branch of the solver appears (the coverage is
// counted in the tests below).
std::vector<Instance> Corpus(uint64_t seed, int count, LambdaNorm norm) {
  Gen g(seed);
  std::vector<Instance> out;
  const double factors[] = {0.0, 1e-3, 0.1, 0.5, 3.0};
  const Cons cons[] = {Cons::kNone, Cons::kInactive, Cons::kActive, Cons::kActive,
                       Cons::kInfeasible, Cons::kXZero};
  for (int k = 0; k < count; ++k) {
    InstanceSpec sp;
    sp.n = g.I(1, 4);
    sp.m = g.I(1, 4);
    const int full = std::min(sp.n, sp.m);
    sp.rank_B = g.U(0, 1) < 0.6 ? full : g.I(std::min(1, full - 1), full - 1);
    if (g.U(0, 1) < 0.03) sp.rank_B = 0;  // B = 0
    sp.samples = g.U(0, 1) < 0.6 ? sp.n + g.I(1, 5) : g.I(1, sp.n);
    sp.lambda_factor = factors[g.I(0, 4)];
    sp.cons = cons[g.I(0, 5)];
    sp.norm = norm;
    // x_{t-1} outside the samples of S: only where the answer stays unique (lambda > 0).
    sp.x_outside_S = sp.lambda_factor > 0.0 && g.U(0, 1) < 0.1;
    sp.K_prev_zero = g.U(0, 1) < 0.2;
    out.push_back(MakeInstance(g, sp));
  }
  return out;
}

struct Coverage {
  int n = 0, active = 0, infeasible = 0, x_zero = 0, stays = 0, singular_S = 0, deficient_B = 0,
      lambda_zero = 0;
};

void Count(const Instance& in, const AliceStepSolution& s, Coverage* c) {
  ++c->n;
  if (s.constraint_active && s.status == StepStatus::kOptimal) ++c->active;
  if (s.status == StepStatus::kInfeasible) ++c->infeasible;
  if (in.p.constrained && in.p.x_prev.norm() == 0.0) ++c->x_zero;
  const Mat Delta = in.B * (s.K - in.p.K_prev);
  if (in.p.lambda > 0.0 && Delta.norm() <= 1e-12 * (in.B * in.p.K_prev).norm()) ++c->stays;
  Eigen::SelfAdjointEigenSolver<Mat> es(in.p.S);
  if (es.eigenvalues()(0) <= 1e-9 * es.eigenvalues().maxCoeff()) ++c->singular_S;
  Eigen::JacobiSVD<Mat> svd(in.B);
  if (svd.singularValues().size() == 0 ||
      svd.singularValues().tail(1)(0) <= kTestRankTol * svd.singularValues()(0))
    ++c->deficient_B;
  if (in.p.lambda == 0.0) ++c->lambda_zero;
}

void ExpectCoverage(const Coverage& c, bool need_stays) {
  EXPECT_GE(c.active, 10);
  EXPECT_GE(c.infeasible, 10);
  EXPECT_GE(c.x_zero, 5);
  if (need_stays) {
    EXPECT_GE(c.stays, 5);
  }
  EXPECT_GE(c.singular_S, 10);
  EXPECT_GE(c.deficient_B, 10);
  EXPECT_GE(c.lambda_zero, 10);
}

// Every instance of a corpus meets the KKT check and carries the solver's own certificate
// (long double, duality gap); the coverage of each kind is required.
void ExpectCorpusOptimalAndCertified(uint64_t seed, int count, LambdaNorm norm,
                                     const KktTol& tol) {
  Coverage cov;
  double worst = 0.0;
  for (const Instance& in : Corpus(seed, count, norm)) {
    AliceStepSolver solver(in.B);
    AliceStepSolution s;
    solver.Solve(in.p, &s);
    ASSERT_TRUE(CheckKkt(in, s, tol))
        << "n " << in.B.rows() << " m " << in.B.cols() << " lambda " << in.p.lambda
        << " cons " << static_cast<int>(in.cons);
    EXPECT_TRUE(s.certified) << "kkt_residual " << s.kkt_residual << " gap "
                             << s.optimality_gap;
    worst = std::max(worst, s.kkt_residual);
    Count(in, s, &cov);
  }
  std::printf("worst certified kkt_residual: %.3g\n", worst);
  ExpectCoverage(cov, norm == LambdaNorm::kFrobenius);
}

TEST(AliceSolverKktTest, FrobeniusRandomInstances) {
  ExpectCorpusOptimalAndCertified(1234, 600, LambdaNorm::kFrobenius, kFrobeniusTol);
}

TEST(AliceSolverKktTest, SpectralRandomInstances) {
  ExpectCorpusOptimalAndCertified(4321, 200, LambdaNorm::kSpectral, kSpectralTol);
}

// The KKT check must be able to fail: a perturbed solution is rejected.
TEST(AliceSolverKktTest, CheckRejectsPerturbedSolutions) {
  for (LambdaNorm norm : {LambdaNorm::kFrobenius, LambdaNorm::kSpectral}) {
    Gen g(99);
    InstanceSpec sp;
    sp.lambda_factor = 0.1;
    sp.cons = Cons::kActive;
    sp.norm = norm;
    const Instance in = MakeInstance(g, sp);
    AliceStepSolver solver(in.B);
    AliceStepSolution s;
    solver.Solve(in.p, &s);
    ASSERT_TRUE(CheckKkt(in, s, kSpectralTol));
    AliceStepSolution bad = s;
    bad.K(0, 0) += 1e-5;
    bad.objective += 0.0;
    // Recompute the objective so that only optimality, not bookkeeping, is wrong.
    const Mat Y = in.B * bad.K, D = Y - in.B * in.p.K_prev;
    bad.objective = 0.5 * in.p.eta * in.p.c + in.p.eta * in.p.Z.cwiseProduct(Y).sum() +
                    0.5 * (in.p.eta + in.p.beta) * (Y.transpose() * Y * in.p.S).trace() +
                    in.p.lambda * (norm == LambdaNorm::kSpectral ? Spectral(D) : D.norm());
    bad.constraint_value = (in.p.z_t + Y * in.p.x_prev).norm();
    EXPECT_FALSE(CheckKkt(in, bad, kSpectralTol));
    bad = s;
    bad.constraint_multiplier *= 1.01;
    EXPECT_FALSE(CheckKkt(in, bad, kSpectralTol));
    // The solver's certificate convicts them too: it measures the objective's distance from
    // the optimum, so the move must matter at the objective's scale (a 1e-5 move of K costs
    // only ~1e-10 of it, below kCertificateTol).
    EXPECT_TRUE(s.certified);
    bad = s;
    bad.K(0, 0) += 1e-2;
    solver.Certify(in.p, &bad);
    EXPECT_FALSE(bad.certified) << "gap " << bad.optimality_gap;
    EXPECT_GT(bad.optimality_gap, 1e-6 * std::abs(bad.certified_objective));
    bad = s;
    bad.constraint_multiplier *= 1.5;
    solver.Certify(in.p, &bad);
    EXPECT_FALSE(bad.certified) << "gap " << bad.optimality_gap;
  }
}

// ---------------------------------------------------------------------------------------
// Cross-check against cvxopt.

json MatJson(const Mat& M) {
  json rows = json::array();
  for (Eigen::Index i = 0; i < M.rows(); ++i) {
    json row = json::array();
    for (Eigen::Index j = 0; j < M.cols(); ++j) row.push_back(M(i, j));
    rows.push_back(row);
  }
  return rows;
}
json VecJson(const Vec& v) {
  json a = json::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) a.push_back(v(i));
  return a;
}
Mat JsonMat(const json& j, Eigen::Index r, Eigen::Index c) {
  Mat M(r, c);
  for (Eigen::Index i = 0; i < r; ++i)
    for (Eigen::Index k = 0; k < c; ++k) M(i, k) = j.at(i).at(k).get<double>();
  return M;
}

json InstanceJson(int id, const Instance& in) {
  const AliceStepProblem& p = in.p;
  return json{{"id", id},
              {"n", in.B.rows()},
              {"m", in.B.cols()},
              {"B", MatJson(in.B)},
              {"S", MatJson(p.S)},
              {"Z", MatJson(p.Z)},
              {"c", p.c},
              {"eta", p.eta},
              {"beta", p.beta},
              {"lambda", p.lambda},
              {"norm", p.norm == LambdaNorm::kSpectral ? "spectral" : "frobenius"},
              {"K_prev", MatJson(p.K_prev)},
              {"constrained", p.constrained},
              {"z", VecJson(p.z_t)},
              {"x", VecJson(p.x_prev)},
              {"radius", p.radius}};
}

// Runs tests/reference/<script> on `in` ({"instances": [...]}) through temporary JSON files and
// returns its "results" (empty, with a failed expectation, if the script fails: a missing
// cvxopt or numpy is a failure, not a skip).
std::vector<json> RunReference(const std::string& script, const json& in) {
  const std::filesystem::path dir = std::filesystem::temp_directory_path();
  const std::string stem = "alice_solver_test_" + std::to_string(::getpid());
  const std::filesystem::path in_path = dir / (stem + "_in.json");
  const std::filesystem::path out_path = dir / (stem + "_out.json");
  {
    std::ofstream f(in_path);
    f << in.dump();  // nlohmann writes doubles in round-trip precision
  }
  const std::string cmd = std::string(ALICEBENCH_PYTHON) + " " + ALICEBENCH_SOURCE_DIR +
                          "/tests/reference/" + script + " " + in_path.string() + " " +
                          out_path.string();
  const int rc = std::system(cmd.c_str());
  EXPECT_EQ(rc, 0) << cmd;
  std::vector<json> results;
  std::ifstream f(out_path);
  if (rc == 0 && f) {
    const json out = json::parse(f);
    for (const json& r : out.at("results")) results.push_back(r);
  }
  std::filesystem::remove(in_path);
  std::filesystem::remove(out_path);
  return results;
}

std::vector<json> RunCvxopt(const std::vector<Instance>& instances) {
  json in = {{"instances", json::array()}};
  for (size_t i = 0; i < instances.size(); ++i)
    in["instances"].push_back(InstanceJson(static_cast<int>(i), instances[i]));
  return RunReference("alice_socp_cvxopt.py", in);
}

// The K of the problem is unique (so cvxopt's K can be compared, not only the objective)
// where the reduced objective is strongly convex: S nonsingular. The distance to the optimum
// is then bounded by strong convexity, ||K_ref - K*||^2 <= 2 (f(K_ref) - f*) / mu with
// mu = (eta + beta) s_min(S) sigma_min(B)^2 (restricted to the minimum-norm K).
double StrongConvexity(const Instance& in) {
  Eigen::SelfAdjointEigenSolver<Mat> es(in.p.S);
  const double s_min = es.eigenvalues()(0);
  if (!(s_min > 1e-9 * es.eigenvalues().maxCoeff())) return 0.0;
  Eigen::JacobiSVD<Mat> svd(in.B);
  const Vec& sv = svd.singularValues();
  double sig_min = 0.0;
  for (int i = 0; i < sv.size(); ++i)
    if (sv(i) > kTestRankTol * sv(0)) sig_min = sv(i);
  return (in.p.eta + in.p.beta) * s_min * sig_min * sig_min;
}

void CompareWithCvxopt(const std::vector<Instance>& instances) {
  const std::vector<json> ref = RunCvxopt(instances);
  ASSERT_EQ(ref.size(), instances.size());
  int compared_K = 0, infeasible = 0;
  for (size_t i = 0; i < instances.size(); ++i) {
    const Instance& in = instances[i];
    const json& r = ref[i];
    AliceStepSolver solver(in.B);
    AliceStepSolution s;
    solver.Solve(in.p, &s);
    SCOPED_TRACE(::testing::Message() << "instance " << i << " n " << in.B.rows() << " m "
                                      << in.B.cols() << " lambda " << in.p.lambda << " cons "
                                      << static_cast<int>(in.cons) << " cvxopt "
                                      << r.at("status") << " tol " << r.at("tol"));
    const bool ref_infeasible = r.at("infeasible").get<bool>();
    EXPECT_EQ(s.status == StepStatus::kInfeasible, ref_infeasible);
    if (ref_infeasible) {
      ++infeasible;
      // The least ||x_hat||: cvxopt's stage 1 (its tolerance: ~1e-8 relative at worst).
      EXPECT_NEAR(s.constraint_value, r.at("min_violation").get<double>(),
                  1e-7 * (1.0 + in.p.z_t.norm()));
    }
    // Objective: cvxopt's K is (nearly) feasible and (nearly) optimal, so ours may not be
    // above it by more than its tolerance, nor below it by more than its infeasibility can
    // buy. The tolerance is relative to the variable part of the objective (the constant
    // eta c / 2 is the same on both sides and is excluded from the scale); the reported
    // level 'tol' is the stopping tolerance cvxopt met (1e-13 .. 1e-8), so 1e3 * tol plus
    // 1e-9 covers its gap, its feasibility slack times the multipliers, and our rounding;
    // 1e-14 of the constant covers the rounding of adding it (when the variable part is 0).
    const Mat Y = in.B * s.K;
    const double var_scale =
        std::abs(in.p.eta * in.p.Z.cwiseProduct(Y).sum()) +
        (in.p.eta + in.p.beta) * std::abs((Y.transpose() * Y * in.p.S).trace()) +
        in.p.lambda * (Y.norm() + (in.B * in.p.K_prev).norm()) + 1e-12;
    const double tol_level = r.at("tol").get<double>();
    const double obj_tol =
        (1e-9 + 1e3 * tol_level) * var_scale + 1e-14 * std::abs(0.5 * in.p.eta * in.p.c);
    const double ref_obj = r.at("objective").get<double>();
    EXPECT_NEAR(s.objective, ref_obj, obj_tol);
    const double mu = StrongConvexity(in);
    if (mu > 0.0) {
      ++compared_K;
      const Mat K_ref = JsonMat(r.at("K"), in.B.cols(), in.B.rows());
      const double gap = std::max(std::abs(ref_obj - s.objective), obj_tol);
      const double K_tol = std::sqrt(2.0 * gap / mu) + 1e-9 * (1.0 + s.K.norm());
      EXPECT_LE((s.K - K_ref).norm(), K_tol) << "K differs";
    }
  }
  EXPECT_GE(compared_K, static_cast<int>(instances.size() / 4));
  EXPECT_GE(infeasible, 5);
}

TEST(AliceSolverCvxoptTest, FrobeniusMatchesConeSolver) {
  CompareWithCvxopt(Corpus(777, 120, LambdaNorm::kFrobenius));
}

TEST(AliceSolverCvxoptTest, SpectralMatchesConeSolver) {
  CompareWithCvxopt(Corpus(778, 80, LambdaNorm::kSpectral));
}

// ---------------------------------------------------------------------------------------
// Issue 10 (b): ill-conditioned S and large ||x||, FROBENIUS, against cvxopt polished by
// Newton's method on the KKT system in long double (tests/reference/alice_kkt_polish.py).
// cvxopt alone stops 1e-8 .. 1e-5 away from these optima, so it could not judge them.

// Q of the QR factorisation of a Gaussian n x k matrix: k orthonormal columns.
Mat RandOrthonormal(Gen& g, int n, int k) {
  Eigen::HouseholderQR<Mat> qr(g.RandN(n, k));
  return qr.householderQ() * Mat::Identity(n, k);
}

struct IllCase {
  Instance in;
  double ratio = 1.0;   // s_min / s_max of the generated S (0: exactly singular)
  double x_norm = 1.0;  // ||x_{t-1}||
  bool want_active = false;
};

// S = 10 ||x||^2 U diag(1, sqrt(ratio), ratio) U' (ratio 0: (1, 1e-8, 0)), the size S has
// after ten steps at ||x||, given as exact data (s_terms = 0: only Jacobi's error sets the
// rank rule, 4 n eps ||S||_F ~ 3e-15 s_max, so 1e-14 is kept and 1e-16 is null). Z = A S + W X'
// as in the controller: X X' = S, so X' = Q diag(sqrt(s)) U'; with W of size 0.1 the gain along
// a weak direction grows like 0.1 / sqrt(s_min), as in a diverging trial. B = Q1 diag(sigma)
// Q2' with sigma in [0.5, 2] (cond(B) <= 4): the conditioning under test is S's.
IllCase MakeIllConditioned(Gen& g, int n, int m, double ratio, double x_norm, double lambda_factor,
                           bool active) {
  IllCase c;
  c.ratio = ratio;
  c.x_norm = x_norm;
  c.want_active = active;
  Instance& in = c.in;
  Vec sig(m);
  for (int i = 0; i < m; ++i) sig(i) = g.U(0.5, 2.0);
  in.B = RandOrthonormal(g, n, m) * sig.asDiagonal() * RandOrthonormal(g, m, m).transpose();
  const Mat A = Mat::Identity(n, n) + 0.5 * g.RandN(n, n);
  const Mat Us = RandOrthonormal(g, n, n);
  Vec s(n);
  s << 1.0, ratio > 0.0 ? std::sqrt(ratio) : 1e-8, ratio;
  s *= 10.0 * x_norm * x_norm;
  AliceStepProblem& p = in.p;
  p.S = Us * s.asDiagonal() * Us.transpose();
  p.Z = A * p.S + 0.1 * RandOrthonormal(g, n, n) * s.cwiseSqrt().asDiagonal() * Us.transpose();
  p.c = 0.0;
  p.s_terms = 0;
  p.x_prev_in_S = false;
  in.x_in_range_S = false;
  p.eta = 10.0;  // the presets' eta and beta
  p.beta = 1.0;
  p.norm = LambdaNorm::kFrobenius;
  p.x_prev = x_norm * g.RandV(n).normalized();
  p.z_t = A * p.x_prev + 0.1 * x_norm * g.RandV(n);
  p.K_prev = 0.3 * g.RandN(m, n);
  const Mat grad =
      p.eta * in.B.transpose() * p.Z + (p.eta + p.beta) * in.B.transpose() * in.B * p.K_prev * p.S;
  p.lambda = lambda_factor * grad.norm() / in.B.norm();
  // The radius between the least achievable ||x_hat|| and the unconstrained one (active), or
  // above the unconstrained one (inactive).
  AliceStepSolver solver(in.B);
  AliceStepSolution u;
  p.constrained = false;
  solver.Solve(p, &u);
  const double v_u = (p.z_t + in.B * u.K * p.x_prev).norm();
  const double v_min = (p.z_t - in.B * (Pinv(in.B) * p.z_t)).norm();
  p.constrained = true;
  p.radius = active ? v_min + 0.5 * (v_u - v_min) : 2.0 * v_u;
  in.cons = active ? Cons::kActive : Cons::kInactive;
  return c;
}

std::vector<IllCase> IllConditionedCorpus() {
  Gen g(20261217);
  std::vector<IllCase> out;
  const double ratios[] = {1.0, 1e-2, 1e-4, 1e-6, 1e-8, 1e-10, 1e-12, 1e-14, 1e-16, 0.0};
  const int shapes[][2] = {{3, 3}, {3, 2}};  // n = m = 3 as the presets; m < n
  for (const double ratio : ratios)
    for (const double x_norm : {1.0, 1e3, 1e6, 1e9})
      for (const auto& nm : shapes)
        for (const double lambda_factor : {0.0, 0.1})
          for (const bool active : {false, true})
            out.push_back(
                MakeIllConditioned(g, nm[0], nm[1], ratio, x_norm, lambda_factor, active));
  return out;
}

TEST(AliceSolverPolishedReferenceTest, IllConditionedSAndLargeXMatchPolishedReference) {
  const std::vector<IllCase> cases = IllConditionedCorpus();
  std::vector<AliceStepSolution> sols(cases.size());
  json in = {{"instances", json::array()}};
  for (size_t i = 0; i < cases.size(); ++i) {
    AliceStepSolver solver(cases[i].in.B);
    solver.Solve(cases[i].in.p, &sols[i]);
    json j = InstanceJson(static_cast<int>(i), cases[i].in);
    j["s_terms"] = cases[i].in.p.s_terms;
    j["K_ours"] = MatJson(sols[i].K);
    in["instances"].push_back(j);
  }
  const std::vector<json> ref = RunReference("alice_kkt_polish.py", in);
  ASSERT_EQ(ref.size(), cases.size());
  constexpr double kEps = std::numeric_limits<double>::epsilon();
  // The reference must be polished to the rounding of its own (long double, eps 1.1e-19)
  // arithmetic: its KKT residual, relative to the size of each equation's terms, far below
  // what double precision can resolve (measured: <= 5e-15 at cond 1e14, ~1e-19 elsewhere).
  constexpr double kRefKktTol = 1e-13;
  // Objective. A double-precision evaluation of f at a given K errs by up to ~eps times the
  // size of its terms, f_round = eta ||Z|| ||Y|| + (eta + beta)/2 ||S|| ||Y||^2 + lambda
  // (||Delta|| + ||B K_t||), and S's stored entries carry eps ||S|| of each eigenvalue: no
  // double-precision solver resolves f below that, however small |f| is against it (a gain of
  // 1e5 along an eigenvalue 1e-14 ||S|| makes f_round >> |f|). On the ball, x_hat = z + B K x
  // is formed from terms of size lever = ||z|| + ||B|| ||K|| ||x||, so ||x_hat|| errs by
  // ~eps lever and f by nu radius eps lever. 100 covers the O(n^2)-term sums.
  constexpr double kObjRoundFactor = 100.0;
  // K, where the minimiser is unique (no null direction of S): a backward-stable answer is the
  // exact one for a gradient perturbed by ~eps times its terms, (eta + beta) ||S|| ||B||^2
  // ||K||; the least curvature is (eta + beta) s_min sigma_min(B)^2 (the constraint and the
  // lambda term only add curvature), so ||K - K*|| <= c eps cond(S) cond(B)^2 ||K||.
  constexpr double kKCondFactor = 10.0;
  // The constraint value: on the ball it is the radius up to x_hat's rounding (eps lever); off
  // it, x_hat moves with K: ||B|| ||K - K*|| ||x|| against the reference's (unique cases only;
  // where the minimiser is not unique, an inactive constraint's value is not determined).
  constexpr double kConsRoundFactor = 100.0;
  struct Worst {
    double obj = 0.0, K = 0.0, cons = 0.0, ref_kkt = 0.0;
    int n = 0, compared_K = 0, active = 0;
  };
  std::map<double, Worst> worst;
  for (size_t i = 0; i < cases.size(); ++i) {
    const IllCase& c = cases[i];
    const AliceStepProblem& p = c.in.p;
    const AliceStepSolution& s = sols[i];
    const json& r = ref[i];
    SCOPED_TRACE(::testing::Message()
                 << "case " << i << " ratio " << c.ratio << " ||x|| " << c.x_norm << " m "
                 << c.in.B.cols() << " lambda " << p.lambda << " active " << c.want_active);
    ASSERT_EQ(r.at("status").get<std::string>(), "ok");
    EXPECT_TRUE(s.certified) << "kkt_residual " << s.kkt_residual << " objective " << s.objective
                             << " certified " << s.certified_objective;
    EXPECT_EQ(s.status, StepStatus::kOptimal);
    const double ref_kkt = r.at("kkt_residual").get<double>();
    EXPECT_LE(ref_kkt, kRefKktTol);
    const bool ref_active = r.at("active").get<bool>();
    const bool unique = r.at("null_dims").get<int>() == 0;
    if (unique) {
      EXPECT_EQ(ref_active, c.want_active);
    }
    Worst& w = worst[c.ratio];
    ++w.n;
    w.ref_kkt = std::max(w.ref_kkt, ref_kkt);
    if (ref_active) ++w.active;
    Eigen::JacobiSVD<Mat> svd_B(c.in.B);
    const Vec& sv = svd_B.singularValues();
    const double norm_B = sv(0), cond_B2 = std::pow(sv(0) / sv(sv.size() - 1), 2);
    const Mat Y = c.in.B * s.K;
    const double lever = p.z_t.norm() + norm_B * s.K.norm() * p.x_prev.norm();
    const double nu = r.at("nu").get<double>();
    const double f_round =
        p.eta * p.Z.norm() * Y.norm() + 0.5 * (p.eta + p.beta) * p.S.norm() * Y.squaredNorm() +
        p.lambda * ((Y - c.in.B * p.K_prev).norm() + (c.in.B * p.K_prev).norm()) +
        nu * p.radius * lever;
    const double obj_err = std::abs(r.at("objective_diff").get<double>()) / (kEps * f_round);
    EXPECT_LE(obj_err, kObjRoundFactor);
    w.obj = std::max(w.obj, obj_err);
    EXPECT_LE(s.constraint_value, p.radius + kConsRoundFactor * kEps * lever);
    double K_tol_rel = 0.0;
    if (unique) {
      ++w.compared_K;
      const Mat K_ref = JsonMat(r.at("K"), c.in.B.cols(), c.in.B.rows());
      const double cond = r.at("s_max").get<double>() / r.at("s_min").get<double>();
      const double K_err = (s.K - K_ref).norm() / (kEps * cond * cond_B2 * K_ref.norm());
      EXPECT_LE(K_err, kKCondFactor);
      w.K = std::max(w.K, K_err);
      K_tol_rel = kKCondFactor * kEps * cond * cond_B2;
    }
    if (ref_active) {
      // On the ball (the reference decided it is active): ||x_hat|| = radius.
      const double cons_diff = std::abs(s.constraint_value - p.radius);
      EXPECT_LE(cons_diff, kConsRoundFactor * kEps * lever);
      w.cons = std::max(w.cons, cons_diff / (kEps * lever));
    } else if (unique) {
      EXPECT_LE(
          std::abs(s.constraint_value - r.at("constraint_ref").get<double>()),
          kConsRoundFactor * kEps * lever + norm_B * K_tol_rel * s.K.norm() * p.x_prev.norm());
    }
  }
  // Worst errors per eigenvalue ratio, in the units of their tolerances.
  std::printf(
      "ratio    cases active K_cmp obj/(eps f_round) K/(eps cond) cons/(eps lever) ref_kkt\n");
  for (const auto& [ratio, w] : worst)
    std::printf("%-8.0e %5d %6d %5d %17.3g %12.3g %16.3g %7.2g\n", ratio, w.n, w.active,
                w.compared_K, w.obj, w.K, w.cons, w.ref_kkt);
}

// ---------------------------------------------------------------------------------------
// Eq. (18) [regA]: lambda = 0, unconstrained, S invertible, noise-free data (Z = A S) give
// K = -eta/(eta + beta) (B'B)^+ B' A.

TEST(AliceSolverTest, Eq18RegressionGain) {
  Gen g(18);
  for (int trial = 0; trial < 60; ++trial) {
    const int n = g.I(1, 4), m = g.I(1, 4);
    const int rank = trial % 3 == 0 ? std::max(1, std::min(n, m) - 1) : std::min(n, m);
    const Mat B = rank >= std::min(n, m) ? g.RandN(n, m) : Mat(g.RandN(n, rank) *
                                                              g.RandN(rank, m));
    const Mat A = Mat::Identity(n, n) + 0.5 * g.RandN(n, n);
    AliceStepProblem p;
    p.S = Mat::Zero(n, n);
    p.c = 0.0;
    for (int i = 0; i < n + 2; ++i) {
      const Vec x = g.RandV(n);
      p.S += x * x.transpose();
      p.c += (A * x).squaredNorm();
    }
    p.Z = A * p.S;
    p.eta = 10.0;
    p.beta = 1.0;
    p.lambda = 0.0;
    p.K_prev = g.RandN(m, n);  // irrelevant at lambda = 0
    p.z_t = g.RandV(n);
    p.x_prev = g.RandV(n);
    p.constrained = false;
    AliceStepSolver solver(B);
    AliceStepSolution s;
    solver.Solve(p, &s);
    const Mat expected =
        -p.eta / (p.eta + p.beta) * Pinv(B.transpose() * B) * B.transpose() * A;
    EXPECT_LE((s.K - expected).norm(), 1e-9 * std::max(1.0, expected.norm()))
        << "n " << n << " m " << m << " rank " << rank;
    EXPECT_EQ(s.status, StepStatus::kOptimal);
  }
}

// ---------------------------------------------------------------------------------------
// Edge cases.

TEST(AliceSolverTest, LambdaZeroSingularSIsMinimumNorm) {
  // lambda = 0, S singular, unconstrained: K v = 0 for every v in null(S).
  Gen g(5);
  for (int trial = 0; trial < 20; ++trial) {
    InstanceSpec sp;
    sp.n = 4;
    sp.m = 3;
    sp.rank_B = 3;
    sp.samples = 2;
    sp.lambda_factor = 0.0;
    const Instance in = MakeInstance(g, sp);
    AliceStepSolver solver(in.B);
    AliceStepSolution s;
    solver.Solve(in.p, &s);
    Eigen::SelfAdjointEigenSolver<Mat> es(in.p.S);
    const Mat null_S = es.eigenvectors().leftCols(2);  // the two zero eigenvalues
    EXPECT_LE((s.K * null_S).norm(), 1e-10 * s.K.norm());
    EXPECT_TRUE(CheckKkt(in, s, kFrobeniusTol));
  }
}

TEST(AliceSolverTest, PositiveLambdaSingularSPinsNullDirectionsToKPrev) {
  // lambda > 0, S singular: B K v = B K_prev v for v in null(S) when the constraint does not
  // act there (unconstrained; the lambda term alone fixes those directions).
  Gen g(6);
  for (int trial = 0; trial < 20; ++trial) {
    InstanceSpec sp;
    sp.n = 4;
    sp.m = 4;
    sp.rank_B = 4;
    sp.samples = 2;
    sp.lambda_factor = 0.1;
    const Instance in = MakeInstance(g, sp);
    AliceStepSolver solver(in.B);
    AliceStepSolution s;
    solver.Solve(in.p, &s);
    Eigen::SelfAdjointEigenSolver<Mat> es(in.p.S);
    const Mat null_S = es.eigenvectors().leftCols(2);
    EXPECT_LE((in.B * (s.K - in.p.K_prev) * null_S).norm(), 1e-10 * (in.B * s.K).norm());
    EXPECT_TRUE(CheckKkt(in, s, kFrobeniusTol));
  }
}

TEST(AliceSolverTest, LargeLambdaKeepsKPrev) {
  // ||gradient at K_prev|| <= lambda: W stays at W_prev exactly (B K = B K_prev).
  Gen g(7);
  InstanceSpec sp;
  sp.lambda_factor = 10.0;
  const Instance in = MakeInstance(g, sp);
  AliceStepSolver solver(in.B);
  AliceStepSolution s;
  solver.Solve(in.p, &s);
  EXPECT_LE((in.B * (s.K - in.p.K_prev)).norm(), 1e-13 * (in.B * in.p.K_prev).norm());
  EXPECT_TRUE(CheckKkt(in, s, kFrobeniusTol));
}

TEST(AliceSolverTest, XPrevZeroIsInfeasibleAndSolvesTheObjective) {
  Gen g(8);
  InstanceSpec sp;
  sp.lambda_factor = 0.1;
  sp.cons = Cons::kXZero;
  const Instance in = MakeInstance(g, sp);
  AliceStepSolver solver(in.B);
  AliceStepSolution s;
  solver.Solve(in.p, &s);
  EXPECT_EQ(s.status, StepStatus::kInfeasible);
  // Every K gives x_hat = z_t; the tie is broken by the objective: the unconstrained answer.
  AliceStepProblem q = in.p;
  q.constrained = false;
  AliceStepSolution u;
  solver.Solve(q, &u);
  EXPECT_LE((s.K - u.K).norm(), 1e-14 * (1.0 + u.K.norm()));
  EXPECT_TRUE(CheckKkt(in, s, kFrobeniusTol));
}

TEST(AliceSolverTest, ZeroBGivesZeroK) {
  AliceStepProblem p;
  p.S = Mat::Identity(2, 2);
  p.Z = Mat::Ones(2, 2);
  p.c = 3.0;
  p.lambda = 0.5;
  p.K_prev = Mat::Ones(1, 2);
  p.constrained = true;
  p.z_t = Vec::Ones(2);
  p.x_prev = Vec::Ones(2);
  p.radius = 0.5;
  AliceStepSolver solver(Mat::Zero(2, 1));
  AliceStepSolution s;
  solver.Solve(p, &s);
  EXPECT_EQ(s.K, Mat::Zero(1, 2));
  EXPECT_EQ(s.status, StepStatus::kInfeasible);
  EXPECT_DOUBLE_EQ(s.constraint_value, std::sqrt(2.0));
  EXPECT_DOUBLE_EQ(s.objective, 0.5 * p.eta * p.c);
}

TEST(AliceSolverTest, InvalidInputIsReportedNotCrashed) {
  const Mat B = Mat::Identity(2, 2);
  AliceStepSolver solver(B);
  AliceStepProblem p;
  p.S = Mat::Identity(2, 2);
  p.Z = Mat::Zero(2, 2);
  p.K_prev = Mat::Constant(2, 2, 0.25);
  p.z_t = Vec::Zero(2);
  p.x_prev = Vec::Zero(2);
  AliceStepSolution s;
  p.S(0, 1) = std::numeric_limits<double>::quiet_NaN();
  solver.Solve(p, &s);
  EXPECT_EQ(s.status, StepStatus::kInvalidInput);
  EXPECT_EQ(s.K, p.K_prev);
  p.S = Mat::Identity(3, 3);  // wrong shape
  solver.Solve(p, &s);
  EXPECT_EQ(s.status, StepStatus::kInvalidInput);
  EXPECT_TRUE(s.K.allFinite());
  p.S = Mat::Identity(2, 2);
  p.eta = 0.0;
  solver.Solve(p, &s);
  EXPECT_EQ(s.status, StepStatus::kInvalidInput);
  p.eta = 1.0;
  p.lambda = -1.0;
  solver.Solve(p, &s);
  EXPECT_EQ(s.status, StepStatus::kInvalidInput);
  p.lambda = 0.0;
  p.constrained = true;
  p.x_prev = Vec::Zero(1);  // wrong shape
  solver.Solve(p, &s);
  EXPECT_EQ(s.status, StepStatus::kInvalidInput);
  AliceStepSolver bad_B(Mat::Constant(2, 2, std::numeric_limits<double>::infinity()));
  p.x_prev = Vec::Zero(2);
  bad_B.Solve(p, &s);
  EXPECT_EQ(s.status, StepStatus::kInvalidInput);
  EXPECT_TRUE(s.K.allFinite());
}

TEST(AliceSolverTest, ExtremeScalesStayFinite) {
  // Large and tiny data (S after many steps of a large state; a tiny x_{t-1}).
  Gen g(9);
  for (double scale : {1e-150, 1e-8, 1.0, 1e8, 1e150}) {
    for (LambdaNorm norm : {LambdaNorm::kFrobenius, LambdaNorm::kSpectral}) {
      InstanceSpec sp;
      sp.lambda_factor = 0.1;
      sp.cons = Cons::kActive;
      sp.norm = norm;
      Instance in = MakeInstance(g, sp);
      in.p.x_prev *= scale;
      in.p.radius *= scale;
      AliceStepSolver solver(in.B);
      AliceStepSolution s;
      solver.Solve(in.p, &s);
      EXPECT_TRUE(s.K.allFinite()) << scale;
      EXPECT_TRUE(std::isfinite(s.objective)) << scale;
    }
  }
}

TEST(AliceSolverTest, RoundingSizedLeverDoesNotSteerEitherNorm) {
  // S singular (null direction e_3) with x_{t-1}'s component there at 1e-11 ||x||, below
  // kXNullRelTol: rounding, not a lever. That column is free (no cost but the lambda term), so
  // a solver steering the constraint through it would meet the ball with a gain of ~1e11 ||K||
  // there. Both norms must keep it pinned to K_t's (here 0) and put the constraint's
  // correction on the columns S knows (docs/alice-solver.md R2, R3, R5).
  const int n = 3;
  const Mat B = Mat::Identity(n, n);
  Mat A(n, n);
  A << 1.01, 0.01, 0.0, 0.01, 1.01, 0.01, 0.0, 0.01, 1.01;
  AliceStepProblem p;
  const double x_norm = 1e8;
  p.S = Vec(Eigen::Vector3d(10.0, 4.0, 0.0)).asDiagonal();
  p.S *= x_norm * x_norm;
  p.Z = A * p.S;  // Z e_3 = 0, as exact data has on null(S)
  p.c = 0.0;
  p.eta = 10.0;
  p.beta = 1.0;
  p.K_prev = Mat::Zero(n, n);
  p.x_prev = Vec(Eigen::Vector3d(0.6, 0.8, 1e-11)) * x_norm;
  p.z_t = A * p.x_prev;
  p.lambda = 1.0;
  AliceStepSolver solver(B);
  AliceStepSolution u;
  solver.Solve(p, &u);
  p.constrained = true;
  p.radius = 0.5 * (p.z_t + B * u.K * p.x_prev).norm();
  for (const LambdaNorm norm : {LambdaNorm::kFrobenius, LambdaNorm::kSpectral}) {
    p.norm = norm;
    AliceStepSolution s;
    solver.Solve(p, &s);
    SCOPED_TRACE(norm == LambdaNorm::kSpectral ? "spectral" : "frobenius");
    EXPECT_EQ(s.status, StepStatus::kOptimal);
    EXPECT_TRUE(s.constraint_active);
    EXPECT_TRUE(s.certified) << "kkt_residual " << s.kkt_residual;
    EXPECT_LE(s.constraint_value, p.radius * (1.0 + 1e-12));
    // The pinned column: B K e_3 = B K_t e_3 = 0 up to rounding of the other columns' size.
    EXPECT_LE(s.K.col(2).norm(), 1e-12 * s.K.norm()) << "K =\n" << s.K;
  }
}

TEST(AliceSolverTest, RankOneSpectralEqualsFrobenius) {
  // One row of W (rank(B) = 1) or n = 1: ||.||_2 = ||.||_F, so both norms give the same K.
  Gen g(10);
  for (int trial = 0; trial < 20; ++trial) {
    InstanceSpec sp;
    sp.n = trial % 2 == 0 ? 1 : 3;
    sp.m = 2;
    sp.rank_B = 1;
    sp.lambda_factor = 0.2;
    sp.cons = Cons::kActive;
    Instance in = MakeInstance(g, sp);
    AliceStepSolver solver(in.B);
    AliceStepSolution f, s;
    solver.Solve(in.p, &f);
    in.p.norm = LambdaNorm::kSpectral;
    solver.Solve(in.p, &s);
    EXPECT_LE((f.K - s.K).norm(), 1e-14 * (1.0 + f.K.norm()));
  }
}

TEST(AliceSolverTest, SpectralDiffersFromFrobeniusWhenRankTwo) {
  // The two norms are different problems when Delta can have rank >= 2: a guard against the
  // spectral path silently solving the Frobenius one.
  Gen g(11);
  int differ = 0;
  for (int trial = 0; trial < 10; ++trial) {
    InstanceSpec sp;
    sp.lambda_factor = 0.3;
    Instance in = MakeInstance(g, sp);
    AliceStepSolver solver(in.B);
    AliceStepSolution f, s;
    solver.Solve(in.p, &f);
    in.p.norm = LambdaNorm::kSpectral;
    solver.Solve(in.p, &s);
    if ((f.K - s.K).norm() > 1e-6 * f.K.norm()) ++differ;
  }
  EXPECT_GE(differ, 8);
}

TEST(AliceSolverTest, OutputReuseGivesIdenticalResults) {
  // `out` and the solver's workspace carry nothing from one call to the next.
  for (const Instance& in : Corpus(55, 50, LambdaNorm::kFrobenius)) {
    AliceStepSolver solver(in.B);
    AliceStepSolution a, b;
    solver.Solve(in.p, &a);
    AliceStepProblem other = in.p;
    other.S *= 2.0;
    other.lambda = 1.0 - other.lambda;
    other.constrained = !other.constrained;
    other.radius = 0.1;
    solver.Solve(other, &b);
    solver.Solve(in.p, &b);
    EXPECT_EQ(a.K, b.K);
    EXPECT_EQ(a.objective, b.objective);
    EXPECT_EQ(a.norm_subgradient, b.norm_subgradient);
    EXPECT_EQ(a.constraint_multiplier, b.constraint_multiplier);
  }
}

// Issue 10: the problem Alice solved at step 185 of alice_exp3's trial 50, written from the
// controller's own state before the fix (tests/data/alice_exp3_trial50_step185.json). The
// smallest eigenvalue of S, 49.3, is 4.0e-13 of the largest (1.2e14), but ~20 times above the
// rounding its 185 summed products can carry (gamma_185 tr S ~ 2.5): it is information. The
// old rule (null below 1e-12 s_max) dropped its cost and met the constraint "for free" with
// a gain of ~-1.5e8 there; that answer's true objective is ~+5.9e18 against a minimum of
// ~-2.07e17 (the figures).
AliceStepProblem Exp3Trial50Step185(Mat* B) {
  std::ifstream f(std::string(ALICEBENCH_SOURCE_DIR) +
                  "/tests/data/alice_exp3_trial50_step185.json");
  const json j = json::parse(f);
  *B = JsonMat(j.at("B"), 3, 3);
  AliceStepProblem p;
  p.S = JsonMat(j.at("S"), 3, 3);
  p.Z = JsonMat(j.at("Z"), 3, 3);
  p.c = j.at("c").get<double>();
  p.eta = j.at("eta").get<double>();
  p.beta = j.at("beta").get<double>();
  p.lambda = j.at("lambda").get<double>();
  p.K_prev = JsonMat(j.at("K_prev"), 3, 3);
  p.constrained = true;  // t = 185 >= t_c = 1
  p.z_t = JsonMat(json::array({j.at("z_t")}), 1, 3).transpose();
  p.x_prev = JsonMat(json::array({j.at("x_prev")}), 1, 3).transpose();
  p.radius = j.at("radius").get<double>();
  p.s_terms = j.at("s_terms").get<int64_t>();
  p.x_prev_in_S = true;  // x_184 x_184' is the last term of S
  return p;
}

TEST(AliceSolverTest, IllConditionedSOfExp3Trial50IsMinimisedAndCertified) {
  Mat B;
  const AliceStepProblem p = Exp3Trial50Step185(&B);
  AliceStepSolver solver(B);
  AliceStepSolution s;
  solver.Solve(p, &s);
  EXPECT_EQ(s.status, StepStatus::kOptimal);
  EXPECT_TRUE(s.certified) << "kkt_residual " << s.kkt_residual;
  // The figures are the objective without its constant eta c / 2 (2.29e17 here).
  const double constant = 0.5 * p.eta * p.c;
  EXPECT_NEAR(s.certified_objective - constant, -2.07e17, 0.01e17);
  EXPECT_NEAR(s.objective, s.certified_objective, 1e-12 * constant);
  EXPECT_LE(s.certified_constraint, p.radius * (1.0 + 1e-12));
  std::printf("exp3 trial 50 step 185: objective - eta c/2 = %.6g, gap %.3g, kkt %.3g\n",
              s.certified_objective - constant, s.optimality_gap, s.kkt_residual);
  Instance in;
  in.B = B;
  in.p = p;
  in.cons = Cons::kActive;
  EXPECT_TRUE(CheckKkt(in, s, kFrobeniusTol));
  // The independent reference (cvxopt, which meets its 1e-13 tolerance here): the same
  // minimum to 1e-12 of the variable part (measured: 1.2e-14 apart, cvxopt's point being
  // 3e-12 infeasible).
  const std::vector<json> ref = RunCvxopt({in});
  ASSERT_EQ(ref.size(), 1u);
  EXPECT_FALSE(ref[0].at("infeasible").get<bool>());
  EXPECT_NEAR(s.objective, ref[0].at("objective").get<double>(),
              1e-12 * std::abs(s.objective - constant));

  // The certificate convicts an answer that moves along S's weakest eigenvector (the old
  // rule's error: ~1e4 times too large a gain there). Moving Y by 1e6 along it costs about
  // (eta + beta)/2 * 49.3 * 1e12 = 2.7e14 of objective: far above kCertificateTol's share.
  Eigen::SelfAdjointEigenSolver<Mat> es(p.S);
  AliceStepSolution bad = s;
  bad.K += Pinv(B) * (1e6 * Vec::Ones(3).normalized()) * es.eigenvectors().col(0).transpose();
  solver.Certify(p, &bad);
  EXPECT_FALSE(bad.certified);
  EXPECT_GT(bad.certified_objective - s.certified_objective, 1e14);
  EXPECT_GT(bad.optimality_gap, 1e14);
}

#ifdef ALICEBENCH_COUNT_MALLOC
TEST(AliceSolverTest, FrobeniusSolveDoesNotAllocate) {
  Gen g(13);
  for (int k = 0; k < 40; ++k) {
    InstanceSpec sp;
    sp.n = 3;
    sp.m = 3;
    sp.rank_B = k % 4 == 0 ? 2 : 3;
    sp.lambda_factor = k % 3 == 0 ? 0.0 : 0.05;
    sp.cons = k % 2 == 0 ? Cons::kActive : Cons::kInfeasible;
    const Instance in = MakeInstance(g, sp);
    AliceStepSolver solver(in.B);
    AliceStepSolution s;
    solver.Solve(in.p, &s);  // sizes out's fields
    g_mallocs = 0;
    g_counting = true;
    solver.Solve(in.p, &s);
    g_counting = false;
    EXPECT_EQ(g_mallocs.load(), 0) << k;
  }
}
#endif

}  // namespace
}  // namespace alicebench
