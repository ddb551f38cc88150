// worker/stats/shift.cc against golden values from numpy/scipy and an independent python count
// of the Mann-Whitney distribution (tests/golden/make_shift_golden.py writes
// tests/golden/shift_golden.json; rerun it with /usr/bin/python3 after changing a case).
#include "worker/stats/shift.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "worker/common/field_error.h"

namespace alicebench::stats {
namespace {

using nlohmann::json;

constexpr double kEps = std::numeric_limits<double>::epsilon();

// The estimate is one pairwise difference or the mean of two, computed as numpy does
// ((x + y) / 2): equal up to the rounding of the compiler, two ulps.
constexpr double kShiftRelTol = 2 * kEps;
// Exact coverage: python divides exact integers once (correctly rounded), we divide __int128
// counts as long double: a few ulps of the total.
constexpr double kExactCoverageRelTol = 1e-13;
// Normal coverage: erfc against scipy's norm.sf (both ~1 ulp) after a variance and a quotient
// computed in a different order.
constexpr double kNormalCoverageRelTol = 1e-12;

const json& Golden() {
  static const json* g = [] {
    std::ifstream in(std::string(ALICEBENCH_SOURCE_DIR) + "/tests/golden/shift_golden.json");
    EXPECT_TRUE(in.good()) << "missing tests/golden/shift_golden.json";
    return new json(json::parse(in));
  }();
  return *g;
}

std::vector<double> Nums(const json& a) { return a.get<std::vector<double>>(); }

void ExpectRel(double expected, double actual, double rel_tol, const std::string& what) {
  EXPECT_NEAR(expected, actual, rel_tol * std::max(1.0, std::fabs(expected))) << what;
}

TEST(HodgesLehmannTest, MatchesPythonReferenceInBothRegimes) {
  int exact = 0, normal = 0;
  for (const json& c : Golden()["shift"]) {
    const std::string name = c["name"].get<std::string>();
    const std::vector<double> a = Nums(c["a"]), b = Nums(c["b"]);
    const absl::StatusOr<ShiftEstimate> r = HodgesLehmannShift(a, b, c["level"].get<double>());
    ASSERT_TRUE(r.ok()) << name << ": " << r.status();
    ExpectRel(c["shift"].get<double>(), r->shift, kShiftRelTol, name + " shift");
    EXPECT_EQ(c["exact"].get<bool>(), r->exact) << name;
    EXPECT_EQ(c["lo_rank"].get<int64_t>(), r->lo_rank) << name;
    EXPECT_EQ(c["hi_rank"].get<int64_t>(), r->hi_rank) << name;
    // The bounds are pairwise differences b_j - a_i, the same subtraction on both sides.
    EXPECT_EQ(c["lo"].get<double>(), r->lo) << name;
    EXPECT_EQ(c["hi"].get<double>(), r->hi) << name;
    ExpectRel(c["coverage"].get<double>(), r->level,
              r->exact ? kExactCoverageRelTol : kNormalCoverageRelTol, name + " coverage");
    (r->exact ? exact : normal)++;
  }
  // The golden file covers both regimes, ties included (which force the normal one).
  EXPECT_GE(exact, 5);
  EXPECT_GE(normal, 5);
}

TEST(HodgesLehmannTest, CoverageReachesTheLevelWhereTheSamplesAllowIt) {
  for (const json& c : Golden()["shift"]) {
    const absl::StatusOr<ShiftEstimate> r =
        HodgesLehmannShift(Nums(c["a"]), Nums(c["b"]), c["level"].get<double>());
    ASSERT_TRUE(r.ok());
    if (r->exact && r->lo_rank > 1) {
      EXPECT_GE(r->level, c["level"].get<double>()) << c["name"];
    }
    EXPECT_LE(r->lo, r->shift) << c["name"];
    EXPECT_LE(r->shift, r->hi) << c["name"];
  }
}

TEST(HodgesLehmannTest, ShiftMovesWithTheSecondSample) {
  const std::vector<double> a = {0.3, 1.7, 2.2, 0.9, 1.1, 3.0};
  std::vector<double> b = {1.4, 2.9, 0.2, 2.5, 1.8};
  const ShiftEstimate base = *HodgesLehmannShift(a, b, 0.95);
  for (double& v : b) v += 10.0;  // exactly representable shifts of these values
  const ShiftEstimate moved = *HodgesLehmannShift(a, b, 0.95);
  EXPECT_NEAR(base.shift + 10.0, moved.shift, 1e-12);
  EXPECT_EQ(base.lo_rank, moved.lo_rank);
  // And swapping the samples negates everything.
  const ShiftEstimate swapped = *HodgesLehmannShift(b, a, 0.95);
  EXPECT_EQ(-moved.shift, swapped.shift);
  EXPECT_EQ(-moved.hi, swapped.lo);
  EXPECT_EQ(-moved.lo, swapped.hi);
}

// Standard normal draws from the standard's mt19937_64 by Box-Muller (the engine's output is
// fixed by the standard, std::normal_distribution is not).
class Normals {
 public:
  explicit Normals(uint64_t seed) : g_(seed) {}
  double Next() {
    const double u1 = (static_cast<double>(g_() >> 11) + 0.5) * 0x1.0p-53;
    const double u2 = static_cast<double>(g_() >> 11) * 0x1.0p-53;
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2);
  }

 private:
  std::mt19937_64 g_;
};

// The interval means what it says, independent of any reference: samples of N(0, 1) and
// N(0.7, 1), the true shift 0.7, kCoverageReps times. The frequency of covering 0.7 must match
// the coverage the function reports within 4 binomial standard errors (a correct interval
// misses that with probability ~6e-5 for a fresh seed; the seed is fixed), and the reported
// coverage must reach the level asked for (in both regimes k is chosen so that it does).
constexpr int kCoverageReps = 4000;

TEST(HodgesLehmannTest, SimulatedCoverageMatchesTheReportedOne) {
  for (const auto& [m, n] : {std::pair<int, int>{5, 7}, {12, 12}, {3, 30}}) {
    Normals rng(static_cast<uint64_t>(100 * m + n));
    int covered = 0;
    double reported = 0.0;
    bool exact = false;
    for (int rep = 0; rep < kCoverageReps; ++rep) {
      std::vector<double> a(m), b(n);
      for (double& v : a) v = rng.Next();
      for (double& v : b) v = 0.7 + rng.Next();
      const ShiftEstimate r = *HodgesLehmannShift(a, b, 0.95);
      if (r.lo <= 0.7 && 0.7 <= r.hi) ++covered;
      reported = r.level;  // a function of (m, n, level) alone without ties
      exact = r.exact;
    }
    const double freq = static_cast<double>(covered) / kCoverageReps;
    const double se = std::sqrt(reported * (1.0 - reported) / kCoverageReps);
    EXPECT_NEAR(reported, freq, 4.0 * se) << m << " x " << n << (exact ? " exact" : " normal");
    EXPECT_GE(reported, 0.95 - kNormalCoverageRelTol) << m << " x " << n;
    EXPECT_EQ(m <= 8 || n <= 8, exact) << m << " x " << n;
  }
}

std::string FieldOf(const absl::Status& s) {
  const std::optional<FieldErrorInfo> f = GetFieldError(s);
  return f ? f->path : "<no field>";
}

TEST(HodgesLehmannTest, BadInputIsAnErrorNamingTheField) {
  const std::vector<double> ok = {1.0, 2.0};
  const std::vector<double> empty;
  const std::vector<double> nan = {1.0, std::nan(""), 2.0};
  const std::vector<double> inf = {std::numeric_limits<double>::infinity()};
  EXPECT_EQ("a", FieldOf(HodgesLehmannShift(empty, ok, 0.95).status()));
  EXPECT_EQ("b", FieldOf(HodgesLehmannShift(ok, empty, 0.95).status()));
  EXPECT_EQ("a[1]", FieldOf(HodgesLehmannShift(nan, ok, 0.95).status()));
  EXPECT_EQ("b[0]", FieldOf(HodgesLehmannShift(ok, inf, 0.95).status()));
  EXPECT_EQ("level", FieldOf(HodgesLehmannShift(ok, ok, 1.0).status()));
  EXPECT_EQ("level", FieldOf(HodgesLehmannShift(ok, ok, 0.0).status()));
  EXPECT_EQ("level", FieldOf(HodgesLehmannShift(ok, ok, std::nan("")).status()));
  const std::vector<double> big(2001, 1.0), big2(2000, 1.0);
  EXPECT_GT(2001 * 2000, kMaxShiftPairs);
  const absl::Status s = HodgesLehmannShift(big, big2, 0.95).status();
  EXPECT_EQ(absl::StatusCode::kInvalidArgument, s.code());
  EXPECT_NE(std::string::npos, s.message().find("limit")) << s;
}

}  // namespace
}  // namespace alicebench::stats
