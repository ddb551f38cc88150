#include "client/local_report.h"

#include <string>
#include <utility>

#include "client/report.h"
#include "server/report_info.h"
#include "server/results_api.h"
#include "worker/analysis/curves.h"

namespace alicebench {

absl::StatusOr<std::vector<v1::GetCurvesResponse>> ComputeReportCurves(
    const Experiment& e, const std::vector<TrialResult>& results,
    const std::vector<v1::Metric>& metrics, const std::vector<int64_t>& at, double ci_level) {
  std::vector<v1::GetCurvesResponse> out;
  for (v1::Metric m : metrics) {
    CurveRequest req;
    req.metric = MetricFromProto(m);
    req.quantiles = {0.25, 0.5, 0.75};
    req.at = at;
    req.ci_level = ci_level;
    absl::StatusOr<std::vector<AlgorithmCurve>> curves = ComputeCurves(e, results, req);
    if (!curves.ok()) return curves.status();
    v1::GetCurvesResponse r;
    r.set_metric(m);
    r.set_convention(ConventionToProto(e.convention()));
    r.set_ci_level(ci_level);
    r.set_j_star(e.dynamics(0).J_star());
    for (const AlgorithmCurve& c : *curves) CurveToProto(c, req.quantiles, r.add_curves());
    out.push_back(std::move(r));
  }
  return out;
}

void WriteTrialCsv(std::ostream& os, const std::vector<StepRecord>& steps) {
  const size_t n = steps.empty() ? 0 : steps.front().x.size();
  const size_t m = steps.empty() ? 0 : steps.front().u.size();
  const size_t nw = steps.empty() ? 0 : steps.front().w.size();
  os << 't';
  for (size_t i = 1; i <= n; ++i) os << ",x_" << i;
  for (size_t i = 1; i <= m; ++i) os << ",u_" << i;
  for (size_t i = 1; i <= nw; ++i) os << ",w_" << i;
  os << ",cost,comparator_cost\n";
  for (const StepRecord& r : steps) {
    os << r.t;
    // A record shorter than the first is padded with empty cells so columns stay aligned.
    for (size_t i = 0; i < n; ++i) os << ',' << (i < r.x.size() ? FullNumber(r.x[i]) : "");
    for (size_t i = 0; i < m; ++i) os << ',' << (i < r.u.size() ? FullNumber(r.u[i]) : "");
    for (size_t i = 0; i < nw; ++i) os << ',' << (i < r.w.size() ? FullNumber(r.w[i]) : "");
    os << ',' << FullNumber(r.cost) << ',' << FullNumber(r.comparator_cost) << '\n';
  }
}

void WriteDesignLogCsv(std::ostream& os, const Controller::DesignLog& log) {
  for (size_t i = 0; i < log.columns.size(); ++i) os << (i ? "," : "") << CsvField(log.columns[i]);
  os << '\n';
  for (const std::vector<std::string>& row : log.rows) {
    for (size_t i = 0; i < row.size(); ++i) os << (i ? "," : "") << CsvField(row[i]);
    os << '\n';
  }
}

}  // namespace alicebench
