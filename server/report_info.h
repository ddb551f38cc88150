// What a report prints beside a job's numbers, from the job's Experiment: the API's ReportInfo
// (GetJob with view REPORT) and the curves of GetCurves. So a client labels curves with J*,
// the cost convention and each algorithm's information contract without the engine, and
// `alicebench run --local`, which has the engine, fills the very same messages.
#ifndef ALICEBENCH_SERVER_REPORT_INFO_H_
#define ALICEBENCH_SERVER_REPORT_INFO_H_

#include <vector>

#include "absl/status/statusor.h"
#include "alicebench/v1/service.pb.h"
#include "server/job_manager.h"
#include "worker/analysis/curves.h"
#include "worker/experiment/experiment.h"

namespace alicebench {

// DEAN or ALICE.
v1::Cost::Convention ConventionToProto(Convention c);

// Name, description, horizon, trials, seed, n, m, convention, checkpoints, and per algorithm
// (in the spec's order) its label, contract, J* and whether its A_t varies.
void FillReportInfo(const Experiment& e, v1::ReportInfo* info);

// `job` as GetJob returned it for `view`, with `report` filled from the job's experiment when
// `view` is REPORT (the experiment's error when it cannot be derived).
absl::StatusOr<v1::Job> WithReportInfo(JobManager& jobs, v1::JobView view,
                                       absl::StatusOr<v1::Job> job);

// One curve as GetCurves returns it: label, contract, trials, outcome counts (not data_loss),
// steps, one series per quantile of `quantiles` (the curve's request), the median's CI.
void CurveToProto(const AlgorithmCurve& c, const std::vector<double>& quantiles,
                  v1::AlgorithmCurve* out);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_REPORT_INFO_H_
