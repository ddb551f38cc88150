#include "server/report_info.h"

#include <string>
#include <utility>

#include "server/job_api.h"
#include "worker/common/status_macros.h"

namespace alicebench {

v1::Cost::Convention ConventionToProto(Convention c) {
  return c == Convention::kAlice ? v1::Cost::ALICE : v1::Cost::DEAN;
}

void FillReportInfo(const Experiment& e, v1::ReportInfo* info) {
  info->set_name(e.spec().name());
  info->set_description(e.spec().description());
  info->set_horizon(e.horizon());
  info->set_trials(e.trials());
  info->set_seed(e.seed());
  info->set_n(e.n());
  info->set_m(e.m());
  info->set_convention(ConventionToProto(e.convention()));
  info->mutable_checkpoints()->Add(e.checkpoints().begin(), e.checkpoints().end());
  for (int a = 0; a < static_cast<int>(e.algorithms().size()); ++a) {
    const AlgorithmSlot& slot = e.algorithms()[a];
    const Dynamics& d = e.dynamics_of(a);
    v1::AlgorithmReportInfo* out = info->add_algorithms();
    out->set_label(slot.label);
    *out->mutable_contract() = slot.contract;
    out->set_time_varying(d.time_varying());
    out->set_j_star(d.J_star());
    out->set_own_schedule(slot.dynamics != 0);
  }
}

absl::StatusOr<v1::Job> WithReportInfo(JobManager& jobs, v1::JobView view,
                                       absl::StatusOr<v1::Job> job) {
  if (!job.ok() || view != v1::REPORT) return job;
  AB_ASSIGN_OR_RETURN(std::string id, JobIdFromName(job->name(), "name"));
  AB_ASSIGN_OR_RETURN(std::shared_ptr<const Experiment> e, jobs.ExperimentOf(id));
  FillReportInfo(*e, job->mutable_report());
  return job;
}

void CurveToProto(const AlgorithmCurve& c, const std::vector<double>& quantiles,
                  v1::AlgorithmCurve* out) {
  out->set_label(c.label);
  *out->mutable_contract() = c.contract;
  out->set_trials(c.trials);
  out->mutable_outcomes()->set_ok(c.outcomes.ok);
  out->mutable_outcomes()->set_diverged(c.outcomes.diverged);
  out->mutable_outcomes()->set_algorithm_failed(c.outcomes.algorithm_failed);
  out->mutable_steps()->Add(c.steps.begin(), c.steps.end());
  for (size_t q = 0; q < quantiles.size(); ++q) {
    v1::QuantileSeries* s = out->add_quantiles();
    s->set_q(quantiles[q]);
    s->mutable_values()->Add(c.quantiles[q].begin(), c.quantiles[q].end());
  }
  out->mutable_median_lo()->Add(c.median_lo.begin(), c.median_lo.end());
  out->mutable_median_hi()->Add(c.median_hi.begin(), c.median_hi.end());
}

}  // namespace alicebench
