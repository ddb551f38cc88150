// What a compacted job keeps instead of its per-trial series (docs/regress.md, Retention): the
// materialised curves (the default GetCurves answer of every algorithm and metric) and the
// per-trial values at the suite's cells, with their BLOB encodings, and the answers rebuilt
// from them: a curve for a GetCurves request the materialised one covers, and the trials of a
// cell as CompareRuns' verdict reads them. Pure computation over the engine's types: the store
// (server/store.h) keeps the blobs, server/retention.h decides which jobs are compacted.
//
// Exact: every double keeps its 64-bit pattern, so a curve rebuilt from a blob equals the one
// ComputeCurves gave bit for bit, and a cell's trials give the verdict's MetricValue the very
// value the full series gave. Each blob carries a magic, a version, its lengths and a trailing
// FNV-1a checksum; a decode never trusts its input (DataLoss on any damage).
#ifndef ALICEBENCH_SERVER_COMPACTED_H_
#define ALICEBENCH_SERVER_COMPACTED_H_

#include <array>
#include <cstdint>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "server/store.h"
#include "worker/analysis/curves.h"
#include "worker/experiment/experiment.h"
#include "worker/model/trial.h"

namespace alicebench {

// The request whose answer is materialised: CurveRequest's defaults (quantiles 0.25/0.5/0.75,
// the median's CI at 0.95, every checkpoint), which are also GetCurves' defaults.
CurveRequest MaterialisedCurveRequest();

// One algorithm's curve of one metric as ComputeCurves gave it for MaterialisedCurveRequest()
// (the label, contract and steps come from the job's Experiment).
std::string EncodeCurve(const AlgorithmCurve& c, const CurveRequest& req);
struct StoredCurve {
  std::vector<double> levels;  // the quantile levels materialised
  double ci_level = 0.0;
  AlgorithmCurve curve;  // trials, outcomes, quantiles, median_lo/hi at every checkpoint
};
absl::StatusOr<StoredCurve> DecodeCurve(std::string_view blob);

// The answer to `req` from a stored curve of the algorithm `algorithm` of `e`: the columns of
// req.at (every checkpoint when empty) and the quantiles it asks for, each one of the stored
// levels. FailedPrecondition naming the field ("quantiles[i]", "ci_level"), with what is
// materialised, for a request the stored curve does not cover. The request's other checks
// (quantile range, steps, metric) are ComputeCurves' and come first (the caller's).
absl::StatusOr<AlgorithmCurve> CurveFromStored(const Experiment& e, int algorithm,
                                               const StoredCurve& stored, const CurveRequest& req);

// The raw series values of every trial of one algorithm at one checkpoint column: cum_cost,
// cum_comparator_cost, x_norm2, x_norminf, u_norm2 (NaN where a series is shorter).
struct CellValues {
  int64_t column = 0;  // index in the experiment's checkpoint grid
  std::vector<std::pair<int64_t, std::array<double, 5>>> trials;  // (trial index, values)
};
CellValues CellValuesOf(const std::vector<TrialResult>& trials, int64_t column);
std::string EncodeCellValues(const CellValues& v);
absl::StatusOr<CellValues> DecodeCellValues(std::string_view blob);

// The trials of a compacted cell as the verdict (worker/regress/verdict.h) reads them: each
// result row's outcome, failure step and digest (`rows`, Store::ResultRows), with series that
// hold the stored values at `v.column` (and 0 before it), so MetricValue at that column is the
// value the full series gave, for any metric. Only the digest tier and the paired statistics
// at that checkpoint are meaningful: the series are not the trial's, so a first difference
// found in them is not (regress_compare.cc drops it). A row without a stored value is
// DataLoss.
absl::StatusOr<std::vector<TrialResult>> TrialsAtCell(int algorithm, const CellValues& v,
                                                      const std::vector<TrialSummary>& rows);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_COMPACTED_H_
