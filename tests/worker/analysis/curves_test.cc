// worker/analysis/curves.cc: metric definitions, +inf from the failure step on, quantiles over the
// trials each algorithm has, outcome counts, and the refusals.
#include "worker/analysis/curves.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "worker/runner/runner.h"
#include "worker/stats/stats.h"

namespace alicebench {
namespace {

using ::testing::HasSubstr;

constexpr double kInf = std::numeric_limits<double>::infinity();

v1::Matrix Mat2(std::initializer_list<double> row_major, uint32_t rows, uint32_t cols) {
  v1::Matrix m;
  m.set_rows(rows);
  m.set_cols(cols);
  for (double v : row_major) m.add_data(v);
  return m;
}

// A 2-state, 1-input system with explicit checkpoints {1, 2, 5, 10, 20}; two copies of the
// LQR policy under different labels.
v1::ExperimentSpec SmallSpec() {
  v1::ExperimentSpec s;
  s.set_name("curves_test");
  *s.mutable_system()->mutable_a() = Mat2({1.01, 0.1, 0.0, 0.95}, 2, 2);
  *s.mutable_system()->mutable_b() = Mat2({0.0, 1.0}, 2, 1);
  s.mutable_disturbance()->set_kind(v1::Disturbance::GAUSSIAN);
  s.mutable_disturbance()->add_sigma(1.0);
  s.mutable_disturbance()->add_sigma(0.5);
  s.mutable_cost()->set_convention(v1::Cost::DEAN);
  s.mutable_cost()->set_eta(2.0);
  s.mutable_cost()->set_beta(1.0);
  s.set_horizon(20);
  s.set_trials(8);
  s.set_seed(17);
  for (int64_t k : {1, 2, 5, 10, 20}) s.mutable_checkpoints()->add_steps(k);
  for (const char* label : {"first", "second"}) {
    v1::AlgorithmSpec* a = s.add_algorithms();
    a->set_label(label);
    a->mutable_optimal();
  }
  return s;
}

std::shared_ptr<const Experiment> Make(const v1::ExperimentSpec& spec) {
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(spec);
  EXPECT_TRUE(e.ok()) << e.status();
  return e.ok() ? *e : nullptr;
}

// Trial `trial` of `algorithm` with series that are simple functions of (trial, k).
TrialResult Hand(int algorithm, int64_t trial, const std::vector<int64_t>& grid) {
  TrialResult r;
  r.algorithm = algorithm;
  r.trial = trial;
  for (int64_t k : grid) {
    const double kd = static_cast<double>(k), td = static_cast<double>(trial);
    r.cum_cost.push_back(10.0 * kd + td * td);
    r.cum_comparator_cost.push_back(10.0 * kd - 3.0 * td);
    r.x_norm2.push_back(1.0 + td + 0.01 * kd);
    r.x_norminf.push_back(0.5 + td);
    r.u_norm2.push_back(0.25 * td);
    r.counters.emplace_back();
  }
  return r;
}

// Marks `r` failed at step k: the series turn +inf there, as the runner writes them.
void Fail(TrialResult* r, Outcome outcome, int64_t k, const std::vector<int64_t>& grid) {
  r->outcome = outcome;
  r->failure_step = k;
  for (size_t i = 0; i < grid.size(); ++i) {
    if (grid[i] >= k) {
      r->cum_cost[i] = r->cum_comparator_cost[i] = r->x_norm2[i] = kInf;
      r->x_norminf[i] = r->u_norm2[i] = kInf;
    }
  }
}

TEST(MetricTest, NamesRoundTrip) {
  for (Metric m : {Metric::kRegretPath, Metric::kRegretAvg, Metric::kCumCost,
                   Metric::kStateNorm2, Metric::kStateNormInf, Metric::kInputNorm2}) {
    Metric back = Metric::kCumCost == m ? Metric::kRegretPath : Metric::kCumCost;
    ASSERT_TRUE(ParseMetric(MetricName(m), &back)) << MetricName(m);
    EXPECT_EQ(back, m);
  }
  Metric m;
  EXPECT_FALSE(ParseMetric("regret", &m));
  EXPECT_STREQ(MetricName(Metric::kRegretPath), "regret_path");
  EXPECT_STREQ(MetricName(Metric::kRegretAvg), "regret_avg");
}

TEST(MetricTest, DefinitionsAndInfinityFromTheFailureStep) {
  const auto e = Make(SmallSpec());
  ASSERT_NE(e, nullptr);
  const std::vector<int64_t>& grid = e->checkpoints();
  ASSERT_EQ(grid, (std::vector<int64_t>{1, 2, 5, 10, 20}));
  const double J = e->dynamics_of(1).J_star();
  ASSERT_TRUE(std::isfinite(J));
  ASSERT_GT(J, 0.0);

  const TrialResult r = Hand(1, 3, grid);
  for (size_t i = 0; i < grid.size(); ++i) {
    const double k = static_cast<double>(grid[i]);
    // R_path = (10k + 9) - (10k - 9) = 18 at every step.
    EXPECT_DOUBLE_EQ(MetricValue(*e, r, Metric::kRegretPath, i), 18.0);
    EXPECT_DOUBLE_EQ(MetricValue(*e, r, Metric::kRegretAvg, i), 10.0 * k + 9.0 - k * J);
    EXPECT_EQ(MetricValue(*e, r, Metric::kCumCost, i), r.cum_cost[i]);
    EXPECT_EQ(MetricValue(*e, r, Metric::kStateNorm2, i), r.x_norm2[i]);
    EXPECT_EQ(MetricValue(*e, r, Metric::kStateNormInf, i), r.x_norminf[i]);
    EXPECT_EQ(MetricValue(*e, r, Metric::kInputNorm2, i), r.u_norm2[i]);
  }

  // Failed at k = 5 but with finite series left in (a writer that forgot): the metric is +inf
  // from checkpoint 5 on regardless, finite before.
  TrialResult f = Hand(0, 2, grid);
  f.outcome = Outcome::kDiverged;
  f.failure_step = 5;
  for (Metric m : {Metric::kRegretPath, Metric::kRegretAvg, Metric::kStateNorm2,
                   Metric::kInputNorm2}) {
    EXPECT_TRUE(std::isfinite(MetricValue(*e, f, m, 0))) << MetricName(m);
    EXPECT_TRUE(std::isfinite(MetricValue(*e, f, m, 1))) << MetricName(m);
    for (size_t i = 2; i < grid.size(); ++i) EXPECT_EQ(MetricValue(*e, f, m, i), kInf);
  }
}

TEST(CurvesTest, QuantilesOverTheTrialsEachAlgorithmHas) {
  const auto e = Make(SmallSpec());
  ASSERT_NE(e, nullptr);
  const std::vector<int64_t>& grid = e->checkpoints();
  std::vector<TrialResult> results;
  for (int64_t t = 0; t < 8; ++t) results.push_back(Hand(0, t, grid));
  for (int64_t t : {1, 4, 6}) results.push_back(Hand(1, t, grid));  // a partial job
  Fail(&results[7], Outcome::kDiverged, 10, grid);                   // first, trial 7
  Fail(&results[9], Outcome::kAlgorithmFailed, 2, grid);             // second, trial 4

  CurveRequest req;
  req.metric = Metric::kRegretPath;
  req.quantiles = {0.0, 0.25, 0.5, 0.9, 1.0};
  absl::StatusOr<std::vector<AlgorithmCurve>> curves = ComputeCurves(*e, results, req);
  ASSERT_TRUE(curves.ok()) << curves.status();
  ASSERT_EQ(curves->size(), 2u);
  const AlgorithmCurve& a = (*curves)[0];
  const AlgorithmCurve& b = (*curves)[1];
  EXPECT_EQ(a.label, "first");
  EXPECT_EQ(b.label, "second");
  EXPECT_EQ(a.trials, 8);
  EXPECT_EQ(b.trials, 3);
  EXPECT_EQ(a.outcomes.ok, 7);
  EXPECT_EQ(a.outcomes.diverged, 1);
  EXPECT_EQ(a.outcomes.algorithm_failed, 0);
  EXPECT_EQ(b.outcomes.ok, 2);
  EXPECT_EQ(b.outcomes.algorithm_failed, 1);
  EXPECT_EQ(a.steps, grid);
  ASSERT_EQ(a.quantiles.size(), 5u);
  ASSERT_EQ(a.median_lo.size(), grid.size());

  // R_path of trial t is t^2 + 3t; "first" at k = 1: {0, 4, 10, 18, 28, 40, 54, 70}.
  const std::vector<double> first = {0, 4, 10, 18, 28, 40, 54, 70};
  EXPECT_EQ(a.quantiles[0][0], 0.0);
  EXPECT_EQ(a.quantiles[4][0], 70.0);
  EXPECT_DOUBLE_EQ(a.quantiles[1][0], 4.0 + 0.75 * 6.0);  // h = 1.75
  EXPECT_DOUBLE_EQ(a.quantiles[2][0], 23.0);              // h = 3.5
  // From k = 10 trial 7 is +inf: the maximum is +inf, the 0.9 quantile interpolates into it.
  EXPECT_EQ(a.quantiles[4][3], kInf);
  EXPECT_EQ(a.quantiles[3][3], kInf);
  EXPECT_DOUBLE_EQ(a.quantiles[2][3], 23.0);
  // "second" (trials 1, 4, 6 -> 4, 28, 54) loses trial 4 from k = 2: {4, 54, +inf}.
  EXPECT_DOUBLE_EQ(b.quantiles[2][0], 28.0);
  EXPECT_DOUBLE_EQ(b.quantiles[2][1], 54.0);
  EXPECT_EQ(b.quantiles[4][1], kInf);

  // The median CI is the binomial order-statistic interval of the same column.
  std::vector<double> col = first;
  col[7] = kInf;
  const stats::Interval ci = stats::MedianCiBinomial(col, req.ci_level);
  EXPECT_EQ(a.median_lo[3], ci.lo);
  EXPECT_EQ(a.median_hi[3], ci.hi);
  EXPECT_LE(a.median_lo[0], a.quantiles[2][0]);
  EXPECT_GE(a.median_hi[0], a.quantiles[2][0]);
}

TEST(CurvesTest, AtSelectsCheckpointsAndAlgorithmsWithoutTrialsStay) {
  const auto e = Make(SmallSpec());
  ASSERT_NE(e, nullptr);
  std::vector<TrialResult> results = {Hand(0, 0, e->checkpoints()),
                                      Hand(0, 1, e->checkpoints())};
  CurveRequest req;
  req.metric = Metric::kStateNorm2;
  req.at = {20, 2};
  absl::StatusOr<std::vector<AlgorithmCurve>> curves = ComputeCurves(*e, results, req);
  ASSERT_TRUE(curves.ok()) << curves.status();
  ASSERT_EQ(curves->size(), 2u);
  EXPECT_EQ((*curves)[0].steps, (std::vector<int64_t>{20, 2}));
  // ||x||_2 = 1 + t + 0.01 k: median of t = 0, 1 at k = 20 is 1.7.
  EXPECT_DOUBLE_EQ((*curves)[0].quantiles[1][0], 1.7);
  EXPECT_DOUBLE_EQ((*curves)[0].quantiles[1][1], 1.52);
  // No trial of "second" yet: reported, with trials == 0 and undefined values.
  EXPECT_EQ((*curves)[1].trials, 0);
  EXPECT_TRUE(std::isnan((*curves)[1].quantiles[1][0]));
}

TEST(CurvesTest, RefusesBadRequestsNamingTheField) {
  const auto e = Make(SmallSpec());
  ASSERT_NE(e, nullptr);
  std::vector<TrialResult> results = {Hand(0, 0, e->checkpoints())};
  CurveRequest req;
  req.quantiles = {0.5, 1.5};
  EXPECT_THAT(ComputeCurves(*e, results, req).status().message(), HasSubstr("quantiles[1]"));
  req.quantiles = {std::nan("")};
  EXPECT_THAT(ComputeCurves(*e, results, req).status().message(), HasSubstr("quantiles[0]"));
  req = CurveRequest();
  req.at = {3};
  EXPECT_THAT(ComputeCurves(*e, results, req).status().message(),
              HasSubstr("at[0]: step 3 is not a checkpoint"));
  req = CurveRequest();
  req.ci_level = 1.0;
  EXPECT_THAT(ComputeCurves(*e, results, req).status().message(), HasSubstr("ci_level"));
  req = CurveRequest();
  results.push_back(Hand(0, 0, e->checkpoints()));
  EXPECT_THAT(ComputeCurves(*e, results, req).status().message(), HasSubstr("appears twice"));
  results.pop_back();
  results.push_back(Hand(2, 0, e->checkpoints()));
  EXPECT_THAT(ComputeCurves(*e, results, req).status().message(),
              HasSubstr("results[1].algorithm"));
  results.pop_back();
  results[0].cum_cost.pop_back();
  EXPECT_THAT(ComputeCurves(*e, results, req).status().message(), HasSubstr("results[0]"));
}

TEST(CurvesTest, RegretAvgIsRefusedWhenATVaries) {
  v1::ExperimentSpec spec = SmallSpec();
  v1::Schedule* s = spec.mutable_system()->mutable_schedule();
  s->set_kind(v1::Schedule::SWITCH);
  s->set_switch_time(10);
  *s->mutable_a_switch() = Mat2({1.2, 0.1, 0.0, 0.9}, 2, 2);
  const auto e = Make(spec);
  ASSERT_NE(e, nullptr);
  ASSERT_TRUE(e->dynamics_of(0).time_varying());
  std::vector<TrialResult> results = {Hand(0, 0, e->checkpoints())};
  CurveRequest req;
  req.metric = Metric::kRegretAvg;
  const absl::Status st = ComputeCurves(*e, results, req).status();
  EXPECT_EQ(st.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(st.message(), HasSubstr("metric: regret_avg is not defined when A_t varies"));
  req.metric = Metric::kRegretPath;  // the pathwise regret is defined against the tracker
  EXPECT_TRUE(ComputeCurves(*e, results, req).ok());
}

// End to end on real trials: the `optimal` algorithm is the comparator itself (same K*, same
// x_0 and w), so its pathwise regret is exactly zero at every checkpoint and quantile.
TEST(CurvesTest, OptimalHasZeroPathwiseRegretOnRealTrials) {
  const auto e = Make(SmallSpec());
  ASSERT_NE(e, nullptr);
  RunOptions opts;
  opts.threads = 1;
  const std::vector<TrialResult> results = RunExperiment(*e, opts);
  ASSERT_EQ(results.size(), 16u);
  CurveRequest req;
  req.metric = Metric::kRegretPath;
  absl::StatusOr<std::vector<AlgorithmCurve>> curves = ComputeCurves(*e, results, req);
  ASSERT_TRUE(curves.ok()) << curves.status();
  for (const AlgorithmCurve& c : *curves) {
    EXPECT_EQ(c.trials, 8);
    EXPECT_EQ(c.outcomes.ok, 8);
    for (const auto& q : c.quantiles)
      for (double v : q) EXPECT_EQ(v, 0.0) << c.label;
  }
  // And the two labels see the same noise (common random numbers): identical cost curves.
  req.metric = Metric::kCumCost;
  curves = ComputeCurves(*e, results, req);
  ASSERT_TRUE(curves.ok());
  EXPECT_EQ((*curves)[0].quantiles, (*curves)[1].quantiles);
  EXPECT_GT((*curves)[0].quantiles[1].back(), 0.0);
}

}  // namespace
}  // namespace alicebench
