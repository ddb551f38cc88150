#include "server/results.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/errors.h"
#include "server/job_api.h"
#include "server/report_info.h"
#include "server/trial_codec.h"
#include "worker/common/status_macros.h"
#include "worker/stats/stats.h"

namespace alicebench {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Defaults of the API (service.proto documents them).
constexpr double kDefaultCiLevel = 0.95;
constexpr int kDefaultResamples = 2000;
// A bootstrap of 100000 resamples over 100000 pairs is already ~10^10 draws; beyond that a
// request could hold a server thread for minutes.
constexpr int kMaxResamples = 100'000;
// One GetCurves response carries quantiles x steps x algorithms doubles; these bound it.
constexpr int kMaxQuantiles = 101;
constexpr int kDefaultTrialPageSize = 100;
// A warning about damaged trials names at most this many of their indices (the response also
// lists them all in AlgorithmCurve.damaged_trials): enough to see the extent at a glance.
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

absl::Status Invalid(const std::string& field, const std::string& what) {
  return WithField(WithReason(absl::InvalidArgumentError(absl::StrCat(field, ": ", what)),
                              kReasonInvalidRequest),
                   field);
}

// An engine/store error about the request ("quantiles[2]: ...") with its BadRequest field.
absl::Status RequestError(absl::Status s) {
  if (s.code() != absl::StatusCode::kInvalidArgument) return s;
  const std::optional<FieldErrorInfo> field = FieldOfError(s);
  if (!field) return WithReason(s, kReasonInvalidRequest);
  return WithField(WithReason(s, kReasonInvalidRequest), field->path);
}

absl::Status NotFound(absl::Status s) {
  if (s.code() != absl::StatusCode::kNotFound) return s;
  return WithReason(s, kReasonNotFound);
}

int FindLabel(const Experiment& e, const std::string& label) { return e.FindAlgorithm(label); }

absl::StatusOr<int> AlgorithmIndex(const Experiment& e, const std::string& label,
                                   const std::string& field) {
  const int a = FindLabel(e, label);
  if (a < 0) {
    std::string known;
    for (const AlgorithmSlot& s : e.algorithms()) absl::StrAppend(&known, known.empty() ? "" : ", ", s.label);
    return WithField(WithReason(absl::NotFoundError(absl::StrCat(field, ": no algorithm \"", label,
                                                                 "\" in this job (", known, ")")),
                                kReasonNotFound),
                     field);
  }
  return a;
}

void SetCounters(const Counters& c, v1::Counters* out) {
  out->set_solver_calls(c.solver_calls);
  out->set_infeasible_steps(c.infeasible_steps);
  out->set_max_iter_steps(c.max_iter_steps);
  out->set_deadband_steps(c.deadband_steps);
  out->set_fallbacks(c.fallbacks);
  out->set_epochs(c.epochs);
}

std::string Hex(uint64_t v) { return absl::StrFormat("%016x", v); }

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

}  // namespace

Metric MetricFromProto(v1::Metric m) {
  switch (m) {
    case v1::REGRET_AVG: return Metric::kRegretAvg;
    case v1::CUM_COST: return Metric::kCumCost;
    case v1::STATE_NORM2: return Metric::kStateNorm2;
    case v1::STATE_NORM_INF: return Metric::kStateNormInf;
    case v1::INPUT_NORM2: return Metric::kInputNorm2;
    default: return Metric::kRegretPath;
  }
}

v1::Metric MetricToProto(Metric m) {
  switch (m) {
    case Metric::kRegretPath: return v1::REGRET_PATH;
    case Metric::kRegretAvg: return v1::REGRET_AVG;
    case Metric::kCumCost: return v1::CUM_COST;
    case Metric::kStateNorm2: return v1::STATE_NORM2;
    case Metric::kStateNormInf: return v1::STATE_NORM_INF;
    case Metric::kInputNorm2: return v1::INPUT_NORM2;
  }
  return v1::REGRET_PATH;
}

v1::Outcome OutcomeToProto(Outcome o) {
  switch (o) {
    case Outcome::kOk: return v1::OK;
    case Outcome::kDiverged: return v1::DIVERGED;
    case Outcome::kAlgorithmFailed: return v1::ALGORITHM_FAILED;
  }
  return v1::OUTCOME_UNSPECIFIED;
}

absl::StatusOr<v1::GetCurvesResponse> ResultQueries::GetCurves(const v1::GetCurvesRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(req.job(), "job"));
  AB_ASSIGN_OR_RETURN(const std::shared_ptr<const Experiment> exp, jobs_->ExperimentOf(id));
  const Experiment& e = *exp;

  if (!v1::Metric_IsValid(req.metric())) return Invalid("metric", "unknown metric");
  CurveRequest creq;
  creq.metric = MetricFromProto(req.metric());
  if (req.quantiles_size() > kMaxQuantiles) {
    return Invalid("quantiles", absl::StrCat(req.quantiles_size(), " quantiles; at most ",
                                             kMaxQuantiles));
  }
  if (req.quantiles_size() > 0) creq.quantiles.assign(req.quantiles().begin(), req.quantiles().end());
  creq.at.assign(req.at().begin(), req.at().end());
  creq.ci_level = req.ci_level() == 0.0 ? kDefaultCiLevel : req.ci_level();

  std::vector<int> wanted;  // algorithm indices, in request order
  for (int i = 0; i < req.algorithms_size(); ++i) {
    AB_ASSIGN_OR_RETURN(const int a, AlgorithmIndex(e, req.algorithms(i), absl::StrCat("algorithms[", i, "]")));
    if (std::find(wanted.begin(), wanted.end(), a) == wanted.end()) wanted.push_back(a);
  }

  AB_ASSIGN_OR_RETURN(const JobState state, jobs_->StateOf(id));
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

  v1::GetCurvesResponse resp;
  resp.set_job(JobName(id));
  resp.set_job_state(ApiState(state));
  resp.set_metric(MetricToProto(creq.metric));
  resp.set_convention(ConventionToProto(e.convention()));
  resp.set_ci_level(creq.ci_level);
  resp.set_j_star(e.dynamics(0).J_star());
  std::vector<int> order = wanted;
  if (order.empty()) {
    for (int a = 0; a < static_cast<int>(curves->size()); ++a) order.push_back(a);
  }
  std::map<int, std::vector<int64_t>> damaged_by_algorithm;
  for (const DamagedTrial& d : damaged) damaged_by_algorithm[d.algorithm].push_back(d.trial);
  for (int a : order) {
    const AlgorithmCurve& c = (*curves)[a];
    v1::AlgorithmCurve* out = resp.add_curves();
    CurveToProto(c, creq.quantiles, out);
    auto lost = damaged_by_algorithm.find(a);
    if (lost != damaged_by_algorithm.end()) {
      out->mutable_outcomes()->set_data_loss(static_cast<int64_t>(lost->second.size()));
      out->mutable_damaged_trials()->Add(lost->second.begin(), lost->second.end());
      resp.add_warnings(DamageWarning(id, c.label, lost->second));
    }
  }
  return resp;
}

absl::StatusOr<v1::ListTrialsResponse> ResultQueries::ListTrials(const v1::ListTrialsRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(req.job(), "job"));
  AB_ASSIGN_OR_RETURN(const std::shared_ptr<const Experiment> exp, jobs_->ExperimentOf(id));
  const Experiment& e = *exp;
  int algorithm = -1;
  if (!req.algorithm().empty()) {
    AB_ASSIGN_OR_RETURN(const int a, AlgorithmIndex(e, req.algorithm(), "algorithm"));
    algorithm = a;
  }
  if (req.page_size() < 0) return Invalid("page_size", "negative");
  const int page_size = req.page_size() == 0 ? kDefaultTrialPageSize : req.page_size();
  absl::StatusOr<TrialPage> page = store_->ListTrials(id, algorithm, page_size, req.page_token());
  if (!page.ok()) return RequestError(NotFound(page.status()));
  v1::ListTrialsResponse resp;
  const double T = static_cast<double>(e.horizon());
  for (const TrialSummary& t : page->trials) {
    v1::TrialSummary* s = resp.add_trials();
    s->set_algorithm(t.algorithm >= 0 && t.algorithm < static_cast<int>(e.algorithms().size())
                         ? e.algorithms()[t.algorithm].label
                         : absl::StrCat("#", t.algorithm));
    s->set_trial(t.trial);
    s->set_job_seed(e.seed());
    s->set_digest(Hex(t.digest));
    if (!t.problem.empty()) {  // the row's values are not to be trusted: none is shown
      s->set_outcome(v1::DATA_LOSS);
      s->set_problem(t.problem);
      s->set_failure_step(-1);
      s->set_final_cum_cost(kNaN);
      s->set_final_regret_path(kNaN);
      s->set_final_regret_avg(kNaN);
      s->set_final_x_norm2(kNaN);
      continue;
    }
    s->set_outcome(OutcomeToProto(t.outcome));
    s->set_failure_step(t.failure_step);
    s->set_final_cum_cost(t.final_cost);
    s->set_final_regret_path(t.failure_step >= 0 ? kInf
                                                 : t.final_cost - t.final_comparator_cost);
    const Dynamics& dyn = e.dynamics_of(std::clamp(t.algorithm, 0,
                                                   static_cast<int>(e.algorithms().size()) - 1));
    s->set_final_regret_avg(dyn.time_varying() ? kNaN
                            : t.failure_step >= 0 ? kInf
                                                  : t.final_cost - T * dyn.J_star());
    s->set_final_x_norm2(t.final_x_norm2);
  }
  resp.set_next_page_token(page->next_page_token);
  return resp;
}

absl::StatusOr<v1::Trial> ResultQueries::GetTrial(const v1::GetTrialRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(req.job(), "job"));
  AB_ASSIGN_OR_RETURN(const std::shared_ptr<const Experiment> exp, jobs_->ExperimentOf(id));
  const Experiment& e = *exp;
  AB_ASSIGN_OR_RETURN(const int a, AlgorithmIndex(e, req.algorithm(), "algorithm"));
  if (req.trial() < 0 || req.trial() >= e.trials()) {
    return Invalid("trial", absl::StrCat(req.trial(), " is outside [0, ", e.trials(), ")"));
  }
  absl::StatusOr<TrialResult> r = store_->GetTrial(id, a, req.trial());
  if (!r.ok()) return NotFound(r.status());
  v1::Trial out;
  v1::TrialSummary* s = out.mutable_summary();
  s->set_algorithm(req.algorithm());
  s->set_trial(req.trial());
  s->set_job_seed(e.seed());
  s->set_outcome(OutcomeToProto(r->outcome));
  s->set_failure_step(r->failure_step);
  s->set_digest(Hex(r->digest));
  const std::vector<int64_t>& steps = e.checkpoints();
  const size_t k = r->cum_cost.size();
  if (k > 0) {
    const size_t last = k - 1;
    s->set_final_cum_cost(r->cum_cost[last]);
    s->set_final_regret_path(MetricValue(e, *r, Metric::kRegretPath, last));
    s->set_final_regret_avg(e.dynamics_of(a).time_varying()
                                ? kNaN
                                : MetricValue(e, *r, Metric::kRegretAvg, last));
    s->set_final_x_norm2(r->x_norm2[last]);
    if (last < r->counters.size()) SetCounters(r->counters[last], s->mutable_counters());
  }
  out.mutable_steps()->Add(steps.begin(), steps.begin() + std::min(k, steps.size()));
  out.mutable_cum_cost()->Add(r->cum_cost.begin(), r->cum_cost.end());
  out.mutable_cum_comparator_cost()->Add(r->cum_comparator_cost.begin(),
                                         r->cum_comparator_cost.end());
  out.mutable_x_norm2()->Add(r->x_norm2.begin(), r->x_norm2.end());
  out.mutable_x_norminf()->Add(r->x_norminf.begin(), r->x_norminf.end());
  out.mutable_u_norm2()->Add(r->u_norm2.begin(), r->u_norm2.end());
  for (const Counters& c : r->counters) SetCounters(c, out.add_counters());
  return out;
}

absl::StatusOr<v1::CompareResponse> ResultQueries::Compare(const v1::CompareRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(req.job(), "job"));
  AB_ASSIGN_OR_RETURN(const std::shared_ptr<const Experiment> exp, jobs_->ExperimentOf(id));
  const Experiment& e = *exp;
  AB_ASSIGN_OR_RETURN(const int a, AlgorithmIndex(e, req.algorithm_a(), "algorithm_a"));
  AB_ASSIGN_OR_RETURN(const int b, AlgorithmIndex(e, req.algorithm_b(), "algorithm_b"));
  if (a == b) return Invalid("algorithm_b", "compare two different algorithms");
  if (!v1::Metric_IsValid(req.metric())) return Invalid("metric", "unknown metric");
  const Metric metric = MetricFromProto(req.metric());
  if (metric == Metric::kRegretAvg &&
      (e.dynamics_of(a).time_varying() || e.dynamics_of(b).time_varying())) {
    return Invalid("metric", "regret_avg is not defined when A_t varies; use regret_path");
  }
  const std::vector<int64_t>& grid = e.checkpoints();
  const int64_t at = req.at() == 0 ? e.horizon() : req.at();
  const auto it = std::lower_bound(grid.begin(), grid.end(), at);
  if (it == grid.end() || *it != at) {
    return Invalid("at", absl::StrCat("step ", at, " is not a checkpoint"));
  }
  const size_t column = static_cast<size_t>(it - grid.begin());
  const double level = req.ci_level() == 0.0 ? kDefaultCiLevel : req.ci_level();
  if (!(level > 0.0 && level < 1.0)) {
    return Invalid("ci_level", absl::StrCat(level, " is outside (0, 1)"));
  }
  const int resamples = req.resamples() == 0 ? kDefaultResamples : req.resamples();
  if (resamples < 1 || resamples > kMaxResamples) {
    return Invalid("resamples", absl::StrCat(resamples, " is outside [1, ", kMaxResamples, "]"));
  }
  const uint64_t seed = req.bootstrap_seed() == 0 ? 1 : req.bootstrap_seed();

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
  v1::CompareResponse resp;
  resp.set_job(JobName(id));
  resp.set_algorithm_a(req.algorithm_a());
  resp.set_algorithm_b(req.algorithm_b());
  resp.set_metric(MetricToProto(metric));
  resp.set_at(at);
  resp.set_pairs(static_cast<int64_t>(d.size()));
  resp.set_ci_level(level);
  resp.set_resamples(resamples);
  resp.set_bootstrap_seed(seed);
  resp.set_a_lower(a_lower);
  resp.set_b_lower(b_lower);
  resp.set_damaged_a(static_cast<int64_t>(damaged_a.size()));
  resp.set_damaged_b(static_cast<int64_t>(damaged_b.size()));
  for (const auto& [label, list] : {std::pair{&req.algorithm_a(), &damaged_a},
                                    std::pair{&req.algorithm_b(), &damaged_b}}) {
    if (list->empty()) continue;
    std::vector<int64_t> trials;
    for (const DamagedTrial& damage : *list) trials.push_back(damage.trial);
    resp.add_warnings(DamageWarning(id, *label, trials));
  }
  if (d.empty()) {
    return WithReason(absl::FailedPreconditionError(absl::StrCat(
                          "no trial index is stored for both \"", req.algorithm_a(), "\" and \"",
                          req.algorithm_b(), "\" yet")),
                      kReasonFailedPrecondition);
  }
  auto median = [](std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return stats::QuantileSorted(v, 0.5);
  };
  resp.set_median_a(median(va));
  resp.set_median_b(median(vb));
  resp.set_median_difference(median(d));
  const stats::Interval ci = stats::BootstrapMedianCi(d, level, resamples, seed);
  resp.set_ci_lo(ci.lo);
  resp.set_ci_hi(ci.hi);
  const stats::TestResult w = stats::WilcoxonSignedRank(d);
  resp.set_wilcoxon_statistic(w.statistic);
  resp.set_p_value(w.p_value);
  resp.set_nonzero_pairs(w.n);
  return resp;
}

}  // namespace alicebench
