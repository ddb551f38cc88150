// worker/regress/speed.cc: the speed tier of a cell, on block times built so the answer is known
// (a slowdown of the algorithm, a slower machine, noise alone, a speed-up), and end to end
// against scipy (tests/golden/make_shift_golden.py, "speed").
#include "worker/regress/speed.h"

#include <gtest/gtest.h>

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

// Logs of the same ratios by glibc here and numpy there (each within an ulp or so), then
// differences of them: a few ulps of the logs (about 1 here), not of the (smaller) shift.
constexpr double kLogAbsTol = 8 * std::numeric_limits<double>::epsilon();
// p-values: the exact distribution or the normal approximation as in stats_test.
constexpr double kPRelTol = 1e-12;

// One run's blocks. Each block runs on a machine whose speed that block drifts by `load` (shared
// by both arms: a neighbour's load, frequency scaling), times a small per-arm jitter.
struct RunBlocks {
  std::vector<double> alg, ref;
  BlockTimes times() const { return {alg, ref}; }
};

class Jitter {
 public:
  explicit Jitter(uint64_t seed) : g_(seed) {}
  // exp(sigma Z), Z standard normal by Box-Muller from mt19937_64 (fixed by the standard).
  double LogNormal(double sigma) {
    const double u1 = (static_cast<double>(g_() >> 11) + 0.5) * 0x1.0p-53;
    const double u2 = static_cast<double>(g_() >> 11) * 0x1.0p-53;
    return std::exp(sigma * std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * M_PI * u2));
  }

 private:
  std::mt19937_64 g_;
};

// Block load varies by 30% (a shared CI machine), each arm by 3% more; the algorithm takes 2.5x
// the reference. `alg_factor` and `machine_factor` scale the algorithm, and both arms.
RunBlocks MakeRun(uint64_t seed, int blocks, double alg_factor, double machine_factor) {
  Jitter j(seed);
  RunBlocks r;
  for (int b = 0; b < blocks; ++b) {
    const double load = machine_factor * j.LogNormal(0.3);
    r.ref.push_back(2.0 * load * j.LogNormal(0.03));
    r.alg.push_back(5.0 * alg_factor * load * j.LogNormal(0.03));
  }
  return r;
}

constexpr int kBlocks = 16;

TEST(SpeedTest, InjectedSlowdownOfTheAlgorithmIsSlower) {
  const RunBlocks base = MakeRun(1, kBlocks, 1.0, 1.0);
  const RunBlocks cand = MakeRun(2, kBlocks, 1.5, 1.0);
  const SpeedComparison r = *CompareSpeed(base.times(), cand.times());
  EXPECT_EQ(SpeedVerdict::kSlower, r.verdict) << r.reason;
  EXPECT_LT(r.p_value, kDefaultSpeedAlpha);
  EXPECT_LT(r.factor_lo, 1.5) << r.reason;  // the interval holds the injected factor
  EXPECT_GT(r.factor_hi, 1.5) << r.reason;
  EXPECT_GT(r.factor_lo, 1.0 + kDefaultSpeedThreshold);
  EXPECT_EQ(0u, r.reason.find("SLOWER: ")) << r.reason;
  EXPECT_EQ(kBlocks, r.baseline_blocks);
  EXPECT_EQ(kBlocks, r.candidate_blocks);
}

TEST(SpeedTest, SlowerMachineCancels) {
  // The whole candidate machine twice as slow: raw times double, the ratios do not.
  const RunBlocks base = MakeRun(3, kBlocks, 1.0, 1.0);
  const RunBlocks cand = MakeRun(4, kBlocks, 1.0, 2.0);
  const SpeedComparison r = *CompareSpeed(base.times(), cand.times());
  EXPECT_EQ(SpeedVerdict::kSame, r.verdict) << r.reason;
  EXPECT_LT(r.factor_lo, 1.0) << r.reason;
  EXPECT_GT(r.factor_hi, 1.0) << r.reason;
}

TEST(SpeedTest, NoiseAloneIsSame) {
  for (uint64_t seed = 10; seed < 30; seed += 2) {
    const RunBlocks base = MakeRun(seed, kBlocks, 1.0, 1.0);
    const RunBlocks cand = MakeRun(seed + 1, kBlocks, 1.0, 1.0);
    const SpeedComparison r = *CompareSpeed(base.times(), cand.times());
    EXPECT_EQ(SpeedVerdict::kSame, r.verdict) << r.reason;
  }
}

TEST(SpeedTest, InjectedSpeedUpIsFaster) {
  const RunBlocks base = MakeRun(5, kBlocks, 1.0, 1.0);
  const RunBlocks cand = MakeRun(6, kBlocks, 0.6, 1.0);
  const SpeedComparison r = *CompareSpeed(base.times(), cand.times());
  EXPECT_EQ(SpeedVerdict::kFaster, r.verdict) << r.reason;
  EXPECT_LT(r.factor_lo, 0.6) << r.reason;
  EXPECT_GT(r.factor_hi, 0.6) << r.reason;
}

TEST(SpeedTest, ASmallSignificantChangeBelowTheThresholdIsSame) {
  // 4% slower with little jitter: significant, but inside the 10% threshold.
  RunBlocks base, cand;
  for (int b = 0; b < 30; ++b) {
    const double wobble = 1.0 + 0.001 * b;  // distinct ratios, no ties
    base.ref.push_back(1.0);
    base.alg.push_back(2.0 * wobble);
    cand.ref.push_back(1.0);
    cand.alg.push_back(2.0 * 1.04 * wobble);
  }
  const SpeedComparison r = *CompareSpeed(base.times(), cand.times());
  EXPECT_LT(r.p_value, kDefaultSpeedAlpha);
  EXPECT_EQ(SpeedVerdict::kSame, r.verdict) << r.reason;
  EXPECT_NE(std::string::npos, r.reason.find("significant, but")) << r.reason;
  // A cell with a 2% threshold calls it.
  SpeedOptions tight;
  tight.threshold = 0.02;
  EXPECT_EQ(SpeedVerdict::kSlower, CompareSpeed(base.times(), cand.times(), tight)->verdict);
}

TEST(SpeedTest, TooFewBlocksSaySo) {
  // Two blocks against two: the exact Mann-Whitney p is at least 1/3, whatever the times.
  const RunBlocks base = MakeRun(7, 2, 1.0, 1.0);
  const RunBlocks cand = MakeRun(8, 2, 3.0, 1.0);
  const SpeedComparison r = *CompareSpeed(base.times(), cand.times());
  EXPECT_EQ(SpeedVerdict::kSame, r.verdict);
  EXPECT_NE(std::string::npos, r.reason.find("too few blocks")) << r.reason;
}

TEST(SpeedTest, MatchesScipyEndToEnd) {
  std::ifstream in(std::string(ALICEBENCH_SOURCE_DIR) + "/tests/golden/shift_golden.json");
  ASSERT_TRUE(in.good());
  const json g = json::parse(in);
  int checked = 0;
  for (const json& c : g["speed"]) {
    const std::string name = c["name"].get<std::string>();
    const std::vector<double> ba = c["baseline_alg"], br = c["baseline_ref"],
                              ca = c["candidate_alg"], cr = c["candidate_ref"];
    SpeedOptions o;
    o.threshold = c["threshold"].get<double>();
    o.alpha = c["alpha"].get<double>();
    const absl::StatusOr<SpeedComparison> r = CompareSpeed({ba, br}, {ca, cr}, o);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(c["verdict"].get<std::string>(), SpeedVerdictName(r->verdict)) << name;
    const double p = c["p_value"].get<double>();
    EXPECT_NEAR(p, r->p_value, kPRelTol * p) << name;
    for (const auto& [key, v] : {std::pair<const char*, double>{"log_shift", r->log_shift},
                                 {"log_lo", r->log_lo},
                                 {"log_hi", r->log_hi}}) {
      const double e = c[key].get<double>();
      EXPECT_NEAR(e, v, kLogAbsTol) << name << " " << key;
    }
    ++checked;
  }
  EXPECT_EQ(4, checked);
}

std::string FieldOf(const absl::StatusOr<SpeedComparison>& r) {
  const std::optional<FieldErrorInfo> f = GetFieldError(r.status());
  return f ? f->path : "<no field>";
}

TEST(SpeedTest, BadTimesAreErrorsNamingTheBlock) {
  const RunBlocks good = MakeRun(9, 5, 1.0, 1.0);
  RunBlocks bad = good;
  bad.alg[3] = 0.0;
  EXPECT_EQ("candidate.algorithm_cpu_s[3]", FieldOf(CompareSpeed(good.times(), bad.times())));
  const absl::Status s = CompareSpeed(good.times(), bad.times()).status();
  EXPECT_NE(std::string::npos, s.message().find("block 3")) << s;
  bad = good;
  bad.ref[1] = -2.0;
  EXPECT_EQ("baseline.reference_cpu_s[1]", FieldOf(CompareSpeed(bad.times(), good.times())));
  bad = good;
  bad.ref[0] = std::nan("");
  EXPECT_EQ("baseline.reference_cpu_s[0]", FieldOf(CompareSpeed(bad.times(), good.times())));
  bad = good;
  bad.alg[4] = std::numeric_limits<double>::infinity();
  EXPECT_EQ("candidate.algorithm_cpu_s[4]", FieldOf(CompareSpeed(good.times(), bad.times())));
  bad = good;
  bad.ref.pop_back();
  EXPECT_EQ("candidate.reference_cpu_s", FieldOf(CompareSpeed(good.times(), bad.times())));
  const RunBlocks empty;
  EXPECT_EQ("baseline.algorithm_cpu_s", FieldOf(CompareSpeed(empty.times(), good.times())));
  SpeedOptions o;
  o.threshold = 0.0;
  EXPECT_EQ("threshold", FieldOf(CompareSpeed(good.times(), good.times(), o)));
  o = {};
  o.alpha = 1.0;
  EXPECT_EQ("alpha", FieldOf(CompareSpeed(good.times(), good.times(), o)));
}

TEST(SpeedTest, VerdictNames) {
  EXPECT_EQ("SAME", SpeedVerdictName(SpeedVerdict::kSame));
  EXPECT_EQ("FASTER", SpeedVerdictName(SpeedVerdict::kFaster));
  EXPECT_EQ("SLOWER", SpeedVerdictName(SpeedVerdict::kSlower));
}

}  // namespace
}  // namespace alicebench::regress
