#include "server/regress_compare.h"

#include <algorithm>
#include <memory>
#include <utility>

#include "absl/strings/str_cat.h"
#include "server/compacted.h"
#include "server/errors.h"
#include "server/trial_codec.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

absl::Status Precondition(const std::string& field, const std::string& what) {
  return WithField(WithReason(absl::FailedPreconditionError(absl::StrCat(field, ": ", what)),
                              kReasonFailedPrecondition),
                   field);
}

absl::StatusOr<RunInfo> SucceededRun(RegressRuns* runs, const std::string& id,
                                     const std::string& field) {
  absl::StatusOr<RunInfo> found = runs->GetRun(id);
  if (!found.ok()) {
    if (found.status().code() != absl::StatusCode::kNotFound) return found.status();
    return WithField(WithReason(found.status(), kReasonNotFound), field);
  }
  RunInfo info = *std::move(found);
  if (info.state != JobState::kSucceeded) {
    return Precondition(field, absl::StrCat("run ", id, " is ", JobStateName(info.state),
                                            "; only runs whose every job succeeded compare"));
  }
  return info;
}

// One run's trials of one cell: the job's Experiment and the stored results of the algorithm
// (all series: the first difference is looked for in each), damaged blobs left out and counted.
// Of a compacted job (docs/regress.md, Retention): its rows with the values kept at the cell's
// step (server/compacted.h, TrialsAtCell), which the verdict reads as it reads the series there.
struct CellTrials {
  std::shared_ptr<const Experiment> experiment;
  int algorithm = 0;
  std::vector<TrialResult> results;
  int64_t damaged = 0;
  bool compacted = false;
};

absl::StatusOr<CellTrials> LoadCell(Store* store, ResultQueries* results, const std::string& job,
                                    const std::string& algorithm, int64_t step) {
  CellTrials c;
  AB_ASSIGN_OR_RETURN(const JobResults job_results, results->Open(job));
  c.experiment = job_results.experiment;
  AB_ASSIGN_OR_RETURN(c.algorithm, job_results.Algorithm(algorithm, "cell"));
  if (job_results.compacted) {
    c.compacted = true;
    AB_ASSIGN_OR_RETURN(const std::string blob, store->CompactedCell(job, c.algorithm, step));
    AB_ASSIGN_OR_RETURN(const CellValues values, DecodeCellValues(blob));
    AB_ASSIGN_OR_RETURN(const std::vector<TrialSummary> rows, store->ResultRows(job, c.algorithm));
    AB_ASSIGN_OR_RETURN(c.results, TrialsAtCell(c.algorithm, values, rows));
    return c;
  }
  std::vector<DamagedTrial> damaged;
  AB_ASSIGN_OR_RETURN(c.results, store->LoadResults(job, c.algorithm, kAllTrialFields, &damaged));
  c.damaged = static_cast<int64_t>(damaged.size());
  return c;
}

regress::Side SideOf(const CellTrials& c) {
  regress::Side s;
  s.experiment = c.experiment.get();
  s.algorithm = c.algorithm;
  for (const TrialResult& r : c.results) s.trials.push_back(&r);
  return s;
}

}  // namespace

absl::StatusOr<RunComparison> CompareRunCells(Store* store, RegressStore* regress,
                                              RegressRuns* runs, ResultQueries* results,
                                              const RunCompareQuery& q) {
  RunComparison out;
  AB_ASSIGN_OR_RETURN(out.run, SucceededRun(runs, q.run, "run"));
  std::string baseline_id = q.baseline;
  if (baseline_id.empty()) {
    AB_ASSIGN_OR_RETURN(baseline_id, regress->LatestBlessedRun(out.run.record.suite));
    if (baseline_id.empty()) {
      return Precondition("baseline", absl::StrCat("suite ", out.run.record.suite,
                                                   " has no blessed run: name a baseline run or "
                                                   "bless one (regress bless RUN --reason ...)"));
    }
  }
  AB_ASSIGN_OR_RETURN(out.baseline, SucceededRun(runs, baseline_id, "baseline"));
  AB_ASSIGN_OR_RETURN(out.suite, regress->GetSuite(out.run.record.suite));
  AB_ASSIGN_OR_RETURN(const SuiteRecord baseline_suite,
                      regress->GetSuite(out.baseline.record.suite));
  auto spec_index = [](const SuiteRecord& s, const std::string& name) {
    int i = 0;
    while (s.specs[i].name != name) ++i;  // CreateSuite checked that every cell's spec exists
    return i;
  };

  std::vector<regress::CellThresholds> thresholds;
  std::vector<int> spec_of_cell;
  std::vector<bool> is_reference;
  std::vector<std::string> compacted_side;  // per cell: "candidate", "baseline" or ""
  for (const CellRecord& cell : out.suite.cells) {
    // The baseline's cell of the same key: the same suite, or another suite with that cell
    // (a candidate spec registered as its own suite).
    const std::string key = CellKey(cell);
    const auto base_cell = std::find_if(baseline_suite.cells.begin(), baseline_suite.cells.end(),
                                        [&](const CellRecord& c) { return CellKey(c) == key; });
    if (base_cell == baseline_suite.cells.end()) {
      return Precondition("baseline", absl::StrCat("suite ", baseline_suite.name,
                                                   " of the baseline has no cell ", key));
    }
    const int spec = spec_index(out.suite, cell.spec);
    AB_ASSIGN_OR_RETURN(
        const CellTrials base,
        LoadCell(store, results,
                 out.baseline.jobs[spec_index(baseline_suite, base_cell->spec)].job_id,
                 cell.algorithm, cell.checkpoint));
    AB_ASSIGN_OR_RETURN(const CellTrials cand, LoadCell(store, results, out.run.jobs[spec].job_id,
                                                        cell.algorithm, cell.checkpoint));
    const regress::CellThresholds t{cell.delta, cell.alpha};
    AB_ASSIGN_OR_RETURN(regress::CellComparison c,
                        regress::CompareCell(SideOf(base), SideOf(cand), cell.metric,
                                             cell.checkpoint, t, q.bootstrap_seed, q.resamples));
    // A compacted side has no series to localise a difference in (LoadCell).
    if (base.compacted || cand.compacted) c.first_difference.reset();
    compacted_side.push_back(cand.compacted ? "candidate" : base.compacted ? "baseline" : "");
    out.cells.push_back(std::move(c));
    out.damaged_trials.push_back(base.damaged + cand.damaged);
    thresholds.push_back(t);
    spec_of_cell.push_back(spec);
    is_reference.push_back(std::find(out.suite.reference_arms.begin(),
                                     out.suite.reference_arms.end(),
                                     cell.algorithm) != out.suite.reference_arms.end());
  }
  regress::AdjustAcrossCells(&out.cells, thresholds);
  regress::ApplyReferenceArms(
      &out.cells, spec_of_cell, is_reference,
      out.run.record.platform_digest == out.baseline.record.platform_digest);
  for (size_t i = 0; i < out.cells.size(); ++i) {
    if (compacted_side[i].empty() || out.cells[i].changed_trials.empty()) continue;
    absl::StrAppend(&out.cells[i].reason, "; the first difference is not localised: the ",
                    compacted_side[i],
                    "'s job is compacted (retention keeps no series of an old run)");
  }
  return out;
}

}  // namespace alicebench
