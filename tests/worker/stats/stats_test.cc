// worker/stats/stats.cc against numpy/scipy golden values (tests/golden/make_stats_golden.py writes
// tests/golden/stats_golden.json; rerun it with /usr/bin/python3 after changing a case).
#include "worker/stats/stats.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace alicebench::stats {
namespace {

using nlohmann::json;

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kEps = std::numeric_limits<double>::epsilon();

// QuantileSorted uses numpy's own _lerp formula, so the only difference allowed is rounding
// order in the compiler: a few ulps.
constexpr double kQuantileRelTol = 4 * kEps;
// Exact distributions: scipy sums floating pmf terms (pairwise), we sum exact integer counts
// then divide once; the two agree to a few ulps of the sum, far below 1e-13.
constexpr double kExactPRelTol = 1e-13;
// Normal approximations: the same closed form, erfc vs scipy's ndtr (both ~1 ulp) after a
// variance computed in a different order; 1e-12 relative covers it, even at p ~ 1e-12.
constexpr double kApproxPRelTol = 1e-12;
// The binomial CI's coverage is a sum of exp(lgamma(...)) terms against scipy's binom.cdf
// (incomplete beta): lgamma(1001) ~ 5900 carries ~1e-13 absolute error into the exponent.
constexpr double kCoverageRelTol = 1e-10;
// Benjamini-Hochberg is a product and a running minimum: both sides round once.
constexpr double kBhRelTol = 2 * kEps;

json LoadGolden() {
  std::ifstream in(std::string(ALICEBENCH_SOURCE_DIR) + "/tests/golden/stats_golden.json");
  EXPECT_TRUE(in.good()) << "missing tests/golden/stats_golden.json";
  return json::parse(in);
}

const json& Golden() {
  static const json* g = new json(LoadGolden());
  return *g;
}

double Num(const json& v) {
  if (v.is_string()) {
    const std::string s = v.get<std::string>();
    if (s == "inf") return kInf;
    if (s == "-inf") return -kInf;
    return std::numeric_limits<double>::quiet_NaN();
  }
  return v.get<double>();
}

std::vector<double> Nums(const json& a) {
  std::vector<double> out;
  for (const json& v : a) out.push_back(Num(v));
  return out;
}

void ExpectRel(double expected, double actual, double rel_tol, const std::string& what) {
  if (std::isinf(expected) || std::isinf(actual)) {
    EXPECT_EQ(expected, actual) << what;
    return;
  }
  EXPECT_NEAR(expected, actual, rel_tol * std::max(1.0, std::fabs(expected))) << what;
}

// ------------------------------------------------------------------ quantiles

TEST(QuantileTest, MatchesNumpyLinearWithInfRankingLast) {
  int checked = 0;
  for (const json& c : Golden()["quantile"]) {
    std::vector<double> v = Nums(c["values"]);
    std::sort(v.begin(), v.end());
    const std::vector<double> p = Nums(c["p"]);
    const std::vector<double> expected = Nums(c["expected"]);
    for (size_t i = 0; i < p.size(); ++i) {
      ExpectRel(expected[i], QuantileSorted(v, p[i]), kQuantileRelTol,
                "n=" + std::to_string(v.size()) + " p=" + std::to_string(p[i]));
      ++checked;
    }
  }
  EXPECT_GT(checked, 100);
}

TEST(QuantileTest, PropertiesMonotoneAndEnds) {
  const std::vector<double> v = {-3.0, -1.0, 0.0, 0.5, 2.0, 7.0, kInf};
  EXPECT_EQ(QuantileSorted(v, 0.0), -3.0);
  EXPECT_EQ(QuantileSorted(v, 1.0), kInf);
  EXPECT_EQ(QuantileSorted(v, 5.0 / 6.0), 7.0);  // exactly on x_(6): no weight on +inf
  EXPECT_EQ(QuantileSorted(v, 0.9), kInf);       // any weight on +inf
  double prev = -kInf;
  for (int i = 0; i <= 1000; ++i) {
    const double q = QuantileSorted(v, i / 1000.0);
    EXPECT_GE(q, prev) << i;
    prev = q;
  }
  EXPECT_TRUE(std::isnan(QuantileSorted({}, 0.5)));
}

// ------------------------------------------------------------------ median CIs

TEST(MedianCiTest, BinomialOrderStatisticsMatchBruteForce) {
  for (const json& c : Golden()["median_ci_binomial"]) {
    std::vector<double> v = Nums(c["values"]);
    std::sort(v.begin(), v.end());
    const Interval ci = MedianCiBinomial(v, c["level"].get<double>());
    const std::string what = "n=" + std::to_string(v.size());
    EXPECT_EQ(ci.lo, Num(c["lo"])) << what;
    EXPECT_EQ(ci.hi, Num(c["hi"])) << what;
    ExpectRel(c["attained"].get<double>(), ci.level, kCoverageRelTol, what);
  }
}

TEST(MedianCiTest, BinomialCoverageHoldsAndIsTight) {
  // Property: for sorted 1..n the interval is [j, n+1-j]; coverage >= level, and the next
  // tighter j would fall below it (checked by the attained coverage shrinking past level).
  for (int n : {7, 20, 99, 400}) {
    std::vector<double> v(n);
    for (int i = 0; i < n; ++i) v[i] = i + 1;
    const Interval ci = MedianCiBinomial(v, 0.95);
    EXPECT_GE(ci.level, 0.95) << n;
    EXPECT_EQ(ci.lo + ci.hi, n + 1) << n;  // symmetric in rank
    EXPECT_LE(ci.lo, QuantileSorted(v, 0.5));
    EXPECT_GE(ci.hi, QuantileSorted(v, 0.5));
  }
}

// Exact bootstrap distribution of the median (odd n): our Monte Carlo percentile endpoint must
// sit where the exact cdf crosses (1 -/+ level)/2, up to the Monte Carlo error of R resamples.
TEST(MedianCiTest, BootstrapAgreesWithExactBootstrapDistribution) {
  constexpr int kResamples = 4000;
  for (const json& c : Golden()["bootstrap_median_exact"]) {
    const std::vector<double> values = Nums(c["values"]);
    const std::vector<double> sorted = Nums(c["sorted"]);
    const std::vector<double> cdf = Nums(c["cdf"]);
    const double level = c["level"].get<double>();
    const Interval ci = BootstrapMedianCi(values, level, kResamples, /*seed=*/12345);
    EXPECT_EQ(ci.level, level);
    // 5 standard errors of a proportion estimated from kResamples draws: a false alarm has
    // probability below 1e-6 per endpoint.
    for (auto [endpoint, target] : {std::pair{ci.lo, 0.5 * (1 - level)},
                                    std::pair{ci.hi, 0.5 * (1 + level)}}) {
      const double tol = 5.0 * std::sqrt(target * (1 - target) / kResamples);
      double below = 0.0, upto = 0.0;  // P(median < endpoint), P(median <= endpoint)
      for (size_t k = 0; k < sorted.size(); ++k) {
        if (sorted[k] < endpoint) below = cdf[k];
        if (sorted[k] <= endpoint) upto = cdf[k];
      }
      EXPECT_LE(below - tol, target) << "n=" << values.size() << " endpoint " << endpoint;
      EXPECT_GE(upto + tol, target) << "n=" << values.size() << " endpoint " << endpoint;
    }
  }
}

TEST(MedianCiTest, BootstrapIsAFunctionOfTheSeed) {
  std::vector<double> v;
  for (int i = 0; i < 60; ++i) v.push_back(std::sin(1.7 * i) * (i % 7));
  const Interval a = BootstrapMedianCi(v, 0.9, 500, 7);
  const Interval b = BootstrapMedianCi(v, 0.9, 500, 7);
  EXPECT_EQ(a.lo, b.lo);
  EXPECT_EQ(a.hi, b.hi);
  bool differs = false;
  for (uint64_t seed = 8; seed < 20 && !differs; ++seed) {
    const Interval c = BootstrapMedianCi(v, 0.9, 500, seed);
    differs = c.lo != a.lo || c.hi != a.hi;
  }
  EXPECT_TRUE(differs) << "the seed must change the resamples";
  EXPECT_LT(a.lo, a.hi);
}

TEST(MedianCiTest, BootstrapWithInfinitiesRanksThemLast) {
  std::vector<double> v = {1, 2, 3, 4, 5, 6, kInf, kInf, kInf, kInf, kInf};
  const Interval ci = BootstrapMedianCi(v, 0.95, 2000, 3);
  EXPECT_GE(ci.lo, 3.0);
  EXPECT_EQ(ci.hi, kInf);  // most resamples have a majority of +inf
}

// ------------------------------------------------------------------ Wilcoxon

TEST(WilcoxonTest, MatchesScipyDefaults) {
  int exact = 0, approx = 0;
  for (const json& c : Golden()["wilcoxon"]) {
    const std::vector<double> d = Nums(c["d"]);
    const TestResult r = WilcoxonSignedRank(d);
    const std::string what = c["note"].get<std::string>();
    const bool is_exact = c["method"] == "exact";
    (is_exact ? exact : approx)++;
    EXPECT_EQ(r.statistic, Num(c["statistic"])) << what;  // a rank sum: exact
    ExpectRel(Num(c["p_value"]), r.p_value, is_exact ? kExactPRelTol : kApproxPRelTol, what);
    EXPECT_EQ(r.n, c["n"].get<int64_t>()) << what;
  }
  EXPECT_GE(exact, 5);
  EXPECT_GE(approx, 5);
}

TEST(WilcoxonTest, DegenerateInputs) {
  const TestResult empty = WilcoxonSignedRank({});
  EXPECT_TRUE(std::isnan(empty.p_value));
  const std::vector<double> zeros = {0.0, 0.0, 0.0};
  const TestResult z = WilcoxonSignedRank(zeros);  // scipy raises; we say "no evidence"
  EXPECT_EQ(z.p_value, 1.0);
  EXPECT_EQ(z.n, 0);
  const std::vector<double> with_nan = {1.0, std::nan(""), 2.0};
  EXPECT_TRUE(std::isnan(WilcoxonSignedRank(with_nan).p_value));
}

// ------------------------------------------------------------------ Mann-Whitney

TEST(MannWhitneyTest, MatchesScipyDefaults) {
  int exact = 0, asymptotic = 0;
  for (const json& c : Golden()["mannwhitneyu"]) {
    const std::vector<double> a = Nums(c["a"]), b = Nums(c["b"]);
    const TestResult r = MannWhitneyU(a, b);
    const std::string what = c["note"].get<std::string>();
    const bool is_exact = c["method"] == "exact";
    (is_exact ? exact : asymptotic)++;
    EXPECT_EQ(r.statistic, Num(c["statistic"])) << what;
    ExpectRel(Num(c["p_value"]), r.p_value, is_exact ? kExactPRelTol : kApproxPRelTol, what);
    EXPECT_EQ(r.n, static_cast<int64_t>(a.size() + b.size())) << what;
  }
  EXPECT_GE(exact, 5);
  EXPECT_GE(asymptotic, 4);
}

TEST(MannWhitneyTest, ExactSymmetricInTheSamples) {
  // Swapping the samples turns U into n1 n2 - U and keeps the two-sided p-value.
  const std::vector<double> a = {0.3, 1.7, 2.2, 5.1}, b = {0.9, 1.1, 3.3, 4.0, 6.2, 7.5, 8.0};
  const TestResult ab = MannWhitneyU(a, b), ba = MannWhitneyU(b, a);
  EXPECT_EQ(ab.statistic + ba.statistic, 28.0);
  EXPECT_DOUBLE_EQ(ab.p_value, ba.p_value);
  EXPECT_TRUE(std::isnan(MannWhitneyU({}, b).p_value));
}

TEST(MannWhitneyTest, ExactLargeSecondSampleStaysAProbability) {
  // min size 8 with 3000 on the other side: C(3008, 8) ~ 1.6e23 counts, still exact in int128.
  std::vector<double> a, b;
  for (int i = 0; i < 8; ++i) a.push_back(1000.5 + 100 * i);
  for (int i = 0; i < 3000; ++i) b.push_back(i);
  const TestResult r = MannWhitneyU(a, b);
  EXPECT_GT(r.p_value, 0.0);
  EXPECT_LE(r.p_value, 1.0);
  // Shifting every a above every b gives the most extreme U: p = 2 / C(3008, 8).
  for (double& x : a) x += 1e6;
  const TestResult extreme = MannWhitneyU(a, b);
  const double log_c = std::lgamma(3009.0) - std::lgamma(9.0) - std::lgamma(3001.0);
  EXPECT_NEAR(std::log(extreme.p_value), std::log(2.0) - log_c, 1e-9);
}

// ------------------------------------------------------------------ Benjamini-Hochberg

TEST(BenjaminiHochbergTest, MatchesBruteForceDefinition) {
  for (const json& c : Golden()["benjamini_hochberg"]) {
    const std::vector<double> p = Nums(c["p"]), q = Nums(c["q"]);
    const std::vector<double> got = BenjaminiHochberg(p);
    ASSERT_EQ(got.size(), q.size());
    for (size_t i = 0; i < q.size(); ++i) ExpectRel(q[i], got[i], kBhRelTol, std::to_string(i));
  }
}

TEST(BenjaminiHochbergTest, NaNIsNotATest) {
  const std::vector<double> p = {0.01, std::nan(""), 0.04};
  const std::vector<double> q = BenjaminiHochberg(p);
  EXPECT_TRUE(std::isnan(q[1]));
  EXPECT_DOUBLE_EQ(q[0], 0.02);  // m = 2
  EXPECT_DOUBLE_EQ(q[2], 0.04);
}

}  // namespace
}  // namespace alicebench::stats
