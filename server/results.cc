#include "server/results.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "server/compacted.h"
#include "server/errors.h"
#include "server/trial_codec.h"
#include "worker/common/status_macros.h"
#include "worker/stats/stats.h"

namespace alicebench {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// A warning about damaged trials names at most this many of their indices (a curve also lists
// them all, AlgorithmCurveResult::damaged_trials): enough to see the extent at a glance.
constexpr size_t kMaxTrialsInWarning = 20;

// "3, 7, 12" (at most kMaxTrialsInWarning of them, then "and N more").
std::string TrialList(const std::vector<int64_t>& trials) {
  std::string out;
  for (size_t i = 0; i < trials.size() && i < kMaxTrialsInWarning; ++i) {
    absl::StrAppend(&out, i == 0 ? "" : ", ", trials[i]);
  }
  if (trials.size() > kMaxTrialsInWarning) {
    absl::StrAppend(&out, " and ", trials.size() - kMaxTrialsInWarning, " more");
  }
  return out;
}

// The warning for `n` damaged trials of one algorithm that a query left out.
std::string DamageWarning(const std::string& job_id, const std::string& label,
                          const std::vector<int64_t>& trials) {
  return absl::StrCat("algorithm \"", label, "\": ", trials.size(),
                      trials.size() == 1 ? " stored trial is" : " stored trials are",
                      " damaged (DATA_LOSS) and left out: trial ", TrialList(trials),
                      "; `alicebench admin repair ", JobName(job_id), "` recomputes them");
}

// An engine/store error about the query ("quantiles[2]: ...") with its BadRequest field.
absl::Status RequestError(absl::Status s) {
  if (s.code() != absl::StatusCode::kInvalidArgument) return s;
  const std::optional<FieldErrorInfo> field = FieldOfError(s);
  if (!field) return WithReason(s, kReasonInvalidRequest);
  return WithField(WithReason(s, kReasonInvalidRequest), field->path);
}

// The store's errors: NotFound with its reason; FailedPrecondition (only a compacted job's:
// Store, Retention) with COMPACTED.
absl::Status NotFound(absl::Status s) {
  if (s.code() == absl::StatusCode::kFailedPrecondition) return WithReason(s, kReasonCompacted);
  if (s.code() != absl::StatusCode::kNotFound) return s;
  return WithReason(s, kReasonNotFound);
}

// The stored series a metric reads (server/trial_codec.h's TrialField bits): decoding only
// those is most of the saving on a large job.
uint32_t FieldsOf(Metric m) {
  switch (m) {
    case Metric::kRegretPath: return kFieldCumCost | kFieldCumComparatorCost;
    case Metric::kRegretAvg:
    case Metric::kCumCost: return kFieldCumCost;
    case Metric::kStateNorm2: return kFieldXNorm2;
    case Metric::kStateNormInf: return kFieldXNormInf;
    case Metric::kInputNorm2: return kFieldUNorm2;
  }
  return kAllTrialFields;
}

// The length of the series `m` reads.
size_t SeriesLength(const TrialResult& r, Metric m) {
  switch (m) {
    case Metric::kRegretPath: return std::min(r.cum_cost.size(), r.cum_comparator_cost.size());
    case Metric::kRegretAvg:
    case Metric::kCumCost: return r.cum_cost.size();
    case Metric::kStateNorm2: return r.x_norm2.size();
    case Metric::kStateNormInf: return r.x_norminf.size();
    case Metric::kInputNorm2: return r.u_norm2.size();
  }
  return 0;
}

// A Curves answer without its curves: what every answer of the job starts with.
CurvesResult CurvesHeader(const Experiment& e, JobState state) {
  CurvesResult out;
  out.state = state;
  out.convention = e.convention();
  out.j_star = e.dynamics(0).J_star();
  return out;
}

// The algorithms a Curves answer lists, in order: `wanted`, or all `n` when it is empty.
std::vector<int> AlgorithmOrder(const std::vector<int>& wanted, int n) {
  std::vector<int> order = wanted;
  if (order.empty()) {
    for (int a = 0; a < n; ++a) order.push_back(a);
  }
  return order;
}

// ResultQueries::Curves of a compacted job: the request checked as ComputeCurves checks it
// (over no trials), then each algorithm's answer from its materialised curve.
absl::StatusOr<CurvesResult> CompactedCurves(Store* store, const JobResults& job,
                                             const std::vector<int>& wanted,
                                             const CurveRequest& creq, JobState state) {
  const Experiment& e = *job.experiment;
  absl::StatusOr<std::vector<AlgorithmCurve>> checked =
      ComputeCurves(e, std::vector<const TrialResult*>{}, creq);
  if (!checked.ok()) return RequestError(checked.status());
  CurvesResult out = CurvesHeader(e, state);
  for (int a : AlgorithmOrder(wanted, static_cast<int>(e.algorithms().size()))) {
    absl::StatusOr<std::string> blob = store->CompactedCurve(job.id, a, MetricName(creq.metric));
    if (!blob.ok()) return NotFound(blob.status());
    AB_ASSIGN_OR_RETURN(const StoredCurve stored, DecodeCurve(*blob));
    AB_ASSIGN_OR_RETURN(out.curves.emplace_back().curve, CurveFromStored(e, a, stored, creq));
  }
  return out;
}

}  // namespace

absl::StatusOr<int> JobResults::Algorithm(const std::string& label,
                                          const std::string& field) const {
  const int a = experiment->FindAlgorithm(label);
  if (a < 0) {
    std::string known;
    for (const AlgorithmSlot& s : experiment->algorithms()) {
      absl::StrAppend(&known, known.empty() ? "" : ", ", s.label);
    }
    return WithField(WithReason(absl::NotFoundError(absl::StrCat(field, ": no algorithm \"", label,
                                                                 "\" in this job (", known, ")")),
                                kReasonNotFound),
                     field);
  }
  return a;
}

absl::StatusOr<JobResults> ResultQueries::Open(const std::string& id) {
  AB_ASSIGN_OR_RETURN(std::shared_ptr<const Experiment> exp, jobs_->ExperimentOf(id));
  absl::StatusOr<std::optional<Store::CompactionInfo>> compaction = store_->GetCompaction(id);
  if (!compaction.ok()) return NotFound(compaction.status());
  return JobResults{id, std::move(exp), compaction->has_value()};
}

absl::StatusOr<CurvesResult> ResultQueries::Curves(const JobResults& job, const CurvesQuery& q) {
  const std::string& id = job.id;
  const Experiment& e = *job.experiment;
  const CurveRequest& creq = q.curve;
  std::vector<int> wanted;  // algorithm indices, in the query's order, each once
  for (int a : q.algorithms) {
    if (std::find(wanted.begin(), wanted.end(), a) == wanted.end()) wanted.push_back(a);
  }

  AB_ASSIGN_OR_RETURN(const JobState state, jobs_->StateOf(id));
  if (job.compacted) return CompactedCurves(store_, job, wanted, creq, state);
  // Read the state before the results: a job that is SUCCEEDED here has all of them stored.
  std::vector<const TrialResult*> view;
  std::vector<TrialResult> results;
  std::shared_ptr<const std::vector<TrialResult>> kept;
  // Trials whose stored blobs do not decode: left out of the curves, counted and named. (The
  // kept results are the very ones the tasks computed, so they have none.)
  std::vector<DamagedTrial> damaged;
  if (state == JobState::kSucceeded) kept = jobs_->FinishedResults(id);
  const uint32_t fields = FieldsOf(creq.metric);
  if (kept && wanted.empty()) {  // the same trials, in the same order, as the store would give
    for (const TrialResult& r : *kept) view.push_back(&r);
  } else if (kept) {
    for (int a : wanted) {
      for (const TrialResult& r : *kept) {
        if (r.algorithm == a) view.push_back(&r);
      }
    }
  } else if (wanted.empty()) {
    absl::StatusOr<std::vector<TrialResult>> r = store_->LoadResults(id, -1, fields, &damaged);
    if (!r.ok()) return NotFound(r.status());
    results = std::move(*r);
  } else {
    for (int a : wanted) {
      absl::StatusOr<std::vector<TrialResult>> r = store_->LoadResults(id, a, fields, &damaged);
      if (!r.ok()) return NotFound(r.status());
      for (TrialResult& t : *r) results.push_back(std::move(t));
    }
  }
  if (!kept) {
    for (const TrialResult& r : results) view.push_back(&r);
  }
  absl::StatusOr<std::vector<AlgorithmCurve>> curves = ComputeCurves(e, view, creq);
  if (!curves.ok()) return RequestError(curves.status());

  CurvesResult out = CurvesHeader(e, state);
  std::map<int, std::vector<int64_t>> damaged_by_algorithm;
  for (const DamagedTrial& d : damaged) damaged_by_algorithm[d.algorithm].push_back(d.trial);
  for (int a : AlgorithmOrder(wanted, static_cast<int>(curves->size()))) {
    AlgorithmCurveResult& c = out.curves.emplace_back();
    c.curve = std::move((*curves)[a]);
    auto lost = damaged_by_algorithm.find(a);
    if (lost != damaged_by_algorithm.end()) {
      c.damaged_trials = lost->second;
      out.warnings.push_back(DamageWarning(id, c.curve.label, lost->second));
    }
  }
  return out;
}

absl::StatusOr<TrialsPage> ResultQueries::Trials(const JobResults& job, const TrialsQuery& q) {
  const std::string& id = job.id;
  const Experiment& e = *job.experiment;
  absl::StatusOr<TrialPage> page = store_->ListTrials(id, q.algorithm, q.page_size, q.page_token);
  if (!page.ok()) return RequestError(NotFound(page.status()));
  TrialsPage out;
  const double T = static_cast<double>(e.horizon());
  for (const TrialSummary& t : page->trials) {
    TrialRow& s = out.trials.emplace_back();
    s.algorithm = t.algorithm >= 0 && t.algorithm < static_cast<int>(e.algorithms().size())
                      ? e.algorithms()[t.algorithm].label
                      : absl::StrCat("#", t.algorithm);
    s.trial = t.trial;
    s.job_seed = e.seed();
    s.digest = t.digest;
    if (!t.problem.empty()) {  // the row's values are not to be trusted: none is shown
      s.problem = t.problem;
      s.failure_step = -1;
      s.final_cum_cost = kNaN;
      s.final_regret_path = kNaN;
      s.final_regret_avg = kNaN;
      s.final_x_norm2 = kNaN;
      continue;
    }
    s.outcome = t.outcome;
    s.failure_step = t.failure_step;
    s.final_cum_cost = t.final_cost;
    s.final_regret_path = t.failure_step >= 0 ? kInf : t.final_cost - t.final_comparator_cost;
    const Dynamics& dyn = e.dynamics_of(std::clamp(t.algorithm, 0,
                                                   static_cast<int>(e.algorithms().size()) - 1));
    s.final_regret_avg = dyn.time_varying()    ? kNaN
                         : t.failure_step >= 0 ? kInf
                                               : t.final_cost - T * dyn.J_star();
    s.final_x_norm2 = t.final_x_norm2;
  }
  out.next_page_token = page->next_page_token;
  return out;
}

absl::StatusOr<TrialDetail> ResultQueries::Trial(const JobResults& job, const TrialQuery& q) {
  const std::string& id = job.id;
  const Experiment& e = *job.experiment;
  const int a = q.algorithm;
  if (q.trial < 0 || q.trial >= e.trials()) {
    return InvalidRequestField("trial", absl::StrCat(q.trial, " is outside [0, ", e.trials(), ")"));
  }
  absl::StatusOr<TrialResult> r = store_->GetTrial(id, a, q.trial);
  if (!r.ok()) return NotFound(r.status());
  TrialDetail out;
  TrialRow& s = out.summary;
  s.algorithm = e.algorithms()[a].label;
  s.trial = q.trial;
  s.job_seed = e.seed();
  s.outcome = r->outcome;
  s.failure_step = r->failure_step;
  s.digest = r->digest;
  const std::vector<int64_t>& steps = e.checkpoints();
  const size_t k = r->cum_cost.size();
  if (k > 0) {
    const size_t last = k - 1;
    s.final_cum_cost = r->cum_cost[last];
    s.final_regret_path = MetricValue(e, *r, Metric::kRegretPath, last);
    s.final_regret_avg =
        e.dynamics_of(a).time_varying() ? kNaN : MetricValue(e, *r, Metric::kRegretAvg, last);
    s.final_x_norm2 = r->x_norm2[last];
    if (last < r->counters.size()) s.counters = r->counters[last];
  }
  out.steps.assign(steps.begin(), steps.begin() + std::min(k, steps.size()));
  out.result = std::move(*r);
  return out;
}

absl::StatusOr<Comparison> ResultQueries::Compare(const JobResults& job, const CompareQuery& q) {
  const std::string& id = job.id;
  const Experiment& e = *job.experiment;
  const int a = q.algorithm_a, b = q.algorithm_b;
  const Metric metric = q.metric;
  if (metric == Metric::kRegretAvg &&
      (e.dynamics_of(a).time_varying() || e.dynamics_of(b).time_varying())) {
    return InvalidRequestField("metric",
                               "regret_avg is not defined when A_t varies; use regret_path");
  }
  const std::vector<int64_t>& grid = e.checkpoints();
  const int64_t at = q.at.value_or(e.horizon());
  const auto it = std::lower_bound(grid.begin(), grid.end(), at);
  if (it == grid.end() || *it != at) {
    return InvalidRequestField("at", absl::StrCat("step ", at, " is not a checkpoint"));
  }
  const size_t column = static_cast<size_t>(it - grid.begin());
  const double level = q.ci_level;
  if (!(level > 0.0 && level < 1.0)) {
    return InvalidRequestField("ci_level", absl::StrCat(level, " is outside (0, 1)"));
  }
  const int resamples = q.resamples;
  if (resamples < 1 || resamples > kMaxResamples) {
    return InvalidRequestField("resamples",
                               absl::StrCat(resamples, " is outside [1, ", kMaxResamples, "]"));
  }
  const uint64_t seed = q.bootstrap_seed;

  // Damaged trials are left out (their pairs with them), counted and named.
  std::vector<DamagedTrial> damaged_a, damaged_b;
  absl::StatusOr<std::vector<TrialResult>> ra =
      store_->LoadResults(id, a, FieldsOf(metric), &damaged_a);
  if (!ra.ok()) return NotFound(ra.status());
  absl::StatusOr<std::vector<TrialResult>> rb =
      store_->LoadResults(id, b, FieldsOf(metric), &damaged_b);
  if (!rb.ok()) return NotFound(rb.status());
  // The value a trial contributes; NaN (only from a non-finite state) ranks with the failures.
  auto value = [&](const TrialResult& r) {
    if (SeriesLength(r, metric) != grid.size()) return kInf;
    const double v = MetricValue(e, r, metric, column);
    return std::isnan(v) ? kInf : v;
  };
  std::map<int64_t, double> by_trial;
  for (const TrialResult& r : *ra) by_trial[r.trial] = value(r);
  std::vector<double> va, vb, d;
  int64_t a_lower = 0, b_lower = 0;
  for (const TrialResult& r : *rb) {
    auto f = by_trial.find(r.trial);
    if (f == by_trial.end()) continue;
    const double x = f->second, y = value(r);
    va.push_back(x);
    vb.push_back(y);
    // Both failed: equally bad, no difference (inf - inf would be NaN).
    d.push_back(x == y ? 0.0 : x - y);
    if (x < y) ++a_lower;
    if (y < x) ++b_lower;
  }
  const std::string& label_a = e.algorithms()[a].label;
  const std::string& label_b = e.algorithms()[b].label;
  Comparison out;
  out.at = at;
  out.pairs = static_cast<int64_t>(d.size());
  out.a_lower = a_lower;
  out.b_lower = b_lower;
  out.damaged_a = static_cast<int64_t>(damaged_a.size());
  out.damaged_b = static_cast<int64_t>(damaged_b.size());
  for (const auto& [label, list] :
       {std::pair{&label_a, &damaged_a}, std::pair{&label_b, &damaged_b}}) {
    if (list->empty()) continue;
    std::vector<int64_t> trials;
    for (const DamagedTrial& damage : *list) trials.push_back(damage.trial);
    out.warnings.push_back(DamageWarning(id, *label, trials));
  }
  if (d.empty()) {
    return WithReason(
        absl::FailedPreconditionError(absl::StrCat("no trial index is stored for both \"", label_a,
                                                   "\" and \"", label_b, "\" yet")),
        kReasonFailedPrecondition);
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return stats::QuantileSorted(v, 0.5);
  };
  out.median_a = median(va);
  out.median_b = median(vb);
  out.median_difference = median(d);
  const stats::Interval ci = stats::BootstrapMedianCi(d, level, resamples, seed);
  out.ci_lo = ci.lo;
  out.ci_hi = ci.hi;
  const stats::TestResult w = stats::WilcoxonSignedRank(d);
  out.wilcoxon_statistic = w.statistic;
  out.p_value = w.p_value;
  out.nonzero_pairs = w.n;
  return out;
}

}  // namespace alicebench
