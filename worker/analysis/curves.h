// Quantile curves across trials from trial results: one code path for the local runner and
// the server's GetCurves.
#ifndef ALICEBENCH_WORKER_ANALYSIS_CURVES_H_
#define ALICEBENCH_WORKER_ANALYSIS_CURVES_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "worker/experiment/experiment.h"
#include "worker/model/trial.h"

namespace alicebench {

enum class Metric {
  kRegretPath,    // R_path(k) = cum cost - cum comparator cost (pathwise)
  kRegretAvg,     // R_avg(k) = cum cost - k J* (Dean's); undefined when A_t varies
  kCumCost,
  kStateNorm2,    // ||x_k||_2
  kStateNormInf,  // ||x_k||_inf
  kInputNorm2,    // ||u_{k-1}||_2
};
const char* MetricName(Metric m);              // "regret_path", "regret_avg", ...
bool ParseMetric(const std::string& s, Metric* m);

// The metric at checkpoint index i of one trial (+inf from the failure step on).
double MetricValue(const Experiment& e, const TrialResult& r, Metric metric, size_t i);

struct CurveRequest {
  Metric metric = Metric::kRegretPath;
  std::vector<double> quantiles = {0.25, 0.5, 0.75};
  std::vector<int64_t> at;  // steps to report, each a checkpoint; empty = every checkpoint
  double ci_level = 0.95;   // binomial order-statistic CI of the median
};

struct OutcomeCounts {
  int64_t ok = 0, diverged = 0, algorithm_failed = 0;
};

struct AlgorithmCurve {
  std::string label;
  v1::InformationContract contract;
  int64_t trials = 0;  // trials present in the results
  OutcomeCounts outcomes;
  std::vector<int64_t> steps;
  std::vector<std::vector<double>> quantiles;  // [quantile index][step index]
  std::vector<double> median_lo, median_hi;    // CI of the median at each step
};

// `results` may hold any subset of (algorithm, trial) pairs (a job still running or
// cancelled); each algorithm's curve is over the trials it has. InvalidArgument for a quantile
// outside [0, 1], a step that is not a checkpoint, or R_avg with time-varying A.
absl::StatusOr<std::vector<AlgorithmCurve>> ComputeCurves(const Experiment& e,
                                                          const std::vector<TrialResult>& results,
                                                          const CurveRequest& req);
// The same over results held elsewhere (the server's cache of a finished job); messages index
// `results` as above.
absl::StatusOr<std::vector<AlgorithmCurve>> ComputeCurves(
    const Experiment& e, const std::vector<const TrialResult*>& results, const CurveRequest& req);

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_ANALYSIS_CURVES_H_
