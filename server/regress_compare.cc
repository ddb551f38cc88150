#include "server/regress_compare.h"

#include <algorithm>
#include <map>
#include <memory>
#include <utility>
#include <vector>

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

// One run's stored task times of one algorithm, by first trial.
absl::StatusOr<std::map<int64_t, TaskTime>> TimesByBlock(Store* store, const std::string& job,
                                                         int algorithm) {
  AB_ASSIGN_OR_RETURN(const std::vector<TaskTime> times, store->LoadTaskTimes(job, algorithm));
  std::map<int64_t, TaskTime> out;
  for (const TaskTime& t : times) out.emplace(t.first_trial, t);
  return out;
}

// The speed tier of `cell` (CellSpeed): the cell's algorithm and the suite's first reference
// arm, each run's times of both, matched by block.
absl::StatusOr<CellSpeed> CompareCellSpeed(Store* store, const SuiteRecord& suite,
                                           const CellRecord& cell, const std::string& base_job,
                                           const CellTrials& base, const std::string& cand_job,
                                           const CellTrials& cand) {
  CellSpeed out;
  if (suite.reference_arms.empty()) {
    out.unmeasured = "the suite has no reference arm to divide the times by";
    return out;
  }
  out.reference_arm = suite.reference_arms[0];
  const std::string& ref = out.reference_arm;
  if (cell.algorithm == ref) {
    out.unmeasured = absl::StrCat(ref,
                                  " is the reference arm: the other cells' times are "
                                  "divided by its own");
    return out;
  }
  struct Run {
    const char* name;
    const std::string& job;
    const CellTrials& trials;
    std::map<int64_t, TaskTime> algorithm, reference;
  };
  Run runs[] = {{"baseline", base_job, base, {}, {}}, {"candidate", cand_job, cand, {}, {}}};
  for (Run& r : runs) {
    const int ref_index = r.trials.experiment->FindAlgorithm(ref);
    if (ref_index < 0) {
      out.unmeasured =
          absl::StrCat("the ", r.name, " run's spec ", cell.spec, " has no reference arm ", ref);
      return out;
    }
    AB_ASSIGN_OR_RETURN(r.algorithm, TimesByBlock(store, r.job, r.trials.algorithm));
    AB_ASSIGN_OR_RETURN(r.reference, TimesByBlock(store, r.job, ref_index));
    if (r.algorithm.empty() || r.reference.empty()) {
      out.unmeasured = absl::StrCat("the ", r.name, " run has no stored task times of ",
                                    r.algorithm.empty() ? cell.algorithm : ref,
                                    " (a job stored before times were kept)");
      return out;
    }
  }
  // The blocks that both arms of both runs ran whole and alike: the same first trial and the
  // same number of trials (a block cut short by a shutdown, or recomputed by a repair, covers
  // other trials and is left out).
  std::vector<double> cpu[2][2];  // [run][0: algorithm, 1: reference], seconds
  for (const auto& [first, t] : runs[1].algorithm) {
    const TaskTime* row[2][2] = {};
    bool everywhere = true;
    for (int r = 0; r < 2 && everywhere; ++r) {
      const auto a = runs[r].algorithm.find(first);
      const auto f = runs[r].reference.find(first);
      everywhere = a != runs[r].algorithm.end() && f != runs[r].reference.end();
      if (everywhere) {
        row[r][0] = &a->second;
        row[r][1] = &f->second;
      }
    }
    if (!everywhere) continue;
    bool alike = true;
    for (int r = 0; r < 2; ++r) {
      for (int k = 0; k < 2; ++k) {
        alike = alike && row[r][k]->trials == t.trials && row[r][k]->cpu_ns > 0;
      }
    }
    if (!alike) continue;
    for (int r = 0; r < 2; ++r) {
      for (int k = 0; k < 2; ++k) {
        cpu[r][k].push_back(1e-9 * static_cast<double>(row[r][k]->cpu_ns));
      }
    }
  }
  if (cpu[0][0].empty()) {
    out.unmeasured =
        absl::StrCat("no block of trials was timed alike in both runs for both ", cell.algorithm,
                     " and ", ref, " (", runs[0].algorithm.size(), " baseline and ",
                     runs[1].algorithm.size(), " candidate blocks of ", cell.algorithm, ")");
    return out;
  }
  const regress::BlockTimes baseline{cpu[0][0], cpu[0][1]};
  const regress::BlockTimes candidate{cpu[1][0], cpu[1][1]};
  AB_ASSIGN_OR_RETURN(out.comparison,
                      regress::CompareSpeed(baseline, candidate, {cell.delta, cell.alpha}));
  return out;
}

}  // namespace

absl::StatusOr<std::optional<double>> RunSpeedRatio(Store* store, const SuiteRecord& suite,
                                                    const CellRecord& cell, const std::string& job,
                                                    const Experiment& experiment, int algorithm) {
  if (suite.reference_arms.empty() || cell.algorithm == suite.reference_arms[0]) {
    return std::nullopt;
  }
  const int ref_index = experiment.FindAlgorithm(suite.reference_arms[0]);
  if (ref_index < 0) return std::nullopt;
  AB_ASSIGN_OR_RETURN(const auto mine, TimesByBlock(store, job, algorithm));
  AB_ASSIGN_OR_RETURN(const auto ref, TimesByBlock(store, job, ref_index));
  std::vector<double> ratios;
  for (const auto& [first, t] : mine) {
    const auto r = ref.find(first);
    if (r == ref.end() || r->second.trials != t.trials || t.cpu_ns <= 0 || r->second.cpu_ns <= 0) {
      continue;
    }
    ratios.push_back(static_cast<double>(t.cpu_ns) / static_cast<double>(r->second.cpu_ns));
  }
  if (ratios.empty()) return std::nullopt;
  std::sort(ratios.begin(), ratios.end());
  const size_t n = ratios.size();
  return n % 2 == 1 ? ratios[n / 2] : 0.5 * (ratios[n / 2 - 1] + ratios[n / 2]);
}

absl::StatusOr<RunComparison> CompareRunCells(Store* store, RegressStore* regress,
                                              RegressRuns* runs, ResultQueries* results,
                                              const RunCompareQuery& q) {
  RunComparison out;
  AB_ASSIGN_OR_RETURN(out.run, SucceededRun(runs, q.run, "run"));
  std::string baseline_id = q.baseline;
  if (baseline_id.empty() && !q.baseline_code_version.empty()) {
    AB_ASSIGN_OR_RETURN(const std::vector<std::string> ids,
                        regress->CodeVersionRuns(out.run.record.suite, q.baseline_code_version));
    for (const std::string& id : ids) {  // blessed first, then newest first
      if (id == out.run.record.id) continue;
      AB_ASSIGN_OR_RETURN(const RunInfo info, runs->GetRun(id));
      if (info.state == JobState::kSucceeded) {
        baseline_id = id;
        break;
      }
    }
    if (baseline_id.empty()) {
      return Precondition(
          "baseline_code_version",
          absl::StrCat("suite ", out.run.record.suite, " has no succeeded run of code version ",
                       q.baseline_code_version, " other than ", q.run));
    }
  } else if (baseline_id.empty()) {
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
    AB_ASSIGN_OR_RETURN(
        CellSpeed speed,
        CompareCellSpeed(store, out.suite, cell,
                         out.baseline.jobs[spec_index(baseline_suite, base_cell->spec)].job_id,
                         base, out.run.jobs[spec].job_id, cand));
    out.speed.push_back(std::move(speed));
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
