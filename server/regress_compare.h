// CompareRuns on internal types: every cell of a suite's run against a baseline run of the same
// suite, each cell's trials loaded from the store and judged by worker/regress/verdict.h
// (CompareCell, then Benjamini-Hochberg across the cells, then the reference-arm rule), and
// each cell's speed from the stored task times (CellSpeed).
// server/regress_api.cc maps the result to the v1 CompareRunsResponse.
#ifndef ALICEBENCH_SERVER_REGRESS_COMPARE_H_
#define ALICEBENCH_SERVER_REGRESS_COMPARE_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/regress_api.h"  // CellKey
#include "server/regress_runs.h"
#include "server/regress_store.h"
#include "server/results.h"
#include "server/store.h"
#include "worker/regress/speed.h"
#include "worker/regress/verdict.h"

namespace alicebench {

// The speed tier of one cell (worker/regress/speed.h), judged apart from its results' verdict:
// the cell's algorithm's CPU time per block as a ratio to the suite's first reference arm in the
// same block, candidate against baseline, over the blocks (first_trial and trials equal) that
// both arms of both runs have a stored time of (Store::LoadTaskTimes).
struct CellSpeed {
  std::string reference_arm;  // the suite's first reference arm; empty when it has none
  // nullopt: UNMEASURED, and `unmeasured` says why (a run without times for the cell, the cell's
  // algorithm is the reference arm, no reference arm, or no block timed in both runs).
  std::optional<regress::SpeedComparison> comparison;
  std::string unmeasured;
};

// One run's speed for a cell's history: the median, over the job's blocks that both arms ran
// whole (the same first trial and number of trials), of CPU(the cell's algorithm) / CPU(the
// suite's first reference arm). nullopt when it cannot be measured, for CellSpeed's reasons (no
// reference arm, the cell's algorithm is it, the job's spec lacks it, no stored times).
absl::StatusOr<std::optional<double>> RunSpeedRatio(Store* store, const SuiteRecord& suite,
                                                    const CellRecord& cell, const std::string& job,
                                                    const Experiment& experiment, int algorithm);

struct RunComparison {
  RunInfo run, baseline;
  SuiteRecord suite;
  std::vector<regress::CellComparison> cells;  // in suite.cells' order
  std::vector<int64_t> damaged_trials;         // per cell: stored trials left out (both runs)
  std::vector<CellSpeed> speed;                // per cell, in suite.cells' order
};

struct RunCompareQuery {
  std::string run;       // the candidate's id
  std::string baseline;  // a run id; empty: the candidate suite's latest blessed run
  // With `baseline` empty, a pinned code version instead: the candidate suite's run of that
  // code version other than the candidate, the latest blessed one, else the latest SUCCEEDED
  // one (FailedPrecondition naming `baseline_code_version` when there is none).
  std::string baseline_code_version;
  int resamples = 2000;
  uint64_t bootstrap_seed = 1;
};

// The candidate's cells, each against the baseline run's cell of the same key (CellKey): the
// baseline may be a run of another suite that has those cells (a candidate spec registered as a
// suite of its own). FailedPrecondition (naming `run` or `baseline`) when a run has not
// succeeded, the baseline's suite lacks one of the cells, or the suite has no blessed run and
// none is given; NotFound naming `run` or `baseline` for an unknown run; the errors of
// CompareCell otherwise.
absl::StatusOr<RunComparison> CompareRunCells(Store* store, RegressStore* regress,
                                              RegressRuns* runs, ResultQueries* results,
                                              const RunCompareQuery& q);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_REGRESS_COMPARE_H_
