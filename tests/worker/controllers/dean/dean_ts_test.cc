// Thompson sampling's draws (worker/controllers/dean/ts.h): always inside the confidence ellipsoid, and uniform
// in it (the radial law r^d and an isotropic direction), by tests that a wrong sampler fails.
#include "worker/controllers/dean/ts.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "tests/worker/controllers/dean/dean_test_util.h"

namespace alicebench {
namespace {

using dean_test::RandomPd;

constexpr int kDraws = 4000;
// Kolmogorov-Smirnov: P(sqrt(N) D_N > 1.949) = 0.001 under the null, for large N.
constexpr double kKsCritical = 1.949;

// sqrt(N) times the KS distance of `u` from Uniform(0, 1).
double KsStatistic(std::vector<double> u) {
  std::sort(u.begin(), u.end());
  const double N = static_cast<double>(u.size());
  double D = 0.0;
  for (size_t i = 0; i < u.size(); ++i)
    D = std::max({D, (i + 1) / N - u[i], u[i] - i / N});
  return std::sqrt(N) * D;
}

struct Sample {
  std::vector<double> r;  // sqrt(tr(D V D') / eps) in [0, 1]
  Mat y;                  // whitened unit directions, one per column
};

// n = 2 rows, d = 3 columns: a 6-dimensional ellipsoid.
Sample Draw(double eps, int count) {
  Mat c(2, 3);
  c << 1.0, -0.5, 0.2, 0.3, 2.0, -1.0;
  std::mt19937_64 pd_gen(9);
  const Mat V = RandomPd(3, 50.0, pd_gen);
  const EllipsoidSampler sampler(c, V, eps);
  EXPECT_TRUE(sampler.ok());
  Eigen::SelfAdjointEigenSolver<Mat> es(V);
  const Mat V_sqrt = es.operatorSqrt();
  const RandomStream rs(11, 3, 42);
  Sample s;
  s.y.resize(6, count);
  for (int k = 0; k < count; ++k) {
    int64_t tries = 0;
    std::optional<Mat> theta = sampler.Draw(rs, static_cast<uint64_t>(k), 1 << 24, 100, &tries);
    EXPECT_TRUE(theta.has_value());
    if (!theta) continue;
    const double d2 = sampler.Distance2(*theta);
    EXPECT_LE(d2, eps);  // inside, as their containment test measures it
    EXPECT_EQ(tries, 1);  // in exact arithmetic the map lands inside: the first try suffices
    s.r.push_back(std::sqrt(d2 / eps));
    const Mat z = (*theta - c) * V_sqrt / std::sqrt(d2);  // unit Frobenius norm if uniform
    s.y.col(k) = Eigen::Map<const Vec>(z.data(), 6);
  }
  return s;
}

TEST(EllipsoidSamplerTest, DrawsAreInsideAndRadiallyUniform) {
  const Sample s = Draw(0.37, kDraws);
  ASSERT_EQ(s.r.size(), static_cast<size_t>(kDraws));
  // Uniform in a 6-dimensional ball: P(r <= x) = x^6, so r^6 ~ U(0, 1).
  std::vector<double> u6, u2;
  for (double r : s.r) {
    u6.push_back(std::pow(r, 6.0));
    u2.push_back(r * r);
  }
  EXPECT_LT(KsStatistic(u6), kKsCritical);
  // The same test rejects the law of a 2-dimensional ball (a sampler with the wrong exponent).
  EXPECT_GT(KsStatistic(u2), 10 * kKsCritical);
}

TEST(EllipsoidSamplerTest, DirectionsAreIsotropic) {
  const Sample s = Draw(2.0, kDraws);
  const double N = kDraws, d = 6;
  // Uniform on the unit sphere in R^6: E y = 0, E y y' = I/6; the sd of a coordinate's mean is
  // sqrt(1/(6N)); of a mean of y_i^2, sqrt(E y^4 - 1/36) / sqrt(N) with E y^4 = 3/(d(d+2)); of
  // a mean of y_i y_j, sqrt(1/(d(d+2)) / N). 4.5 sd bounds all 27 statistics at ~1e-4 overall.
  const Vec mean = s.y.rowwise().mean();
  const Mat second = s.y * s.y.transpose() / N;
  const double sd_mean = std::sqrt(1.0 / (d * N));
  const double sd_diag = std::sqrt((3.0 / (d * (d + 2)) - 1.0 / (d * d)) / N);
  const double sd_off = std::sqrt(1.0 / (d * (d + 2)) / N);
  for (int i = 0; i < 6; ++i) {
    EXPECT_LT(std::abs(mean(i)), 4.5 * sd_mean) << i;
    EXPECT_LT(std::abs(second(i, i) - 1.0 / d), 4.5 * sd_diag) << i;
    for (int j = 0; j < i; ++j) EXPECT_LT(std::abs(second(i, j)), 4.5 * sd_off) << i << "," << j;
  }
  for (int k = 0; k < kDraws; ++k) EXPECT_NEAR(s.y.col(k).norm(), 1.0, 1e-12);
}

TEST(EllipsoidSamplerTest, DrawsArePureFunctionsOfTheirKeys) {
  Mat c = Mat::Zero(1, 2);
  const EllipsoidSampler sampler(c, Mat::Identity(2, 2), 1.0);
  const RandomStream rs(1, 2, 3);
  const Mat a = *sampler.Draw(rs, 5, 1 << 24, 10);
  EXPECT_EQ(a, *sampler.Draw(rs, 5, 1 << 24, 10));
  EXPECT_NE(a, *sampler.Draw(rs, 6, 1 << 24, 10));
  EXPECT_NE(a, *sampler.Draw(RandomStream(1, 3, 3), 5, 1 << 24, 10));
}

TEST(EllipsoidSamplerTest, RefusesAnIllConditionedWeight) {
  Mat V = Mat::Identity(2, 2);
  V(1, 1) = 1e-12;  // their pd_inv_sqrt asserts eigenvalues >= 1e-8
  EXPECT_FALSE(EllipsoidSampler(Mat::Zero(1, 2), V, 1.0).ok());
  EXPECT_FALSE(EllipsoidSampler(Mat::Zero(1, 2), Mat::Identity(2, 2), -1.0).ok());
}

TEST(TsConfigTest, ValidatesNamingTheField) {
  v1::TsParams p;
  p.set_tau(10);  // must exceed min_epoch_length = 10 (their assert)
  absl::StatusOr<TsConfig> c = MakeTsConfig(p, "algorithms[3].ts");
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("algorithms[3].ts.tau"), std::string::npos) << c.status();
  p.Clear();
  p.set_max_tries(0);
  EXPECT_NE(MakeTsConfig(p, "x").status().message().find("x.max_tries"), std::string::npos);
  p.set_max_tries(kMaxSamplingTries + 1);
  EXPECT_NE(MakeTsConfig(p, "x").status().message().find("x.max_tries"), std::string::npos);
  p.Clear();
  p.set_reg(-1);
  EXPECT_NE(MakeTsConfig(p, "x").status().message().find("x.reg"), std::string::npos);
  p.Clear();
  c = MakeTsConfig(p, "x");
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->tau, 500);
  EXPECT_EQ(c->max_tries, 100000);
  EXPECT_EQ(c->min_epoch_length, 10);
  EXPECT_EQ(c->det_factor, 2.0);
}

}  // namespace
}  // namespace alicebench
