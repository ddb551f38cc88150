// Report writers for the CLI: the summary table and curves as CSV and JSON, from what the API
// returns (a job's ReportInfo, GetJob with view REPORT, and GetCurves responses); the figure
// is client/figure.h. The table and the JSON state the cost convention and each algorithm's
// information contract; every CSV row states the convention and whether the algorithm is
// oracle-informed. So a number never travels without what it means (SPEC section 2).
//
// A GetCurvesResponse holds at least one curve (a job has at least one algorithm), and every
// curve's series follow the request's quantiles: CurveQuantiles reads them from the first.
#ifndef ALICEBENCH_CLIENT_REPORT_H_
#define ALICEBENCH_CLIENT_REPORT_H_

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "alicebench/v1/service.pb.h"

namespace alicebench {

// "regret_path", "regret_avg", "cum_cost", "state_norm2", "state_norminf", "input_norm2": the
// CLI's names (METRIC_UNSPECIFIED is regret_path).
const char* MetricName(v1::Metric m);
bool ParseMetric(const std::string& s, v1::Metric* m);

// The metrics a report shows: regret_path, regret_avg when every algorithm's A is constant
// (J* defined), state_norm2.
std::vector<v1::Metric> ReportMetrics(const v1::ReportInfo& info);

// About six checkpoints for a table: those nearest 10, 50, 100, 200, 500, 1000, 2000, ...
// below T, and T itself; evenly thinned when there are more.
std::vector<int64_t> SummarySteps(const v1::ReportInfo& info);

// "DEAN" / "ALICE", and the per-step cost each one sums.
const char* ConventionName(v1::Cost::Convention c);
const char* ConventionFormula(v1::Cost::Convention c);
// What an algorithm is given, e.g. "B, sigma, cost; ORACLE: A": every field, oracle ones named.
std::string ContractSummary(const v1::InformationContract& c);
// True when the contract includes the true A or the true estimation error.
bool OracleInformed(const v1::InformationContract& c);

// The quantiles of a response's series, in order (those of its first curve).
std::vector<double> CurveQuantiles(const v1::GetCurvesResponse& r);
// The index of quantile `p` in CurveQuantiles(r), or -1.
int QuantileIndex(const v1::GetCurvesResponse& r, double p);
// The shortest of %.15g..%.17g that reads back to the same double (0.95, not
// 0.94999999999999996); inf and nan spelled the way strtod and Python read them.
std::string FullNumber(double v);
// A CSV cell (RFC 4180): quoted, quotes doubled, when it holds a comma, quote or line break.
std::string CsvField(const std::string& s);

// Per algorithm: its contract, J*, outcome counts, and median [q25, q75] of each metric in
// `curves` at SummarySteps(info) (the rows the curves have), in aligned plain-text columns.
void PrintSummaryTable(std::ostream& os, const v1::ReportInfo& info,
                       const std::vector<v1::GetCurvesResponse>& curves);

// Tidy long format, one row per (algorithm, metric, step), a header line first:
// algorithm,metric,step,trials,<one column per quantile: q25,median,q75,...>,median_lo,
// median_hi,ci_level,convention (ALICE or DEAN),oracle_informed (1 when the contract includes
// the true A or the true estimation error, else 0). Full precision (%.17g); +inf is "inf",
// undefined is "nan"; labels are quoted per RFC 4180 when they need it. A metric that lacks a
// quantile leaves its cell empty.
absl::Status WriteCurvesCsv(std::ostream& os, const v1::ReportInfo& info,
                            const std::vector<v1::GetCurvesResponse>& curves);

// One JSON document: experiment name, horizon, trials, seed, convention, each algorithm's
// contract, J*, trials and outcome counts, then each metric's curves. JSON has no infinity:
// non-finite numbers are null, and the document says so ("non_finite").
absl::Status WriteCurvesJson(std::ostream& os, const v1::ReportInfo& info,
                             const std::vector<v1::GetCurvesResponse>& curves);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_REPORT_H_
