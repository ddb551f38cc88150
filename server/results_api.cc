#include "server/results_api.h"

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/errors.h"
#include "server/job_api.h"
#include "server/report_info.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

// Defaults of the API (service.proto documents them).
constexpr double kDefaultCiLevel = 0.95;
constexpr int kDefaultResamples = 2000;
constexpr uint64_t kDefaultBootstrapSeed = 1;
constexpr int kDefaultTrialPageSize = 100;
// One GetCurves response carries quantiles x steps x algorithms doubles; these bound it.
constexpr int kMaxQuantiles = 101;

void SetCounters(const Counters& c, v1::Counters* out) {
  out->set_solver_calls(c.solver_calls);
  out->set_infeasible_steps(c.infeasible_steps);
  out->set_max_iter_steps(c.max_iter_steps);
  out->set_deadband_steps(c.deadband_steps);
  out->set_fallbacks(c.fallbacks);
  out->set_epochs(c.epochs);
}

std::string Hex(uint64_t v) { return absl::StrFormat("%016x", v); }

void SetSummary(const TrialRow& row, v1::TrialSummary* s) {
  s->set_algorithm(row.algorithm);
  s->set_trial(row.trial);
  s->set_job_seed(row.job_seed);
  s->set_outcome(row.outcome ? OutcomeToProto(*row.outcome) : v1::DATA_LOSS);
  s->set_problem(row.problem);
  s->set_failure_step(row.failure_step);
  s->set_final_cum_cost(row.final_cum_cost);
  s->set_final_regret_path(row.final_regret_path);
  s->set_final_regret_avg(row.final_regret_avg);
  s->set_final_x_norm2(row.final_x_norm2);
  if (row.counters) SetCounters(*row.counters, s->mutable_counters());
  s->set_digest(Hex(row.digest));
}

}  // namespace

Metric MetricFromProto(v1::Metric m) {
  switch (m) {
    case v1::REGRET_AVG:
      return Metric::kRegretAvg;
    case v1::CUM_COST:
      return Metric::kCumCost;
    case v1::STATE_NORM2:
      return Metric::kStateNorm2;
    case v1::STATE_NORM_INF:
      return Metric::kStateNormInf;
    case v1::INPUT_NORM2:
      return Metric::kInputNorm2;
    default:
      return Metric::kRegretPath;
  }
}

v1::Metric MetricToProto(Metric m) {
  switch (m) {
    case Metric::kRegretPath:
      return v1::REGRET_PATH;
    case Metric::kRegretAvg:
      return v1::REGRET_AVG;
    case Metric::kCumCost:
      return v1::CUM_COST;
    case Metric::kStateNorm2:
      return v1::STATE_NORM2;
    case Metric::kStateNormInf:
      return v1::STATE_NORM_INF;
    case Metric::kInputNorm2:
      return v1::INPUT_NORM2;
  }
  return v1::REGRET_PATH;
}

v1::Outcome OutcomeToProto(Outcome o) {
  switch (o) {
    case Outcome::kOk:
      return v1::OK;
    case Outcome::kDiverged:
      return v1::DIVERGED;
    case Outcome::kAlgorithmFailed:
      return v1::ALGORITHM_FAILED;
  }
  return v1::OUTCOME_UNSPECIFIED;
}

namespace results_api {

absl::StatusOr<v1::GetCurvesResponse> GetCurves(ResultQueries& queries,
                                                const v1::GetCurvesRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(req.job(), "job"));
  AB_ASSIGN_OR_RETURN(const JobResults job, queries.Open(id));
  if (!v1::Metric_IsValid(req.metric())) return InvalidRequestField("metric", "unknown metric");
  CurvesQuery q;
  CurveRequest& creq = q.curve;
  creq.metric = MetricFromProto(req.metric());
  if (req.quantiles_size() > kMaxQuantiles) {
    return InvalidRequestField(
        "quantiles", absl::StrCat(req.quantiles_size(), " quantiles; at most ", kMaxQuantiles));
  }
  if (req.quantiles_size() > 0) {
    creq.quantiles.assign(req.quantiles().begin(), req.quantiles().end());
  }
  creq.at.assign(req.at().begin(), req.at().end());
  creq.ci_level = req.ci_level() == 0.0 ? kDefaultCiLevel : req.ci_level();
  for (int i = 0; i < req.algorithms_size(); ++i) {
    AB_ASSIGN_OR_RETURN(const int a,
                        job.Algorithm(req.algorithms(i), absl::StrCat("algorithms[", i, "]")));
    q.algorithms.push_back(a);
  }
  AB_ASSIGN_OR_RETURN(const CurvesResult r, queries.Curves(job, q));

  v1::GetCurvesResponse resp;
  resp.set_job(JobName(id));
  resp.set_job_state(ApiState(r.state));
  resp.set_metric(MetricToProto(creq.metric));
  resp.set_convention(ConventionToProto(r.convention));
  resp.set_ci_level(creq.ci_level);
  resp.set_j_star(r.j_star);
  for (const AlgorithmCurveResult& c : r.curves) {
    v1::AlgorithmCurve* out = resp.add_curves();
    CurveToProto(c.curve, creq.quantiles, out);
    if (!c.damaged_trials.empty()) {
      out->mutable_outcomes()->set_data_loss(static_cast<int64_t>(c.damaged_trials.size()));
      out->mutable_damaged_trials()->Add(c.damaged_trials.begin(), c.damaged_trials.end());
    }
  }
  for (const std::string& w : r.warnings) resp.add_warnings(w);
  return resp;
}

absl::StatusOr<v1::ListTrialsResponse> ListTrials(ResultQueries& queries,
                                                  const v1::ListTrialsRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(req.job(), "job"));
  AB_ASSIGN_OR_RETURN(const JobResults job, queries.Open(id));
  TrialsQuery q;
  if (!req.algorithm().empty()) {
    AB_ASSIGN_OR_RETURN(q.algorithm, job.Algorithm(req.algorithm(), "algorithm"));
  }
  if (req.page_size() < 0) return InvalidRequestField("page_size", "negative");
  q.page_size = req.page_size() == 0 ? kDefaultTrialPageSize : req.page_size();
  q.page_token = req.page_token();
  AB_ASSIGN_OR_RETURN(const TrialsPage page, queries.Trials(job, q));
  v1::ListTrialsResponse resp;
  for (const TrialRow& row : page.trials) SetSummary(row, resp.add_trials());
  resp.set_next_page_token(page.next_page_token);
  return resp;
}

absl::StatusOr<v1::Trial> GetTrial(ResultQueries& queries, const v1::GetTrialRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(req.job(), "job"));
  AB_ASSIGN_OR_RETURN(const JobResults job, queries.Open(id));
  TrialQuery q;
  AB_ASSIGN_OR_RETURN(q.algorithm, job.Algorithm(req.algorithm(), "algorithm"));
  q.trial = req.trial();
  AB_ASSIGN_OR_RETURN(const TrialDetail t, queries.Trial(job, q));
  v1::Trial out;
  SetSummary(t.summary, out.mutable_summary());
  const TrialResult& r = t.result;
  out.mutable_steps()->Add(t.steps.begin(), t.steps.end());
  out.mutable_cum_cost()->Add(r.cum_cost.begin(), r.cum_cost.end());
  out.mutable_cum_comparator_cost()->Add(r.cum_comparator_cost.begin(),
                                         r.cum_comparator_cost.end());
  out.mutable_x_norm2()->Add(r.x_norm2.begin(), r.x_norm2.end());
  out.mutable_x_norminf()->Add(r.x_norminf.begin(), r.x_norminf.end());
  out.mutable_u_norm2()->Add(r.u_norm2.begin(), r.u_norm2.end());
  for (const Counters& c : r.counters) SetCounters(c, out.add_counters());
  return out;
}

absl::StatusOr<v1::CompareResponse> Compare(ResultQueries& queries, const v1::CompareRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(req.job(), "job"));
  AB_ASSIGN_OR_RETURN(const JobResults job, queries.Open(id));
  CompareQuery q;
  AB_ASSIGN_OR_RETURN(q.algorithm_a, job.Algorithm(req.algorithm_a(), "algorithm_a"));
  AB_ASSIGN_OR_RETURN(q.algorithm_b, job.Algorithm(req.algorithm_b(), "algorithm_b"));
  if (q.algorithm_a == q.algorithm_b) {
    return InvalidRequestField("algorithm_b", "compare two different algorithms");
  }
  if (!v1::Metric_IsValid(req.metric())) return InvalidRequestField("metric", "unknown metric");
  q.metric = MetricFromProto(req.metric());
  if (req.at() != 0) q.at = req.at();
  q.ci_level = req.ci_level() == 0.0 ? kDefaultCiLevel : req.ci_level();
  q.resamples = req.resamples() == 0 ? kDefaultResamples : req.resamples();
  q.bootstrap_seed = req.bootstrap_seed() == 0 ? kDefaultBootstrapSeed : req.bootstrap_seed();
  AB_ASSIGN_OR_RETURN(const Comparison c, queries.Compare(job, q));

  v1::CompareResponse resp;
  resp.set_job(JobName(id));
  resp.set_algorithm_a(req.algorithm_a());
  resp.set_algorithm_b(req.algorithm_b());
  resp.set_metric(MetricToProto(q.metric));
  resp.set_at(c.at);
  resp.set_pairs(c.pairs);
  resp.set_ci_level(q.ci_level);
  resp.set_resamples(q.resamples);
  resp.set_bootstrap_seed(q.bootstrap_seed);
  resp.set_a_lower(c.a_lower);
  resp.set_b_lower(c.b_lower);
  resp.set_damaged_a(c.damaged_a);
  resp.set_damaged_b(c.damaged_b);
  for (const std::string& w : c.warnings) resp.add_warnings(w);
  resp.set_median_a(c.median_a);
  resp.set_median_b(c.median_b);
  resp.set_median_difference(c.median_difference);
  resp.set_ci_lo(c.ci_lo);
  resp.set_ci_hi(c.ci_hi);
  resp.set_wilcoxon_statistic(c.wilcoxon_statistic);
  resp.set_p_value(c.p_value);
  resp.set_nonzero_pairs(c.nonzero_pairs);
  return resp;
}

}  // namespace results_api

}  // namespace alicebench
