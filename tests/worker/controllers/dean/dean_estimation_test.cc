// Ridge least squares of [A B] and its error bounds (worker/controllers/dean/estimation.h): against numpy, and
// the honest bootstrap bound's coverage on simulated data.
#include "worker/controllers/dean/estimation.h"

#include <cmath>
#include <cstdio>
#include <random>

#include <gtest/gtest.h>

#include "tests/worker/controllers/dean/dean_test_util.h"

namespace alicebench {
namespace {

using dean_test::FromJson;
using dean_test::ToJson;

// numpy solves the same normal equations by LU, we by Cholesky of the same matrix: both are
// backward stable, and V here has condition number below 1e6, so 1e-9 relative is ample.
constexpr double kNumpyRelTol = 1e-9;

struct Data {
  Mat X, U, Xn;
};

// A stable system with n = 3, m = 2 (so that n and m cannot be confused) driven by random
// inputs: x_{s+1} = A x_s + B u_s + w.
Data Simulate(int N, uint64_t seed) {
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> g;
  Mat A(3, 3), B(3, 2);
  A << 0.9, 0.2, 0.0, -0.1, 0.8, 0.1, 0.05, 0.0, 0.7;
  B << 1.0, 0.0, 0.5, 1.0, 0.0, -0.5;
  Data d{Mat(N, 3), Mat(N, 2), Mat(N, 3)};
  Vec x = Vec::Zero(3);
  for (int s = 0; s < N; ++s) {
    Vec u(2), w(3);
    for (int i = 0; i < 2; ++i) u(i) = g(gen);
    for (int i = 0; i < 3; ++i) w(i) = 0.5 * g(gen);
    const Vec xn = A * x + B * u + w;
    d.X.row(s) = x.transpose();
    d.U.row(s) = u.transpose();
    d.Xn.row(s) = xn.transpose();
    x = xn;
  }
  return d;
}

RidgeRegression Fit(const Data& d, double reg) {
  RidgeRegression r(3, 2, reg);
  for (int s = 0; s < d.X.rows(); ++s)
    r.Add(d.X.row(s).transpose(), d.U.row(s).transpose(), d.Xn.row(s).transpose());
  return r;
}

double RelErr(const Mat& a, const Mat& b) { return (a - b).norm() / std::max(1.0, b.norm()); }

TEST(RidgeRegressionTest, MatchesNumpy) {
  nlohmann::json problems = nlohmann::json::array();
  std::vector<std::pair<Data, double>> cases;
  for (auto [N, reg] : std::vector<std::pair<int, double>>{{40, 1e-5}, {7, 0.3}, {300, 1e-5}}) {
    cases.push_back({Simulate(N, 100 + N), reg});
    problems.push_back({{"kind", "ridge"},
                        {"X", ToJson(cases.back().first.X)},
                        {"U", ToJson(cases.back().first.U)},
                        {"Xn", ToJson(cases.back().first.Xn)},
                        {"reg", reg}});
  }
  const nlohmann::json ref = dean_test::Reference(problems);
  ASSERT_EQ(ref.size(), cases.size());
  for (size_t k = 0; k < cases.size(); ++k) {
    const RidgeRegression r = Fit(cases[k].first, cases[k].second);
    absl::StatusOr<RidgeEstimate> est = r.Estimate();
    ASSERT_TRUE(est.ok()) << est.status();
    EXPECT_LT(RelErr(est->theta, FromJson(ref[k]["theta"])), kNumpyRelTol) << k;
    EXPECT_LT(RelErr(est->V, FromJson(ref[k]["V"])), kNumpyRelTol) << k;
    EXPECT_NEAR(r.LogDetV(), ref[k]["logdet"].get<double>(),
                kNumpyRelTol * std::abs(ref[k]["logdet"].get<double>()))
        << k;
    EXPECT_LT(RelErr(r.ResidualCovariance(*est), FromJson(ref[k]["sigma_hat"])), 1e-7) << k;
    EXPECT_EQ(est->N, cases[k].first.X.rows());
    EXPECT_LT(RelErr(est->V_n, est->V / static_cast<double>(est->N)), 1e-15);
    EXPECT_LT(RelErr(est->A_hat, est->theta.leftCols(3)), 1e-15);
    EXPECT_LT(RelErr(est->B_hat, est->theta.rightCols(2)), 1e-15);
  }
}

TEST(RidgeRegressionTest, NoDataIsAnError) {
  RidgeRegression r(2, 1, 1e-5);
  EXPECT_EQ(r.Estimate().status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST(ErrorOracleTest, TrueErrorsAsTheirCode) {
  Mat A(2, 2), B(2, 1);
  A << 1.0, 0.5, -0.2, 0.9;
  B << 1.0, 0.3;
  RidgeEstimate est;
  est.theta.resize(2, 3);
  est.theta << 1.1, 0.4, 0.9, -0.25, 0.95, 0.2;
  est.A_hat = est.theta.leftCols(2);
  est.B_hat = est.theta.rightCols(1);
  est.V_n = Mat::Identity(3, 3);
  est.V_n(0, 1) = est.V_n(1, 0) = 0.3;
  est.V_n(2, 2) = 2.0;
  const ErrorBounds b = ErrorOracle(A, B).Of(est);
  // Independent: singular values by Eigen's Jacobi SVD; the weighted error written out.
  EXPECT_NEAR(b.eps_A, Eigen::JacobiSVD<Mat>(est.A_hat - A).singularValues()(0), 1e-14);
  EXPECT_NEAR(b.eps_B, (est.B_hat - B).norm(), 1e-14);  // a column: ||.||_2 = Euclidean
  double w = 0.0;
  Mat D(2, 3);
  D << est.A_hat - A, est.B_hat - B;
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) w += D(i, j) * est.V_n(j, k) * D(i, k);
  EXPECT_NEAR(b.weighted, w, 1e-14);
}

// The honest bound must cover the true error with about its nominal probability: over 300
// simulated data sets the (1 - delta) = 0.9 bootstrap quantile should exceed the true error in
// 0.9 of them. Binomial(300, 0.9) has sd 0.017; [0.84, 0.96] is +-3.5 sd. A bound that ignored
// the noise level, the design, or the square-root scaling would land far outside.
TEST(BootstrapTest, CoverageNearNominal) {
  Mat A(3, 3), B(3, 2);
  A << 0.9, 0.2, 0.0, -0.1, 0.8, 0.1, 0.05, 0.0, 0.7;
  B << 1.0, 0.0, 0.5, 1.0, 0.0, -0.5;
  const ErrorOracle oracle(A, B);
  constexpr int kReps = 300;
  constexpr double kDelta = 0.1;
  int cover_w = 0, cover_A = 0, cover_B = 0;
  int median_w = 0;  // the delta = 0.5 quantile: covers half the time (sd 0.029; +-3.5 sd)
  for (int rep = 0; rep < kReps; ++rep) {
    const Data d = Simulate(60, 1000 + rep);
    const RidgeRegression r = Fit(d, 1e-5);
    const RidgeEstimate est = *r.Estimate();
    const ErrorBounds truth = oracle.Of(est);
    const RandomStream rs(77, rep, 5);
    const ErrorBounds b = BootstrapErrorBounds(r, est, rs, 0, /*slot_base=*/1, 200, kDelta,
                                               /*spectral=*/true);
    cover_w += truth.weighted <= b.weighted;
    median_w += truth.weighted <=
                BootstrapErrorBounds(r, est, rs, 0, /*slot_base=*/1, 200, 0.5, false).weighted;
    cover_A += truth.eps_A <= b.eps_A;
    cover_B += truth.eps_B <= b.eps_B;
  }
  for (int c : {cover_w, cover_A, cover_B}) {
    EXPECT_GE(c, 0.84 * kReps);
    EXPECT_LE(c, 0.96 * kReps);
  }
  EXPECT_GE(median_w, 0.40 * kReps);
  EXPECT_LE(median_w, 0.60 * kReps);
  std::printf("coverage at 0.9: weighted %d, eps_A %d, eps_B %d; at 0.5: %d (of %d)\n", cover_w,
              cover_A, cover_B, median_w, kReps);
}

TEST(BootstrapTest, DeterministicAndSpectralOptional) {
  const Data d = Simulate(50, 3);
  const RidgeRegression r = Fit(d, 1e-5);
  const RidgeEstimate est = *r.Estimate();
  const RandomStream rs(1, 2, 3);
  const ErrorBounds a = BootstrapErrorBounds(r, est, rs, 4, 1, 50, 0.05, true);
  const ErrorBounds b = BootstrapErrorBounds(r, est, rs, 4, 1, 50, 0.05, false);
  EXPECT_EQ(a.weighted, b.weighted);  // the same draws, bit for bit
  EXPECT_GT(a.eps_A, 0.0);
  EXPECT_EQ(b.eps_A, 0.0);
  const ErrorBounds c = BootstrapErrorBounds(r, est, RandomStream(1, 3, 3), 4, 1, 50, 0.05, false);
  EXPECT_NE(a.weighted, c.weighted);  // another trial's stream, other draws
}

TEST(ErrorBoundSourceTest, ValidatesParametersNamingTheField) {
  const ErrorOracle oracle(Mat::Identity(2, 2), Mat::Identity(2, 1));
  v1::ErrorBoundParams p;
  p.set_multiplier(-1.0);
  absl::StatusOr<ErrorBoundSource> s = ErrorBoundSource::Create(p, "algorithms[2].ofu.error_bound", oracle);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("algorithms[2].ofu.error_bound.multiplier"), std::string::npos)
      << s.status();

  p.Clear();
  p.set_bootstrap_samples(50);  // a bootstrap knob in ORACLE mode
  s = ErrorBoundSource::Create(p, "f", oracle);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);

  p.Clear();
  p.set_mode(v1::ErrorBoundParams::BOOTSTRAP);
  p.set_bootstrap_samples(5);
  s = ErrorBoundSource::Create(p, "f", std::nullopt);
  EXPECT_NE(s.status().message().find("f.bootstrap_samples"), std::string::npos) << s.status();
  p.set_bootstrap_samples(100);
  p.set_bootstrap_delta(1.0);
  s = ErrorBoundSource::Create(p, "f", std::nullopt);
  EXPECT_NE(s.status().message().find("f.bootstrap_delta"), std::string::npos) << s.status();
  p.clear_bootstrap_delta();
  s = ErrorBoundSource::Create(p, "f", std::nullopt);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_FALSE(s->is_oracle());
  EXPECT_FALSE(IsOracle(p));
  EXPECT_TRUE(IsOracle(v1::ErrorBoundParams()));  // absent = ORACLE, as their code
}

TEST(ErrorBoundSourceTest, MultiplierScalesEveryBound) {
  Mat A(2, 2), B(2, 1);
  A << 1.0, 0.5, -0.2, 0.9;
  B << 1.0, 0.3;
  RidgeRegression r(2, 1, 1e-5);
  std::mt19937_64 gen(5);
  std::normal_distribution<double> g;
  Vec x = Vec::Zero(2);
  for (int s = 0; s < 30; ++s) {
    Vec u(1), w(2);
    u << g(gen);
    w << g(gen), g(gen);
    const Vec xn = 0.5 * A * x + B * u + w;
    r.Add(x, u, xn);
    x = xn;
  }
  const RidgeEstimate est = *r.Estimate();
  v1::ErrorBoundParams p;
  p.set_multiplier(3.0);
  const ErrorBoundSource s = *ErrorBoundSource::Create(p, "f", ErrorOracle(A, B));
  const ErrorBounds b = s.Bounds(r, est, RandomStream(1, 1, 1), 0, 1, true);
  const ErrorBounds t = ErrorOracle(A, B).Of(est);
  EXPECT_DOUBLE_EQ(b.weighted, 3.0 * t.weighted);
  EXPECT_DOUBLE_EQ(b.eps_A, 3.0 * t.eps_A);
  EXPECT_DOUBLE_EQ(b.eps_B, 3.0 * t.eps_B);
}

}  // namespace
}  // namespace alicebench
