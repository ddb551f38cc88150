// worker/regress/verdict.cc: the exact tier, the localisation of the first difference, and the
// statistical tier on candidates built so that the answer is known; Benjamini-Hochberg across
// cells, the reference-arm rules and the refusals. The statistics themselves are checked
// against scipy in tests/worker/stats/paired_stats_test.cc.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "tests/server/trial_testing.h"
#include "worker/common/field_error.h"
#include "worker/regress/verdict.h"
#include "worker/stats/paired.h"
#include "worker/stats/stats.h"

namespace alicebench::regress {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

constexpr int kCheckpoints = 5;  // the spec's grid {1, 2, 5, 10, 20}
constexpr int64_t kLastStep = 20;
constexpr size_t kLast = 4;  // its index
constexpr uint64_t kSeed = 7;
constexpr int kResamples = 400;
// x = (b + s) - b differs from s by the rounding of b + s: half an ulp of b (~175) relative
// to s (~50): far below this.
constexpr double kDifferenceRelTol = 1e-12;

v1::Matrix Mat2(std::initializer_list<double> row_major, uint32_t rows, uint32_t cols) {
  v1::Matrix m;
  m.set_rows(rows);
  m.set_cols(cols);
  for (double v : row_major) m.add_data(v);
  return m;
}

// A 2-state system with the grid {1, 2, 5, 10, 20} and two arms, "alice" (index 0) and the
// reference "optimal" (index 1); the trials are built by hand, the spec only gives the grid
// and the algorithm slots.
std::shared_ptr<const Experiment> MakeExperiment(std::initializer_list<int64_t> grid = {1, 2, 5, 10,
                                                                                        20}) {
  v1::ExperimentSpec s;
  s.set_name("regress_verdict_test");
  *s.mutable_system()->mutable_a() = Mat2({1.01, 0.1, 0.0, 0.95}, 2, 2);
  *s.mutable_system()->mutable_b() = Mat2({0.0, 1.0}, 2, 1);
  s.mutable_disturbance()->set_kind(v1::Disturbance::GAUSSIAN);
  s.mutable_disturbance()->add_sigma(1.0);
  s.mutable_disturbance()->add_sigma(0.5);
  s.mutable_cost()->set_convention(v1::Cost::DEAN);
  s.mutable_cost()->set_eta(2.0);
  s.mutable_cost()->set_beta(1.0);
  s.set_horizon(20);
  s.set_trials(1000);
  s.set_seed(17);
  for (int64_t k : grid) s.mutable_checkpoints()->add_steps(k);
  for (const char* label : {"alice", "optimal"}) {
    v1::AlgorithmSpec* a = s.add_algorithms();
    a->set_label(label);
    a->mutable_optimal();
  }
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(s);
  EXPECT_TRUE(e.ok()) << e.status();
  return e.ok() ? *e : nullptr;
}

const Experiment& E() {
  static const std::shared_ptr<const Experiment>* e =
      new std::shared_ptr<const Experiment>(MakeExperiment());
  return **e;
}

std::vector<TrialResult> Trials(int algorithm, int64_t n, uint64_t salt = 0) {
  std::vector<TrialResult> out;
  for (int64_t i = 0; i < n; ++i)
    out.push_back(testing::MakeTrial(algorithm, i, kCheckpoints, salt));
  return out;
}

Side SideOf(const std::vector<TrialResult>& trials, int algorithm = 0,
            const Experiment* e = nullptr) {
  Side s{e != nullptr ? e : &E(), algorithm, {}};
  for (const TrialResult& r : trials) s.trials.push_back(&r);
  return s;
}

absl::StatusOr<CellComparison> Compare(const std::vector<TrialResult>& baseline,
                                       const std::vector<TrialResult>& candidate,
                                       Metric metric = Metric::kCumCost, int64_t step = kLastStep,
                                       CellThresholds t = {}) {
  return CompareCell(SideOf(baseline), SideOf(candidate), metric, step, t, kSeed, kResamples);
}

CellComparison MustCompare(const std::vector<TrialResult>& baseline,
                           const std::vector<TrialResult>& candidate,
                           Metric metric = Metric::kCumCost, int64_t step = kLastStep,
                           CellThresholds t = {}) {
  absl::StatusOr<CellComparison> c = Compare(baseline, candidate, metric, step, t);
  EXPECT_TRUE(c.ok()) << c.status();
  return c.ok() ? *c : CellComparison{};
}

double MedianAt(const std::vector<TrialResult>& trials, size_t column) {
  std::vector<double> v;
  for (const TrialResult& r : trials) v.push_back(r.cum_cost[column]);
  std::sort(v.begin(), v.end());
  return stats::QuantileSorted(v, 0.5);
}

void Redigest(std::vector<TrialResult>* trials) {
  for (TrialResult& r : *trials) r.digest = ComputeDigest(r);
}

// P(every one of n signed ranks is on one side) = 2^-n; two-sided twice that.
double AllOneSideP(int n) { return std::ldexp(1.0, -n); }

// ------------------------------------------------------------------ tier 1 and localisation

TEST(VerdictTest, SameResultsTwiceAreSameWithTheCount) {
  const std::vector<TrialResult> a = Trials(0, 40), b = Trials(0, 40);
  const CellComparison c = MustCompare(a, b);
  EXPECT_EQ(c.verdict, Verdict::kSame);
  EXPECT_EQ(c.common_trials, 40);
  EXPECT_EQ(c.identical_trials, 40);
  EXPECT_TRUE(c.changed_trials.empty());
  EXPECT_FALSE(c.first_difference.has_value());
  EXPECT_EQ(c.only_baseline + c.only_candidate, 0);
  EXPECT_EQ(c.trials_to_resolve, 0);
  EXPECT_THAT(c.reason, HasSubstr("bit-identical: all 40 trials"));
  EXPECT_STREQ(VerdictName(c.verdict), "SAME");
  // All differences zero: the CI is [0, 0], as the bootstrap itself would give.
  const stats::Interval zero =
      stats::BootstrapMedianCi(std::vector<double>(40, 0.0), 0.95, kResamples, kSeed);
  EXPECT_EQ(c.ci_lo, zero.lo);
  EXPECT_EQ(c.ci_hi, zero.hi);
  EXPECT_EQ(c.ci_lo, 0.0);
}

TEST(VerdictTest, OneSeriesChangedAtOneCheckpointIsLocalised) {
  const std::vector<TrialResult> a = Trials(0, 40);
  std::vector<TrialResult> b = a;
  b[17].x_norm2[2] = std::nextafter(b[17].x_norm2[2], 10.0);  // one ulp at step 5
  Redigest(&b);
  const CellComparison c = MustCompare(a, b);
  EXPECT_THAT(c.changed_trials, ElementsAre(17));
  EXPECT_EQ(c.identical_trials, 39);
  ASSERT_TRUE(c.first_difference.has_value());
  EXPECT_EQ(c.first_difference->trial, 17);
  EXPECT_EQ(c.first_difference->step, 5);
  EXPECT_EQ(c.first_difference->series, "x_norm2");
  // The metric (cum_cost) did not move: d = 0 everywhere, and 40 pairs inside the margin on
  // both sides give TOST p = 2^-40 exactly: changed bits, no practical change.
  EXPECT_EQ(c.median_difference, 0.0);
  EXPECT_EQ(c.wilcoxon_p, 1.0);
  EXPECT_EQ(c.tost_p, AllOneSideP(40));
  EXPECT_EQ(c.verdict, Verdict::kEquivalent);
  EXPECT_THAT(c.reason,
              HasSubstr("1 of 40 common trials changed (first: trial 17, step 5, x_norm2)"));
}

TEST(VerdictTest, TheSmallestChangedTrialAndItsFirstStepAndSeriesAreNamed) {
  const std::vector<TrialResult> a = Trials(0, 40);
  std::vector<TrialResult> b = a;
  b[30].cum_cost[0] += 1.0;      // step 1, a later trial
  b[9].counters[3].fallbacks++;  // step 10
  b[9].u_norm2[4] *= 2.0;        // step 20: after the counters' step
  Redigest(&b);
  const CellComparison c = MustCompare(a, b);
  EXPECT_THAT(c.changed_trials, ElementsAre(9, 30));
  ASSERT_TRUE(c.first_difference.has_value());
  EXPECT_EQ(c.first_difference->trial, 9);
  EXPECT_EQ(c.first_difference->step, 10);
  EXPECT_EQ(c.first_difference->series, "counters");
}

TEST(VerdictTest, AnOutcomeChangeWithEqualSeriesIsNamedOutcome) {
  const std::vector<TrialResult> a = Trials(0, 10);
  std::vector<TrialResult> b = a;
  b[4].outcome = Outcome::kAlgorithmFailed;
  b[4].failure_step = 21;  // after the horizon's last checkpoint: no value becomes +inf
  Redigest(&b);
  const CellComparison c = MustCompare(a, b);
  ASSERT_TRUE(c.first_difference.has_value());
  EXPECT_EQ(c.first_difference->trial, 4);
  EXPECT_EQ(c.first_difference->step, 21);
  EXPECT_EQ(c.first_difference->series, "outcome");
  EXPECT_EQ(c.candidate_algorithm_failed, 1);
  EXPECT_EQ(c.candidate_failed, 1);
  EXPECT_EQ(c.candidate_diverged, 0);
}

TEST(VerdictTest, TrialsOnOneSideOnlyAreNotSame) {
  const std::vector<TrialResult> a = Trials(0, 40);
  const std::vector<TrialResult> b(a.begin(), a.begin() + 30);
  const CellComparison c = MustCompare(a, b);
  EXPECT_NE(c.verdict, Verdict::kSame);
  EXPECT_EQ(c.common_trials, 30);
  EXPECT_EQ(c.identical_trials, 30);
  EXPECT_EQ(c.only_baseline, 10);
  EXPECT_EQ(c.only_candidate, 0);
  EXPECT_THAT(c.reason, HasSubstr("10 only in the baseline"));
}

TEST(VerdictTest, TheTwoSidesMayHoldTheirTrialsInAnyOrder) {
  const std::vector<TrialResult> a = Trials(0, 20);
  std::vector<TrialResult> b = a;
  std::reverse(b.begin(), b.end());
  EXPECT_EQ(MustCompare(a, b).verdict, Verdict::kSame);
}

// The same trial on the grid {1, 2, 5, 10, 15, 20}: a value at step 15 inserted into every
// series (index 4), the others unchanged.
TrialResult WithStep15(const TrialResult& r, double value) {
  TrialResult out = r;
  for (std::vector<double>* s :
       {&out.cum_cost, &out.cum_comparator_cost, &out.x_norm2, &out.x_norminf, &out.u_norm2}) {
    s->insert(s->begin() + 4, value);
  }
  out.counters.insert(out.counters.begin() + 4, out.counters[3]);
  out.digest = ComputeDigest(out);
  return out;
}

TEST(VerdictTest, TwoGridsAreComparedAtTheirCommonSteps) {
  const std::shared_ptr<const Experiment> finer = MakeExperiment({1, 2, 5, 10, 15, 20});
  const std::vector<TrialResult> a = Trials(0, 12);
  std::vector<TrialResult> b;
  for (const TrialResult& r : a) b.push_back(WithStep15(r, 1.0));
  // Step 20 is column 4 of the baseline's grid and column 5 of the candidate's: equal values.
  absl::StatusOr<CellComparison> c = CompareCell(
      SideOf(a), SideOf(b, 0, finer.get()), Metric::kCumCost, kLastStep, {}, kSeed, kResamples);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->median_difference, 0.0);
  EXPECT_EQ(c->changed_trials.size(), 12u);  // the extra step's values are in the digest
  ASSERT_TRUE(c->first_difference.has_value());
  EXPECT_EQ(c->first_difference->trial, 0);
  EXPECT_EQ(c->first_difference->step, 15);
  EXPECT_EQ(c->first_difference->series, "checkpoints");
  EXPECT_EQ(c->verdict, Verdict::kEquivalent) << c->reason;

  // A series that differs at a common step is named before the grids are.
  b[0].u_norm2[5] += 1.0;  // step 20 of the finer grid
  b[0].digest = ComputeDigest(b[0]);
  c = CompareCell(SideOf(a), SideOf(b, 0, finer.get()), Metric::kCumCost, kLastStep, {}, kSeed,
                  kResamples);
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->first_difference->step, 20);
  EXPECT_EQ(c->first_difference->series, "u_norm2");
}

// ------------------------------------------------------------------ tier 2, known answers

// Candidate = baseline + shift at the cell's step, on every trial.
std::vector<TrialResult> Shifted(const std::vector<TrialResult>& a, double shift) {
  std::vector<TrialResult> b = a;
  for (TrialResult& r : b) r.cum_cost[kLast] += shift;
  Redigest(&b);
  return b;
}

TEST(VerdictTest, ThirtyPercentHigherEverywhereIsWorse) {
  const std::vector<TrialResult> a = Trials(0, 40);
  const double m0 = MedianAt(a, kLast);
  const CellComparison c = MustCompare(a, Shifted(a, 0.3 * std::fabs(m0)));
  EXPECT_EQ(c.verdict, Verdict::kWorse) << c.reason;
  EXPECT_EQ(c.changed_trials.size(), 40u);
  EXPECT_EQ(c.first_difference->step, kLastStep);
  EXPECT_EQ(c.first_difference->series, "cum_cost");
  EXPECT_NEAR(c.median_difference, 0.3 * std::fabs(m0), kDifferenceRelTol * std::fabs(m0));
  EXPECT_EQ(c.baseline_median, m0);
  EXPECT_DOUBLE_EQ(c.margin, 0.05 * std::fabs(m0));
  // All 40 differences positive: the two-sided exact p is 2 * 2^-40.
  EXPECT_EQ(c.wilcoxon_p, AllOneSideP(39));
  EXPECT_GT(c.ci_lo, c.margin);
  EXPECT_THAT(c.reason, HasSubstr("beyond the margin"));
}

TEST(VerdictTest, ThirtyPercentLowerEverywhereIsBetter) {
  const std::vector<TrialResult> a = Trials(0, 40);
  const double m0 = MedianAt(a, kLast);
  const CellComparison c = MustCompare(a, Shifted(a, -0.3 * std::fabs(m0)));
  EXPECT_EQ(c.verdict, Verdict::kBetter) << c.reason;
  EXPECT_NEAR(c.median_difference, -0.3 * std::fabs(m0), kDifferenceRelTol * std::fabs(m0));
  EXPECT_EQ(c.wilcoxon_p, AllOneSideP(39));
  EXPECT_LT(c.ci_hi, -c.margin);
}

TEST(VerdictTest, ABillionthHigherChangesBitsNotPracticeAndIsEquivalent) {
  const std::vector<TrialResult> a = Trials(0, 40);
  std::vector<TrialResult> b = a;
  for (TrialResult& r : b) r.cum_cost[kLast] *= 1.0 + 1e-9;
  Redigest(&b);
  const CellComparison c = MustCompare(a, b);
  EXPECT_EQ(c.changed_trials.size(), 40u);
  // Significant (every difference is positive) but far inside the margin: not WORSE.
  EXPECT_EQ(c.wilcoxon_p, AllOneSideP(39));
  EXPECT_EQ(c.tost_p, AllOneSideP(40));
  EXPECT_EQ(c.verdict, Verdict::kEquivalent) << c.reason;
  EXPECT_THAT(c.reason, HasSubstr("no practical change"));
}

// Eight trials, half of them changed by symmetric noise of two and three margins: no shift,
// and too few trials to show the shift is inside the margin.
constexpr double kNoise[] = {2.0, -2.0, 3.0, -3.0, 0.0, 0.0, 0.0, 0.0};

std::vector<TrialResult> Noisy(const std::vector<TrialResult>& a, double margin) {
  std::vector<TrialResult> b = a;
  for (size_t i = 0; i < b.size(); ++i) b[i].cum_cost[kLast] += kNoise[i % 8] * margin;
  Redigest(&b);
  return b;
}

TEST(VerdictTest, AFewTrialsChangedByNoiseAreUnknownWithAnEstimate) {
  const std::vector<TrialResult> a = Trials(0, 8);
  const double margin = 0.05 * std::fabs(MedianAt(a, kLast));
  const CellComparison c = MustCompare(a, Noisy(a, margin));
  EXPECT_EQ(c.verdict, Verdict::kUnknown) << c.reason;
  EXPECT_THAT(c.changed_trials, ElementsAre(0, 1, 2, 3));
  EXPECT_GE(c.wilcoxon_p, 0.05);
  EXPECT_GE(c.tost_p, 0.05);
  EXPECT_GT(c.trials_to_resolve, c.common_trials);
  EXPECT_THAT(c.reason, HasSubstr(absl::StrCat("about ", c.trials_to_resolve, " common trials")));
}

TEST(VerdictTest, TheEstimateOfTrialsResolvesTheSameNoiseAtTwiceItsSize) {
  // The estimate assumes TOST's z grows as sqrt(n) when the pattern of differences repeats.
  // Repeating the eight-trial pattern to twice the estimate must resolve the cell
  // (EQUIVALENT: the shift is zero), and to half of it (when that is more trials than now)
  // must not.
  const std::vector<TrialResult> small = Trials(0, 8);
  const double margin = 0.05 * std::fabs(MedianAt(small, kLast));
  const int64_t estimate = MustCompare(small, Noisy(small, margin)).trials_to_resolve;
  ASSERT_GT(estimate, 8);
  // The margin of the larger cells comes from their own baseline median: give every trial the
  // same baseline value at the cell's step, so the margin is that of the eight-trial cell.
  auto cell_of = [&](int64_t n) {
    std::vector<TrialResult> base = Trials(0, n);
    for (TrialResult& r : base) r.cum_cost[kLast] = MedianAt(small, kLast);
    Redigest(&base);
    return MustCompare(base, Noisy(base, margin));
  };
  const int64_t big = (2 * estimate + 7) / 8 * 8, half = estimate / 2 / 8 * 8;
  const CellComparison resolved = cell_of(big);
  EXPECT_EQ(resolved.verdict, Verdict::kEquivalent) << resolved.reason;
  if (half > 8) {
    const CellComparison still = cell_of(half);
    EXPECT_EQ(still.verdict, Verdict::kUnknown) << still.reason;
  }
}

// Eight differences, in margins, with median 2.25 margins but two negative: the exact
// two-sided p is 2 * 19/256 = 0.148 (the rank sums of {1..8} up to r- = 2 + 5 = 7 number 19).
constexpr double kShift[] = {2.5, 4.5, -1.5, 3.5, 2.0, -3.0, 5.5, 1.0};
// Median 1.3 margins under much noise: r- = 4 + 5 + 7 = 16 of 36, p = 2 * 108/256 = 0.84
// (108 subsets of {1..8} sum to at most 16).
constexpr double kWeakShift[] = {4.0, -3.5, 1.2, -2.5, 5.0, 1.8, -4.5, 1.4};

// n trials whose differences repeat `pattern` (in margins) at the cell's step. Every baseline
// trial has the same value there, so every such cell has the margin of the eight-trial one.
CellComparison PatternCell(const double (&pattern)[8], int64_t n) {
  const double level = MedianAt(Trials(0, 8), kLast);
  const double margin = 0.05 * std::fabs(level);
  std::vector<TrialResult> base = Trials(0, n);
  for (TrialResult& r : base) r.cum_cost[kLast] = level;
  Redigest(&base);
  std::vector<TrialResult> cand = base;
  for (size_t i = 0; i < cand.size(); ++i) cand[i].cum_cost[kLast] += pattern[i % 8] * margin;
  Redigest(&cand);
  return MustCompare(base, cand);
}

// The location test's z grows as sqrt(n) when the pattern of differences repeats: at twice
// the estimate the shift is significant, and for the worse; at half of it (when that is more
// trials than now), not yet.
void ExpectTheLocationEstimateHolds(const double (&pattern)[8], double p8) {
  const CellComparison c = PatternCell(pattern, 8);
  EXPECT_EQ(c.verdict, Verdict::kUnknown) << c.reason;
  EXPECT_DOUBLE_EQ(c.wilcoxon_p, p8);
  EXPECT_GT(std::fabs(c.median_difference), c.margin);
  ASSERT_GT(c.trials_to_resolve, 8);
  const int64_t big = (2 * c.trials_to_resolve + 7) / 8 * 8;
  const int64_t half = c.trials_to_resolve / 2 / 8 * 8;
  const CellComparison resolved = PatternCell(pattern, big);
  EXPECT_EQ(resolved.verdict, Verdict::kWorse) << resolved.reason;
  if (half > 8) {
    const CellComparison still = PatternCell(pattern, half);
    EXPECT_EQ(still.verdict, Verdict::kUnknown) << still.reason;
  }
}

TEST(VerdictTest, ALargeButNoisyShiftIsUnknownUntilTheEstimatedTrials) {
  ExpectTheLocationEstimateHolds(kShift, 2.0 * 19.0 / 256.0);
}

TEST(VerdictTest, ASmallNoisyShiftNeedsManyMoreTrials) {
  ExpectTheLocationEstimateHolds(kWeakShift, 2.0 * 108.0 / 256.0);
}

TEST(VerdictTest, TostInsideTheMarginWithTheMedianOutsideIsNotEquivalent) {
  // kWeakShift's Walsh averages have median 0.5 margins, its values 1.3: on 272 trials TOST
  // rejects both one-sided nulls, but the median the cell reports is beyond the margin.
  const CellComparison c = PatternCell(kWeakShift, 272);
  EXPECT_LT(c.tost_p, 0.05);
  EXPECT_GT(std::fabs(c.median_difference), c.margin);
  EXPECT_EQ(c.verdict, Verdict::kUnknown) << c.reason;
}

TEST(VerdictTest, FailuresAddedAreASignificantFisherChangeForTheWorse) {
  const std::vector<TrialResult> a = Trials(0, 40);
  std::vector<TrialResult> b = a;
  for (int64_t i = 0; i < 12; ++i) b[i] = testing::MakeDivergedTrial(0, i, kCheckpoints, 2);
  b[12].outcome = Outcome::kAlgorithmFailed;
  b[12].failure_step = 5;
  Redigest(&b);
  const CellComparison c = MustCompare(a, b);
  EXPECT_EQ(c.candidate_failed, 13);
  EXPECT_EQ(c.candidate_diverged, 12);
  EXPECT_EQ(c.candidate_algorithm_failed, 1);
  EXPECT_EQ(c.baseline_failed, 0);
  // 27 pairs equal at step 20: the median difference is 0, inside the margin; the failures
  // decide.
  EXPECT_EQ(c.median_difference, 0.0);
  EXPECT_EQ(c.fisher_p, stats::FisherExact(13, 27, 0, 40).p_value);
  EXPECT_LT(c.fisher_p, 0.05);
  EXPECT_EQ(c.verdict, Verdict::kWorse) << c.reason;
  EXPECT_THAT(c.reason, HasSubstr("failed trials 0 -> 13 of 40"));

  // The other way round: the candidate repairs them.
  const CellComparison r = MustCompare(b, a);
  EXPECT_EQ(r.baseline_failed, 13);
  EXPECT_EQ(r.verdict, Verdict::kBetter) << r.reason;
}

TEST(VerdictTest, AFewMoreFailuresThatAreNotSignificantAreNamedInTheReason) {
  const std::vector<TrialResult> a = Trials(0, 40);
  std::vector<TrialResult> b = a;
  for (int64_t i = 0; i < 2; ++i) b[i] = testing::MakeDivergedTrial(0, i, kCheckpoints, 2);
  const CellComparison c = MustCompare(a, b);
  EXPECT_EQ(c.fisher_p, stats::FisherExact(2, 38, 0, 40).p_value);
  EXPECT_GE(c.fisher_p, 0.05);
  // 38 equal pairs and two +inf differences: every d + m and all but two d - m on the side
  // TOST needs, so equivalence holds; the reason still names the failures.
  EXPECT_EQ(c.verdict, Verdict::kEquivalent) << c.reason;
  EXPECT_THAT(c.reason, HasSubstr("failed trials 0 -> 2 of 40, not significant"));
}

TEST(VerdictTest, PairsThatBothFailedCountAsNoDifference) {
  std::vector<TrialResult> a = Trials(0, 10);
  for (int64_t i = 0; i < 10; ++i) a[i] = testing::MakeDivergedTrial(0, i, kCheckpoints, 1);
  std::vector<TrialResult> b = a;
  for (TrialResult& r : b) r.x_norm2[0] *= 1.5;  // before the failure: bits change
  Redigest(&b);
  const CellComparison c = MustCompare(a, b);
  EXPECT_EQ(c.changed_trials.size(), 10u);
  EXPECT_EQ(c.median_difference, 0.0);  // inf - inf would be NaN
  EXPECT_EQ(c.wilcoxon_p, 1.0);
  EXPECT_EQ(c.fisher_p, 1.0);  // all failed on both sides: no test
  // The baseline median is +inf: no finite margin, so no TOST and no EQUIVALENT.
  EXPECT_TRUE(std::isnan(c.tost_p));
  EXPECT_EQ(c.verdict, Verdict::kUnknown) << c.reason;
}

TEST(VerdictTest, RegretPathAtAnEarlierCheckpoint) {
  const std::vector<TrialResult> a = Trials(0, 40);
  std::vector<TrialResult> b = a;
  for (TrialResult& r : b) r.cum_comparator_cost[1] -= 100.0;  // regret +100 at step 2
  Redigest(&b);
  const CellComparison c = MustCompare(a, b, Metric::kRegretPath, 2);
  EXPECT_EQ(c.verdict, Verdict::kWorse) << c.reason;
  EXPECT_EQ(c.first_difference->step, 2);
  EXPECT_EQ(c.first_difference->series, "cum_comparator_cost");
  // The same candidate at step 20 did not change.
  EXPECT_EQ(MustCompare(a, b, Metric::kRegretPath, 20).median_difference, 0.0);
}

// ------------------------------------------------------------------ across cells

// A changed cell with a chosen location p-value, a practical effect and nothing else decided.
CellComparison Cell(double wilcoxon_p) {
  CellComparison c;
  c.common_trials = 40;
  c.identical_trials = 0;
  for (int64_t i = 0; i < 40; ++i) c.changed_trials.push_back(i);
  c.median_difference = 2.0;
  c.margin = 1.0;
  c.wilcoxon_p = wilcoxon_p;
  c.tost_p = 0.9;
  return c;
}

TEST(AdjustAcrossCellsTest, BenjaminiHochbergOverTheChangedCells) {
  std::vector<CellComparison> cells = {Cell(0.01), Cell(0.04), Cell(0.03), Cell(0.005)};
  CellComparison same;  // digests equal: outside the family
  same.common_trials = 40;
  same.identical_trials = 40;
  same.wilcoxon_p = 1.0;
  cells.push_back(same);
  std::vector<CellThresholds> t(cells.size());
  for (CellThresholds& x : t) x.alpha = 0.035;
  // Before adjustment each cell is decided by its raw p: all four below 0.035 but 0.04.
  for (CellComparison& c : cells) c.q_value = c.wilcoxon_p;
  AdjustAcrossCells(&cells, t);
  // Step-up by hand, m = 4: sorted p 0.005, 0.01, 0.03, 0.04 -> 4p/rank 0.02, 0.02, 0.04, 0.04.
  EXPECT_DOUBLE_EQ(cells[0].q_value, 0.02);
  EXPECT_DOUBLE_EQ(cells[1].q_value, 0.04);
  EXPECT_DOUBLE_EQ(cells[2].q_value, 0.04);
  EXPECT_DOUBLE_EQ(cells[3].q_value, 0.02);
  EXPECT_EQ(cells[0].verdict, Verdict::kWorse);
  EXPECT_EQ(cells[3].verdict, Verdict::kWorse);
  // p = 0.03 < alpha, but q = 0.04 is not: UNKNOWN, and more trials would resolve it.
  EXPECT_EQ(cells[2].verdict, Verdict::kUnknown) << cells[2].reason;
  EXPECT_GT(cells[2].trials_to_resolve, 40);
  EXPECT_EQ(cells[1].verdict, Verdict::kUnknown);
  EXPECT_EQ(cells[4].verdict, Verdict::kSame);
  EXPECT_EQ(cells[4].q_value, 1.0);
  // Idempotent.
  std::vector<CellComparison> again = cells;
  AdjustAcrossCells(&again, t);
  for (size_t i = 0; i < cells.size(); ++i) EXPECT_EQ(again[i].q_value, cells[i].q_value);
}

TEST(AdjustAcrossCellsTest, FisherPValuesJoinTheFamilyWhereATestExists) {
  std::vector<CellComparison> cells = {Cell(0.2), Cell(0.3)};
  cells[0].baseline_failed = 0;
  cells[0].candidate_failed = 9;
  cells[0].fisher_p = 0.001;
  std::vector<CellThresholds> t(2);
  AdjustAcrossCells(&cells, t);
  // Family {0.2, 0.001, 0.3} (the second cell has no failure: no Fisher test).
  const std::vector<double> q = stats::BenjaminiHochberg(std::vector<double>{0.2, 0.001, 0.3});
  EXPECT_EQ(cells[0].q_value, q[0]);
  EXPECT_EQ(cells[0].fisher_q, q[1]);
  EXPECT_EQ(cells[1].q_value, q[2]);
  EXPECT_EQ(cells[1].fisher_q, cells[1].fisher_p);
  EXPECT_EQ(cells[0].verdict, Verdict::kWorse);
  EXPECT_EQ(cells[1].verdict, Verdict::kUnknown);
}

TEST(ReferenceArmsTest, AChangedReferenceMakesItsSpecsChangedCellsEnvironmentNotWorse) {
  const std::vector<TrialResult> alice = Trials(0, 40), optimal = Trials(1, 40, 5);
  const double m0 = MedianAt(alice, kLast);
  const std::vector<TrialResult> alice_worse = Shifted(alice, 0.3 * std::fabs(m0));
  std::vector<TrialResult> changing = optimal;
  for (TrialResult& r : changing) r.cum_cost[kLast] *= 1.0 + 1e-12;
  Redigest(&changing);
  const std::vector<TrialResult>& optimal_changed = changing;
  auto cells = [&] {
    std::vector<CellComparison> out;
    // spec 0: alice WORSE, its reference changed; spec 1: alice WORSE, reference unchanged.
    for (const auto& [base, cand, alg] :
         {std::tuple{&alice, &alice_worse, 0}, std::tuple{&optimal, &optimal_changed, 1},
          std::tuple{&alice, &alice_worse, 0}, std::tuple{&optimal, &optimal, 1}}) {
      absl::StatusOr<CellComparison> c =
          CompareCell(SideOf(*base, alg), SideOf(*cand, alg), Metric::kCumCost, kLastStep, {},
                      kSeed, kResamples);
      EXPECT_TRUE(c.ok()) << c.status();
      out.push_back(*c);
    }
    AdjustAcrossCells(&out, std::vector<CellThresholds>(out.size()));
    return out;
  };
  const std::vector<int> spec = {0, 0, 1, 1};
  const std::vector<bool> reference = {false, true, false, true};

  std::vector<CellComparison> differ = cells();
  EXPECT_EQ(differ[0].verdict, Verdict::kWorse);
  ApplyReferenceArms(&differ, spec, reference, /*same_fingerprint=*/false);
  EXPECT_EQ(differ[0].verdict, Verdict::kEnvironmentChanged) << differ[0].reason;
  EXPECT_EQ(differ[1].verdict, Verdict::kEnvironmentChanged);
  EXPECT_EQ(differ[2].verdict, Verdict::kWorse);
  EXPECT_EQ(differ[3].verdict, Verdict::kSame);
  EXPECT_THAT(differ[0].reason, HasSubstr("platform fingerprints differ"));
  EXPECT_THAT(differ[0].reason, HasSubstr("said WORSE"));
  EXPECT_STREQ(VerdictName(differ[0].verdict), "ENVIRONMENT_CHANGED");

  std::vector<CellComparison> same = cells();
  ApplyReferenceArms(&same, spec, reference, /*same_fingerprint=*/true);
  EXPECT_EQ(same[0].verdict, Verdict::kNondeterminism) << same[0].reason;
  EXPECT_EQ(same[1].verdict, Verdict::kNondeterminism);
  EXPECT_EQ(same[2].verdict, Verdict::kWorse);
  EXPECT_STREQ(VerdictName(same[0].verdict), "NONDETERMINISM");
}

// ------------------------------------------------------------------ refusals

std::string FieldOf(const absl::Status& s) {
  const std::optional<FieldErrorInfo> f = GetFieldError(s);
  return f ? f->path : "";
}

TEST(CompareCellTest, RefusesWhatItCannotCompareNamingTheField) {
  const std::vector<TrialResult> a = Trials(0, 10), b = Trials(0, 10);
  absl::StatusOr<CellComparison> c = Compare(a, b, Metric::kCumCost, 3);
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(FieldOf(c.status()), "step");
  EXPECT_THAT(c.status().message(), HasSubstr("3 is not a checkpoint of the baseline"));

  const std::shared_ptr<const Experiment> coarse = MakeExperiment({10, 20});
  c = CompareCell(SideOf(a), SideOf(b, 0, coarse.get()), Metric::kCumCost, 5, {}, kSeed,
                  kResamples);
  EXPECT_EQ(FieldOf(c.status()), "step");
  EXPECT_THAT(c.status().message(), HasSubstr("candidate"));

  c = CompareCell(SideOf(a), SideOf(b, 2), Metric::kCumCost, kLastStep, {}, kSeed, kResamples);
  EXPECT_EQ(FieldOf(c.status()), "candidate.algorithm");
  EXPECT_THAT(c.status().message(), HasSubstr("2 is outside [0, 2)"));

  const std::vector<TrialResult> twenty = Trials(0, 20);
  const std::vector<TrialResult> later(twenty.begin() + 10, twenty.end());
  c = Compare(a, later);
  EXPECT_EQ(FieldOf(c.status()), "trials");
  EXPECT_THAT(c.status().message(), HasSubstr("no trial index is present on both sides"));

  c = CompareCell(SideOf(a, 1), SideOf(b, 1), Metric::kCumCost, kLastStep, {}, kSeed, kResamples);
  EXPECT_EQ(FieldOf(c.status()), "baseline.trials[0]");  // trials of algorithm 0 under 1

  std::vector<TrialResult> twice = a;
  twice.push_back(a[3]);
  c = Compare(twice, b);
  EXPECT_EQ(FieldOf(c.status()), "baseline.trials[10]");
  EXPECT_THAT(c.status().message(), HasSubstr("given twice"));

  c = Compare(a, b, Metric::kCumCost, kLastStep, CellThresholds{0.05, 1.0});
  EXPECT_EQ(FieldOf(c.status()), "thresholds.alpha");
  c = Compare(a, b, Metric::kCumCost, kLastStep, CellThresholds{-0.1, 0.05});
  EXPECT_EQ(FieldOf(c.status()), "thresholds.delta");
  c = CompareCell(SideOf(a), SideOf(b), Metric::kCumCost, kLastStep, {}, kSeed, 0);
  EXPECT_EQ(FieldOf(c.status()), "resamples");
  Side none = SideOf(a);
  none.experiment = nullptr;
  c = CompareCell(none, SideOf(b), Metric::kCumCost, kLastStep, {}, kSeed, kResamples);
  EXPECT_EQ(FieldOf(c.status()), "baseline.experiment");
}

}  // namespace
}  // namespace alicebench::regress
