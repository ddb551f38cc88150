// What `alicebench run` reports from the engine's own structs: with --local, the curves the
// service's GetCurves would return (computed here by the same ComputeCurves and converted by the
// same CurveToProto), so client/report.h and client/figure.h render both paths alike; and the
// per-step dump of one trial (--dump-trial).
#ifndef ALICEBENCH_CLIENT_LOCAL_REPORT_H_
#define ALICEBENCH_CLIENT_LOCAL_REPORT_H_

#include <cstdint>
#include <ostream>
#include <vector>

#include "absl/status/statusor.h"
#include "alicebench/v1/service.pb.h"
#include "worker/controllers/controller.h"
#include "worker/experiment/experiment.h"
#include "worker/model/trial.h"

namespace alicebench {

// ComputeCurves for each metric with quantiles {0.25, 0.5, 0.75} and the binomial CI of the
// median at `ci_level`, at `at` (empty: every checkpoint), as GetCurves responses (metric,
// convention, ci_level, J* and the curves; no job).
absl::StatusOr<std::vector<v1::GetCurvesResponse>> ComputeReportCurves(
    const Experiment& e, const std::vector<TrialResult>& results,
    const std::vector<v1::Metric>& metrics, const std::vector<int64_t>& at = {},
    double ci_level = 0.95);

// t, x_1..x_n, u_1..u_m, w_1..w_n, cost, comparator_cost: one line per step, header first,
// full precision (alicebench run --dump-trial).
void WriteTrialCsv(std::ostream& os, const std::vector<StepRecord>& steps);
// A controller's design log (one row per solve, with the solver's status) as CSV (RFC 4180:
// cells with a comma, quote or line break are quoted, quotes doubled).
void WriteDesignLogCsv(std::ostream& os, const Controller::DesignLog& log);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_LOCAL_REPORT_H_
