// Report writers for the CLI: the summary table, curves as CSV and JSON, the two-panel figure
// (through gnuplot), and the per-step dump of one trial. The table and the JSON state the cost
// convention and each algorithm's information contract; every CSV row and the figure (title
// and key) state the convention and which algorithms are oracle-informed. So a number never
// travels without what it means (SPEC section 2).
#ifndef ALICEBENCH_CLIENT_REPORT_H_
#define ALICEBENCH_CLIENT_REPORT_H_

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "worker/controllers/controller.h"
#include "worker/analysis/curves.h"
#include "worker/experiment/experiment.h"
#include "worker/model/trial.h"

namespace alicebench {

// The curves of one metric, as ComputeCurves returned them for `request`.
struct MetricCurves {
  CurveRequest request;
  std::vector<AlgorithmCurve> curves;
};

// The metrics a report shows: regret_path, regret_avg when every algorithm's A is constant
// (J* defined), state_norm2.
std::vector<Metric> ReportMetrics(const Experiment& e);

// ComputeCurves for each metric with quantiles {0.25, 0.5, 0.75} and the binomial CI of the
// median at `ci_level`, at `at` (empty: every checkpoint).
absl::StatusOr<std::vector<MetricCurves>> ComputeReportCurves(
    const Experiment& e, const std::vector<TrialResult>& results,
    const std::vector<Metric>& metrics, const std::vector<int64_t>& at = {},
    double ci_level = 0.95);

// About six checkpoints for a table: those nearest 10, 50, 100, 200, 500, 1000, 2000, ...
// below T, and T itself; evenly thinned when there are more.
std::vector<int64_t> SummarySteps(const Experiment& e);

// "DEAN" / "ALICE", and the per-step cost each one sums.
const char* ConventionName(Convention c);
const char* ConventionFormula(Convention c);
// What an algorithm is given, e.g. "B, sigma, cost; ORACLE: A": every field, oracle ones named.
std::string ContractSummary(const v1::InformationContract& c);
// True when the contract includes the true A or the true estimation error.
bool OracleInformed(const v1::InformationContract& c);

// Per algorithm: its contract, J*, outcome counts, and median [q25, q75] of each metric in
// `curves` at SummarySteps(e) (the rows the curves have), in aligned plain-text columns.
void PrintSummaryTable(std::ostream& os, const Experiment& e,
                       const std::vector<MetricCurves>& curves);

// Tidy long format, one row per (algorithm, metric, step), a header line first:
// algorithm,metric,step,trials,<one column per quantile: q25,median,q75,...>,median_lo,
// median_hi,ci_level,convention (ALICE or DEAN),oracle_informed (1 when the contract includes
// the true A or the true estimation error, else 0). Full precision (%.17g); +inf is "inf",
// undefined is "nan"; labels are quoted per RFC 4180 when they need it. A metric that lacks a
// quantile leaves its cell empty.
absl::Status WriteCurvesCsv(std::ostream& os, const Experiment& e,
                            const std::vector<MetricCurves>& curves);

// One JSON document: experiment name, horizon, trials, seed, convention, each algorithm's
// contract, J*, trials and outcome counts, then each metric's curves. JSON has no infinity:
// non-finite numbers are null, and the document says so ("non_finite").
absl::Status WriteCurvesJson(std::ostream& os, const Experiment& e,
                             const std::vector<MetricCurves>& curves);

struct FigureOptions {
  std::string output;                     // ends in .png or .svg
  Metric regret = Metric::kRegretPath;    // left panel; the right one is state_norm2
  bool log_x = false;
  bool log_y = false;  // on each panel whose plotted values are all > 0 (others stay linear)
  int width = 1400, height = 560;         // pixels
  std::string gnuplot = "gnuplot";        // the program, looked up on PATH
};

// Writes <output stem>.gp (a gnuplot script) and <output stem>.dat (its data) next to
// `output` and runs gnuplot on them: per algorithm a median line and a band between the
// lowest and highest quantile requested (the quartiles by default), one colour each, for the
// regret metric and for ||x_k||_2 when `curves` has them (the paper's Figs. 1-2).
// FailedPrecondition when gnuplot is missing, Internal when it fails (its stderr included),
// InvalidArgument for an unknown extension or when no curve can be drawn.
absl::Status RenderFigure(const Experiment& e, const std::vector<MetricCurves>& curves,
                          const FigureOptions& options);

// t, x_1..x_n, u_1..u_m, w_1..w_n, cost, comparator_cost: one line per step, header first,
// full precision (alicebench run --dump-trial).
void WriteTrialCsv(std::ostream& os, const std::vector<StepRecord>& steps);
// A controller's design log (one row per solve, with the solver's status) as CSV (RFC 4180:
// cells with a comma, quote or line break are quoted, quotes doubled).
void WriteDesignLogCsv(std::ostream& os, const Controller::DesignLog& log);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_REPORT_H_
