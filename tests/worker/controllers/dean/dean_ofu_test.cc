// OFU's pieces (worker/controllers/dean/ofu.h): the gradient of tr P against finite differences (scipy), the
// weighted-ball projection (inside fixed, outside on the boundary, optimal against SLSQP and
// by its KKT conditions), and the projected-gradient descent against an independent port of
// their ofu_pgd on scipy.
#include "worker/controllers/dean/ofu.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "tests/worker/controllers/dean/dean_test_util.h"
#include "worker/solvers/riccati.h"

namespace alicebench {
namespace {

using dean_test::FromJson;
using dean_test::RandomPd;
using dean_test::ToJson;

// Central differences with h = 1e-6 on tr P ~ 30 have truncation error ~h^2 |f'''| ~ 1e-11 and
// rounding error ~1e-16 * 30 / 1e-6 ~ 3e-9 (scipy's DARE is accurate to ~1e-14 relative), so
// 1e-6 relative to the gradient's norm separates a right formula from a wrong one (O(1)).
constexpr double kFdStep = 1e-6;
constexpr double kFdRelTol = 1e-6;
// The closed form and the per-entry route are the same algebra in another order.
constexpr double kSameAlgebraRelTol = 1e-10;

struct GradCase {
  Mat A, B, Q, R;
};

std::vector<GradCase> GradCases() {
  std::vector<GradCase> cases;
  const Mat A = dean_test::DeanA();
  cases.push_back({A, Mat::Identity(3, 3), 10 * Mat::Identity(3, 3), Mat::Identity(3, 3)});
  // A perturbed estimate of it, as OFU sees them.
  Mat A2 = A, B2 = Mat::Identity(3, 3);
  A2(0, 1) += 0.05;
  A2(2, 2) -= 0.1;
  B2(1, 0) = 0.2;
  B2(2, 2) = 1.3;
  cases.push_back({A2, B2, 10 * Mat::Identity(3, 3), Mat::Identity(3, 3)});
  // n = 3, m = 2, non-identity costs: B is not square, Q and R are not multiples of I.
  Mat A3(3, 3), B3(3, 2), Q3(3, 3), R3(2, 2);
  A3 << 1.1, 0.3, 0.0, 0.0, 0.8, 0.4, -0.2, 0.0, 1.05;
  B3 << 1.0, 0.0, 0.3, 1.0, 0.0, 0.6;
  Q3 << 2.0, 0.5, 0.0, 0.5, 1.0, 0.1, 0.0, 0.1, 3.0;
  R3 << 1.0, 0.2, 0.2, 0.5;
  cases.push_back({A3, B3, Q3, R3});
  return cases;
}

TEST(OfuGradientTest, MatchesScipyFiniteDifferencesAndPerEntryRoute) {
  const std::vector<GradCase> cases = GradCases();
  nlohmann::json problems = nlohmann::json::array();
  for (const GradCase& c : cases) {
    problems.push_back({{"kind", "tracep_fd"},
                        {"A", ToJson(c.A)},
                        {"B", ToJson(c.B)},
                        {"Q", ToJson(c.Q)},
                        {"R", ToJson(c.R)},
                        {"h", kFdStep}});
  }
  const nlohmann::json ref = dean_test::Reference(problems);
  for (size_t k = 0; k < cases.size(); ++k) {
    const GradCase& c = cases[k];
    absl::StatusOr<DareSolution> s = SolveDare(c.A, c.B, c.Q, c.R);
    ASSERT_TRUE(s.ok()) << s.status();
    absl::StatusOr<Mat> g = TracePGradient(c.A, c.B, *s);
    absl::StatusOr<Mat> g_entry = TracePGradientPerEntry(c.A, c.B, *s);
    ASSERT_TRUE(g.ok() && g_entry.ok());
    const Mat fd = FromJson(ref[k]["grad"]);
    ASSERT_EQ(g->rows(), fd.rows());
    ASSERT_EQ(g->cols(), fd.cols());
    EXPECT_LT((*g - fd).norm(), kFdRelTol * fd.norm()) << "case " << k << "\n" << *g << "\n" << fd;
    EXPECT_LT((*g - *g_entry).norm(), kSameAlgebraRelTol * fd.norm()) << "case " << k;
  }
}

// Random instances of the projection: V PD with condition numbers up to 1e4 (V_n of real data
// has ~1e2), centres and points of every scale.
struct ProjCase {
  Mat M, c, V;
  double eps;
};

std::vector<ProjCase> ProjCases(int count, uint64_t seed) {
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<ProjCase> out;
  for (int k = 0; k < count; ++k) {
    const int n = 1 + k % 3, d = n + 1 + k % 2;
    ProjCase pc;
    pc.V = RandomPd(d, std::pow(10.0, 4.0 * u(gen)), gen);
    pc.c = Mat(n, d);
    pc.M = Mat(n, d);
    for (int i = 0; i < n; ++i)
      for (int j = 0; j < d; ++j) {
        pc.c(i, j) = g(gen);
        pc.M(i, j) = pc.c(i, j) + 3.0 * g(gen);
      }
    pc.eps = std::pow(10.0, -3.0 + 3.0 * u(gen));
    out.push_back(pc);
  }
  return out;
}

TEST(WeightedBallTest, InsidePointsAreFixed) {
  for (const ProjCase& pc : ProjCases(50, 1)) {
    const WeightedBallProjector ball(pc.c, pc.V, pc.eps);
    // Scale M - c into the ball: tr(t^2 D V D') = 0.5 eps.
    const double r = ball.Distance2(pc.M);
    const Mat inside = pc.c + std::sqrt(0.5 * pc.eps / r) * (pc.M - pc.c);
    const Mat p = ball.Project(inside);
    EXPECT_EQ(p, inside);  // exactly: no arithmetic on points already in the set
    EXPECT_EQ(ball.Project(pc.c), pc.c);
  }
}

TEST(WeightedBallTest, OutsidePointsLandOnTheBoundaryAndSatisfyKkt) {
  for (const ProjCase& pc : ProjCases(200, 2)) {
    const WeightedBallProjector ball(pc.c, pc.V, pc.eps);
    ASSERT_GT(ball.Distance2(pc.M), pc.eps);
    const Mat p = ball.Project(pc.M);
    const double r = ball.Distance2(p);
    // Feasible, and on the boundary to the root finder's tolerance (1e-12) plus rounding.
    EXPECT_LE(r, pc.eps);
    EXPECT_GE(r, pc.eps * (1.0 - 1e-10));
    // KKT of min ||theta - M||^2 s.t. tr((theta - c) V (theta - c)') <= eps, active:
    //   M - p = lambda (p - c) V with lambda >= 0.
    const Mat G = (p - pc.c) * pc.V;
    const Eigen::Map<const Vec> gv(G.data(), G.size());
    const Mat Dm = pc.M - p;
    const Eigen::Map<const Vec> dv(Dm.data(), Dm.size());
    const double lambda = gv.dot(dv) / gv.squaredNorm();
    EXPECT_GT(lambda, 0.0);
    EXPECT_LT((dv - lambda * gv).norm(), 1e-8 * std::max(1.0, dv.norm()));
  }
}

TEST(WeightedBallTest, MatchesScipySlsqp) {
  const std::vector<ProjCase> cases = ProjCases(12, 3);
  nlohmann::json problems = nlohmann::json::array();
  for (const ProjCase& pc : cases) {
    problems.push_back({{"kind", "project"},
                        {"M", ToJson(pc.M)},
                        {"c", ToJson(pc.c)},
                        {"V", ToJson(pc.V)},
                        {"eps", pc.eps}});
  }
  const nlohmann::json ref = dean_test::Reference(problems);
  for (size_t k = 0; k < cases.size(); ++k) {
    const ProjCase& pc = cases[k];
    const Mat p = WeightedBallProjector(pc.c, pc.V, pc.eps).Project(pc.M);
    const Mat q = FromJson(ref[k]["theta"]);
    // A general NLP solver's answer: the same point to its tolerance, and never closer to M
    // than ours by more than that tolerance (we are the exact minimiser).
    const double scale = std::max(1.0, (pc.M - pc.c).norm());
    EXPECT_LT((p - q).norm(), 1e-5 * scale) << "case " << k;
    EXPECT_LE((pc.M - p).norm(), (pc.M - q).norm() + 1e-8 * scale) << "case " << k;
  }
}

TEST(WeightedBallTest, ZeroRadiusIsTheCentre) {
  Mat c(1, 2), M(1, 2);
  c << 1.0, 2.0;
  M << 3.0, -1.0;
  const WeightedBallProjector ball(c, Mat::Identity(2, 2), 0.0);
  EXPECT_EQ(ball.Project(M), c);
}

// A Dean-like design problem: the ridge estimate after their prime (100 steps, K_init,
// excitation 1) and its true weighted error.
struct DesignProblem {
  Mat theta_hat, V_n;
  double eps;
};

DesignProblem DeanLikeProblem(uint64_t seed) {
  const Mat A = dean_test::DeanA(), B = Mat::Identity(3, 3);
  const Mat K0 = SolveDare(A, B, 1e-3 * Mat::Identity(3, 3), Mat::Identity(3, 3))->K;
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> g;
  RidgeRegression r(3, 3, 1e-5);
  Vec x = Vec::Zero(3);
  for (int s = 0; s < 100; ++s) {
    Vec e(3), w(3);
    for (int i = 0; i < 3; ++i) e(i) = g(gen);
    for (int i = 0; i < 3; ++i) w(i) = g(gen);
    const Vec u = K0 * x + e;
    const Vec xn = A * x + B * u + w;
    r.Add(x, u, xn);
    x = xn;
  }
  const RidgeEstimate est = *r.Estimate();
  return {est.theta, est.V_n, ErrorOracle(A, B).Of(est).weighted};
}

TEST(OfuPgdTest, MatchesIndependentScipyPort) {
  const Mat Q = 10 * Mat::Identity(3, 3), R = Mat::Identity(3, 3);
  const OfuConfig c;  // their defaults: step 0.01, 100 iterations, rel_tol 1e-6
  std::vector<DesignProblem> probs;
  nlohmann::json problems = nlohmann::json::array();
  for (uint64_t seed : {1, 2, 3}) {
    probs.push_back(DeanLikeProblem(seed));
    problems.push_back({{"kind", "ofu_pgd"},
                        {"theta_hat", ToJson(probs.back().theta_hat)},
                        {"V", ToJson(probs.back().V_n)},
                        {"eps", probs.back().eps},
                        {"Q", ToJson(Q)},
                        {"R", ToJson(R)},
                        {"step", c.step_size},
                        {"max_iters", c.max_iters},
                        {"rel_tol", c.rel_tol}});
  }
  const nlohmann::json ref = dean_test::Reference(problems);
  for (size_t k = 0; k < probs.size(); ++k) {
    const DesignProblem& p = probs[k];
    const WeightedBallProjector ball(p.theta_hat, p.V_n, p.eps);
    absl::StatusOr<OfuSolution> sol = OfuProjectedGradient(p.theta_hat, ball, Q, R, c);
    ASSERT_TRUE(sol.ok()) << sol.status();
    EXPECT_EQ(sol->iterations, ref[k]["iterations"].get<int>()) << "case " << k;
    // Both follow the same deterministic path; they differ by the solvers' rounding (~1e-13
    // per step, amplified over <= 100 steps), far below the step length 1e-2 ||grad||.
    EXPECT_LT((sol->theta - FromJson(ref[k]["theta"])).norm(), 1e-8) << "case " << k;
    // Optimism: tr P decreased, the point is in the confidence set, K is its LQR gain.
    EXPECT_LT(sol->f_end, sol->f_start);
    EXPECT_LE(ball.Distance2(sol->theta), p.eps);
    const DareSolution d = *SolveDare(sol->theta.leftCols(3), sol->theta.rightCols(3), Q, R);
    EXPECT_LT((d.K - sol->dare.K).norm(), 1e-9);
    EXPECT_NEAR(d.P.trace(), sol->f_end, 1e-9 * sol->f_end);
  }
}

TEST(OfuPgdTest, IterationCapIsReported) {
  const DesignProblem p = DeanLikeProblem(4);
  OfuConfig c;
  c.max_iters = 3;
  c.rel_tol = 0.0;  // never satisfied by a strict decrease
  const WeightedBallProjector ball(p.theta_hat, p.V_n, p.eps);
  absl::StatusOr<OfuSolution> sol =
      OfuProjectedGradient(p.theta_hat, ball, 10 * Mat::Identity(3, 3), Mat::Identity(3, 3), c);
  ASSERT_TRUE(sol.ok());
  EXPECT_TRUE(sol->hit_cap);
  EXPECT_EQ(sol->iterations, 3);
}

TEST(OfuConfigTest, ValidatesNamingTheField) {
  v1::OfuParams p;
  p.set_step_size(0.0);
  absl::StatusOr<OfuConfig> c = MakeOfuConfig(p, "algorithms[1].ofu");
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("algorithms[1].ofu.step_size"), std::string::npos);
  p.Clear();
  p.set_max_iters(0);
  EXPECT_NE(MakeOfuConfig(p, "x").status().message().find("x.max_iters"), std::string::npos);
  p.Clear();
  p.set_det_factor(0.5);
  EXPECT_NE(MakeOfuConfig(p, "x").status().message().find("x.det_factor"), std::string::npos);
  p.Clear();
  p.set_reg(std::nan(""));
  EXPECT_NE(MakeOfuConfig(p, "x").status().message().find("x.reg"), std::string::npos);
  p.Clear();
  c = MakeOfuConfig(p, "x");
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->step_size, 0.01);
  EXPECT_EQ(c->max_iters, 100);
  EXPECT_EQ(c->rel_tol, 1e-6);
  EXPECT_EQ(c->min_epoch_length, 10);
  EXPECT_EQ(c->det_factor, 2.0);
  EXPECT_EQ(c->reg, 1e-5);
}

}  // namespace
}  // namespace alicebench
