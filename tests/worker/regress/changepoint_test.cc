// worker/regress/changepoint.cc: the optimal L1 step fit against a brute-force python reference
// (every partition enumerated; tests/golden/make_shift_golden.py), and on series built so the
// answer is known.
#include "worker/regress/changepoint.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <vector>

#include "worker/common/field_error.h"

namespace alicebench::regress {
namespace {

using nlohmann::json;

// The objective is a sum of |x - median| over at most a dozen values of size ~1, summed by
// running heap sums here and by numpy there: both round a few times, 1e-12 absolute is ~1e4 ulps.
constexpr double kObjectiveAbsTol = 1e-12;
// Two partitions whose objectives are closer than this are a tie for the test: the partition
// itself is compared only where the brute-force optimum is unique by more.
constexpr double kUniqueGap = 1e-9;
// The noise estimate is a median times a constant, as scipy's median_abs_deviation: a few ulps.
constexpr double kNoiseRelTol = 8 * std::numeric_limits<double>::epsilon();

const json& Golden() {
  static const json* g = [] {
    std::ifstream in(std::string(ALICEBENCH_SOURCE_DIR) + "/tests/golden/shift_golden.json");
    EXPECT_TRUE(in.good()) << "missing tests/golden/shift_golden.json";
    return new json(json::parse(in));
  }();
  return *g;
}

// Standard normal draws from the standard's mt19937_64 by Box-Muller (the engine's output is
// fixed by the standard, std::normal_distribution is not): the same series on every library.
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

TEST(ChangePointTest, MatchesEveryPartitionEnumerated) {
  int compared_partitions = 0;
  for (const json& c : Golden()["changepoint"]) {
    const std::vector<double> x = c["series"].get<std::vector<double>>();
    ChangePointOptions o;
    o.penalty = c["penalty"].get<double>();
    o.min_segment = c["min_segment"].get<int64_t>();
    const absl::StatusOr<ChangePoints> r = DetectChangePoints(x, o);
    ASSERT_TRUE(r.ok()) << r.status();
    const std::string what = c.dump();
    EXPECT_NEAR(c["objective"].get<double>(), r->objective, kObjectiveAbsTol) << what;
    if (c["gap"].get<double>() > kUniqueGap) {
      EXPECT_EQ(c["changes"].get<std::vector<int64_t>>(), r->changes) << what;
      ++compared_partitions;
    }
    for (const Segment& s : r->segments)
      EXPECT_GE(s.end - s.begin, std::min<int64_t>(o.min_segment, static_cast<int64_t>(x.size())));
  }
  EXPECT_GE(compared_partitions, 20);
}

TEST(ChangePointTest, MatchesTheDirectDynamicProgrammeOnALongerSeries) {
  const json& c = Golden()["changepoint_long"];
  const std::vector<double> x = c["series"].get<std::vector<double>>();
  ChangePointOptions o;
  o.penalty = c["penalty"].get<double>();
  o.min_segment = c["min_segment"].get<int64_t>();
  const ChangePoints r = *DetectChangePoints(x, o);
  EXPECT_EQ(c["changes"].get<std::vector<int64_t>>(), r.changes);
  EXPECT_NEAR(c["objective"].get<double>(), r.objective, 1e3 * kObjectiveAbsTol);  // 60 values
  EXPECT_NEAR(c["noise"].get<double>(), r.noise, kNoiseRelTol * c["noise"].get<double>());
}

TEST(ChangePointTest, NoiseMatchesScipyMadOfSuccessiveDifferences) {
  for (const json& c : Golden()["noise"]) {
    const std::vector<double> x = c["series"].get<std::vector<double>>();
    const double expected = c["noise"].get<double>();
    EXPECT_NEAR(expected, NoiseFromSuccessiveDifferences(x), kNoiseRelTol * expected) << c.dump();
  }
}

// Tolerance on a recovered level: the median of >= 30 values of noise 0.1 has a standard error
// of about 1.25 * 0.1 / sqrt(30) = 0.023; 0.1 is over four of them.
constexpr double kLevelTol = 0.1;

TEST(ChangePointTest, OneStepIsFoundWhereItIs) {
  Normals rng(11);
  std::vector<double> x(80);
  for (size_t i = 0; i < x.size(); ++i) x[i] = (i >= 37 ? 1.0 : 0.0) + 0.1 * rng.Next();
  const ChangePoints r = *DetectChangePoints(x);
  ASSERT_EQ(std::vector<int64_t>{37}, r.changes);
  ASSERT_EQ(2u, r.segments.size());
  EXPECT_NEAR(0.0, r.segments[0].level, kLevelTol);
  EXPECT_NEAR(1.0, r.segments[1].level, kLevelTol);
  EXPECT_EQ(0, r.segments[0].begin);
  EXPECT_EQ(37, r.segments[0].end);
  EXPECT_EQ(80, r.segments[1].end);
  // The default penalty is the documented one.
  EXPECT_DOUBLE_EQ(kDefaultPenaltyPerNoise * r.noise * std::log(80.0), r.penalty);
}

TEST(ChangePointTest, TwoStepsAreBothFound) {
  Normals rng(12);
  std::vector<double> x(100);
  for (size_t i = 0; i < x.size(); ++i) {
    const double level = i < 30 ? 0.0 : i < 70 ? 1.0 : 0.4;
    x[i] = level + 0.1 * rng.Next();
  }
  const ChangePoints r = *DetectChangePoints(x);
  ASSERT_EQ((std::vector<int64_t>{30, 70}), r.changes);
  EXPECT_NEAR(0.0, r.segments[0].level, kLevelTol);
  EXPECT_NEAR(1.0, r.segments[1].level, kLevelTol);
  EXPECT_NEAR(0.4, r.segments[2].level, kLevelTol);
}

TEST(ChangePointTest, FlatNoiseFindsNoChange) {
  // 200 flat series of 100 Gaussian values and 200 of Laplace (heavy-tailed) values: the default
  // penalty splits none of them (changepoint.h states the calibration).
  Normals rng(13);
  std::mt19937_64 g(14);
  int false_alarms = 0;
  for (int s = 0; s < 400; ++s) {
    std::vector<double> x(100);
    for (double& v : x) {
      if (s % 2 == 0) {
        v = 5.0 + 0.2 * rng.Next();
      } else {
        const double u = (static_cast<double>(g() >> 11) + 0.5) * 0x1.0p-53;  // (0, 1)
        v = 5.0 + 0.2 * (u < 0.5 ? std::log(2.0 * u) : -std::log(2.0 * (1.0 - u)));
      }
    }
    if (!DetectChangePoints(x)->changes.empty()) ++false_alarms;
  }
  EXPECT_EQ(0, false_alarms);
}

TEST(ChangePointTest, SingleOutliersAreNotLevelChanges) {
  // Isolated slow runs, 40 noise widths off: a segment of 3 needs two of its values to move its
  // median, so none of them is a level.
  Normals rng(15);
  std::vector<double> x(60);
  for (double& v : x) v = 1.0 + 0.05 * rng.Next();
  for (int i : {10, 20, 35, 50}) x[i] = 3.0;
  EXPECT_TRUE(DetectChangePoints(x)->changes.empty());
  // Two in a row do make a segment of 3 with a neighbour (the closer one), as the minimum
  // length says.
  x[36] = 3.0;
  const ChangePoints r = *DetectChangePoints(x);
  ASSERT_EQ(3u, r.segments.size());
  EXPECT_EQ(3, r.segments[1].end - r.segments[1].begin);
  EXPECT_LE(r.segments[1].begin, 35);
  EXPECT_GE(r.segments[1].end, 37);
  EXPECT_EQ(3.0, r.segments[1].level);
}

TEST(ChangePointTest, ConstantAndShortSeriesAreOneSegment) {
  const std::vector<double> flat(10, 2.0);
  ChangePointOptions zero_penalty;
  zero_penalty.penalty = 0.0;
  zero_penalty.min_segment = 1;
  // Every partition of a constant series costs 0: the tie rule keeps one segment.
  const ChangePoints r = *DetectChangePoints(flat, zero_penalty);
  EXPECT_TRUE(r.changes.empty());
  EXPECT_EQ(0.0, r.noise);
  EXPECT_EQ(2.0, r.segments.at(0).level);
  // Fewer than 2 min_segment values cannot split, however large the step.
  const std::vector<double> short_step = {0.0, 0.0, 0.0, 9.0, 9.0};
  const ChangePoints s = *DetectChangePoints(short_step);
  EXPECT_TRUE(s.changes.empty());
  ASSERT_EQ(1u, s.segments.size());
  EXPECT_EQ(5, s.segments[0].end);
  const std::vector<double> one = {4.0};
  EXPECT_EQ(4.0, DetectChangePoints(one)->segments.at(0).level);
}

std::string FieldOf(const absl::Status& s) {
  const std::optional<FieldErrorInfo> f = GetFieldError(s);
  return f ? f->path : "<no field>";
}

TEST(ChangePointTest, BadInputIsAnErrorNamingTheField) {
  EXPECT_EQ("series", FieldOf(DetectChangePoints({}).status()));
  const std::vector<double> too_long(static_cast<size_t>(kMaxChangePointSeries) + 1, 1.0);
  const absl::Status s = DetectChangePoints(too_long).status();
  EXPECT_EQ("series", FieldOf(s));
  EXPECT_NE(std::string::npos, s.message().find("limit")) << s;
  const std::vector<double> at_limit(static_cast<size_t>(kMaxChangePointSeries), 1.0);
  EXPECT_TRUE(DetectChangePoints(at_limit).ok());
  const std::vector<double> bad = {1.0, 2.0, 3.0, 4.0, std::nan("")};
  EXPECT_EQ("series[4]", FieldOf(DetectChangePoints(bad).status()));
  const std::vector<double> ok = {1.0, 2.0, 3.0};
  ChangePointOptions o;
  o.penalty = -1.0;
  EXPECT_EQ("penalty", FieldOf(DetectChangePoints(ok, o).status()));
  o.penalty = std::numeric_limits<double>::infinity();
  EXPECT_EQ("penalty", FieldOf(DetectChangePoints(ok, o).status()));
  o.penalty.reset();
  o.min_segment = 0;
  EXPECT_EQ("min_segment", FieldOf(DetectChangePoints(ok, o).status()));
}

}  // namespace
}  // namespace alicebench::regress
