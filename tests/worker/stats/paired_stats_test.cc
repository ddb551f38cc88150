// worker/stats/paired.cc against scipy golden values (tests/golden/make_paired_golden.py writes
// tests/golden/paired_golden.json; rerun it with /usr/bin/python3 after changing a case).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "worker/stats/paired.h"
#include "worker/stats/stats.h"

namespace alicebench::stats {
namespace {

using nlohmann::json;

constexpr double kInf = std::numeric_limits<double>::infinity();

// Exact signed-rank distributions: scipy sums floating pmf terms, we sum exact integer counts
// and divide once; they agree to a few ulps of the sum (as in stats_test.cc).
constexpr double kExactPRelTol = 1e-13;
// Normal approximations: the same closed form, erfc vs scipy's ndtr after a variance summed in
// another order; 1e-12 relative covers it even in the far tail (as in stats_test.cc).
constexpr double kApproxPRelTol = 1e-12;
// Fisher: scipy sums boost's hypergeometric cdf / sf, we sum long double probability ratios
// walked from the mode; each side carries ~1e-15 relative rounding, accumulated over tables of
// up to 20000 trials: 1e-11 relative, far below any difference a test decision could see.
constexpr double kFisherPRelTol = 1e-11;
// The odds ratio is one division of the same two integer products on both sides.
constexpr double kOddsRatioRelTol = 1e-15;
// Phi^-1: one Halley step after Acklam's 1.15e-9 approximation leaves a few ulps (the step's
// own erfc and exp rounding), against scipy's ndtri (Cephes, also a few ulps).
constexpr double kNormalQuantileRelTol = 1e-14;
// Trials to reach: a ratio of two quantiles, squared: four times the quantile's tolerance, times
// the condition number of Phi^-1 at p (in the golden file), which near p = 1/2 turns the ulp by
// which p itself is rounded into a large relative change of z in any implementation.
constexpr double kTrialsRelTol = 4e-14;

json LoadGolden() {
  std::ifstream in(std::string(ALICEBENCH_SOURCE_DIR) + "/tests/golden/paired_golden.json");
  EXPECT_TRUE(in.good()) << "missing tests/golden/paired_golden.json";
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

// Relative to the expected value (p-values are compared relatively: 1e-12 and 2e-12 differ).
void ExpectRel(double expected, double actual, double rel_tol, const std::string& what) {
  if (std::isnan(expected)) {
    EXPECT_TRUE(std::isnan(actual)) << what << ": " << actual;
    return;
  }
  if (std::isinf(expected) || std::isinf(actual)) {
    EXPECT_EQ(expected, actual) << what;
    return;
  }
  EXPECT_NEAR(expected, actual, rel_tol * std::fabs(expected)) << what;
}

double PTol(const json& method) {
  return method.get<std::string>() == "exact" ? kExactPRelTol : kApproxPRelTol;
}

// ------------------------------------------------------------------ one-sided Wilcoxon

TEST(WilcoxonOneSidedTest, MatchesScipyBothWays) {
  int checked = 0;
  for (const json& c : Golden()["wilcoxon_one_sided"]) {
    const std::vector<double> d = Nums(c["d"]);
    const std::string note = c["note"].get<std::string>();
    for (const auto& [name, alt] :
         {std::pair{"less", Alternative::kLess}, std::pair{"greater", Alternative::kGreater}}) {
      const TestResult r = WilcoxonSignedRank(d, alt);
      const json& e = c[name];
      // R+ is a sum of (half-)integer ranks: exact.
      EXPECT_EQ(Num(e["statistic"]), r.statistic) << note << " " << name;
      ExpectRel(Num(e["p_value"]), r.p_value, PTol(c["method"]), note + " " + name);
      EXPECT_EQ(c["n"].get<int64_t>(), r.n) << note;
      ++checked;
    }
  }
  EXPECT_GE(checked, 30);
}

TEST(WilcoxonOneSidedTest, TwoSidedOverloadIsTheStatsHeaderTest) {
  for (const json& c : Golden()["wilcoxon_one_sided"]) {
    const std::vector<double> d = Nums(c["d"]);
    const TestResult a = WilcoxonSignedRank(d);
    const TestResult b = WilcoxonSignedRank(d, Alternative::kTwoSided);
    EXPECT_EQ(a.statistic, b.statistic);
    EXPECT_EQ(a.p_value, b.p_value);
    EXPECT_EQ(a.n, b.n);
  }
}

TEST(WilcoxonOneSidedTest, TheTwoTailsOfAnExactTestOverlapInOneAtom) {
  // P(R+ <= r) + P(R+ >= r) = 1 + P(R+ = r): for d = {1, 2, 3, 4, 5} (r = 15, the top) the
  // "greater" tail is 1/32 and "less" is 1.
  const std::vector<double> d = {1.0, 2.0, 3.0, 4.0, 5.0};
  EXPECT_EQ(WilcoxonSignedRank(d, Alternative::kGreater).p_value, 1.0 / 32.0);
  EXPECT_EQ(WilcoxonSignedRank(d, Alternative::kLess).p_value, 1.0);
}

TEST(WilcoxonOneSidedTest, NoEvidenceAndNoData) {
  const std::vector<double> zeros(12, 0.0);
  EXPECT_EQ(WilcoxonSignedRank(zeros, Alternative::kGreater).p_value, 1.0);
  EXPECT_TRUE(std::isnan(WilcoxonSignedRank({}, Alternative::kLess).p_value));
  const std::vector<double> nan = {1.0, std::nan("")};
  EXPECT_TRUE(std::isnan(WilcoxonSignedRank(nan, Alternative::kLess).p_value));
}

// ------------------------------------------------------------------ TOST

TEST(TostTest, MatchesScipyDefinition) {
  int checked = 0;
  for (const json& c : Golden()["tost"]) {
    const std::vector<double> d = Nums(c["d"]);
    const std::string note = c["note"].get<std::string>();
    const TostResult r = PairedTost(d, c["margin"].get<double>());
    ExpectRel(Num(c["lower_p"]), r.lower.p_value, PTol(c["lower_method"]), note + " lower");
    ExpectRel(Num(c["upper_p"]), r.upper.p_value, PTol(c["upper_method"]), note + " upper");
    EXPECT_EQ(std::max(r.lower.p_value, r.upper.p_value), r.p_value) << note;
    ++checked;
  }
  EXPECT_GE(checked, 8);
}

TEST(TostTest, RefusesAMarginThatIsNotPositive) {
  const std::vector<double> d = {0.1, -0.1, 0.05};
  EXPECT_TRUE(std::isnan(PairedTost(d, 0.0).p_value));
  EXPECT_TRUE(std::isnan(PairedTost(d, -1.0).p_value));
  EXPECT_TRUE(std::isnan(PairedTost(d, kInf).p_value));
  EXPECT_TRUE(std::isnan(PairedTost({}, 1.0).p_value));
}

// ------------------------------------------------------------------ Fisher

TEST(FisherExactTest, MatchesScipy) {
  int checked = 0;
  for (const json& c : Golden()["fisher_exact"]) {
    const json& t = c["table"];
    const std::string note = c["note"].get<std::string>();
    const TestResult r = FisherExact(t[0][0].get<int64_t>(), t[0][1].get<int64_t>(),
                                     t[1][0].get<int64_t>(), t[1][1].get<int64_t>());
    ExpectRel(Num(c["statistic"]), r.statistic, kOddsRatioRelTol, note + " odds ratio");
    ExpectRel(Num(c["p_value"]), r.p_value, kFisherPRelTol, note + " p");
    ++checked;
  }
  EXPECT_GE(checked, 20);
}

TEST(FisherExactTest, SymmetricInRowsAndColumns) {
  // The two-sided p of a table is that of its transpose and of its rows swapped.
  const TestResult a = FisherExact(3, 497, 12, 488);
  EXPECT_NEAR(a.p_value, FisherExact(12, 488, 3, 497).p_value, kFisherPRelTol * a.p_value);
  EXPECT_NEAR(a.p_value, FisherExact(3, 12, 497, 488).p_value, kFisherPRelTol * a.p_value);
  EXPECT_TRUE(std::isnan(FisherExact(-1, 2, 3, 4).p_value));
}

// ------------------------------------------------------------------ normal quantile, trials

TEST(NormalQuantileTest, MatchesScipyNormPpf) {
  for (const json& c : Golden()["normal_quantile"]) {
    const double p = c["p"].get<double>();
    ExpectRel(Num(c["x"]), NormalQuantile(p), kNormalQuantileRelTol, "p = " + std::to_string(p));
  }
  EXPECT_EQ(NormalQuantile(0.0), -kInf);
  EXPECT_EQ(NormalQuantile(1.0), kInf);
  EXPECT_TRUE(std::isnan(NormalQuantile(1.5)));
}

TEST(TrialsToReachTest, MatchesTheSqrtNScaling) {
  for (const json& c : Golden()["trials_to_reach"]) {
    const int64_t n = c["n"].get<int64_t>();
    const double p = c["p"].get<double>(), target = c["target"].get<double>();
    ExpectRel(Num(c["expected"]), TrialsToReach(n, p, target),
              kTrialsRelTol * c["condition"].get<double>(),
              "n = " + std::to_string(n) + ", p = " + std::to_string(p));
  }
}

}  // namespace
}  // namespace alicebench::stats
