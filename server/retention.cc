#include "server/retention.h"

#include <algorithm>
#include <map>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "server/compacted.h"
#include "server/errors.h"
#include "server/trial_codec.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

constexpr Metric kMetrics[] = {Metric::kRegretPath, Metric::kRegretAvg,    Metric::kCumCost,
                               Metric::kStateNorm2, Metric::kStateNormInf, Metric::kInputNorm2};

// The series the materialised curves and cell values read: all but the counters.
constexpr uint32_t kSeriesFields = kAllTrialFields & ~kFieldCounters;

// Pages of suites and runs read at a time.
constexpr int kPageSize = 100;

// The compacted forms of one SUCCEEDED job whose spec has `cells` (the cells of its suite's
// spec), built from its stored trials one algorithm at a time (each algorithm's series are in
// memory only while its curves are computed). FailedPrecondition when a trial is damaged: its
// values are unknown (admin repair recomputes it first).
absl::StatusOr<Store::JobCompaction> BuildCompaction(Store* store, const std::string& job_id,
                                                     const Experiment& e,
                                                     const std::vector<CellRecord>& cells) {
  Store::JobCompaction out;
  const CurveRequest req = MaterialisedCurveRequest();
  const std::vector<int64_t>& grid = e.checkpoints();
  for (int a = 0; a < static_cast<int>(e.algorithms().size()); ++a) {
    std::vector<DamagedTrial> damaged;
    AB_ASSIGN_OR_RETURN(const std::vector<TrialResult> trials,
                        store->LoadResults(job_id, a, kSeriesFields, &damaged));
    if (!damaged.empty()) {
      return absl::FailedPreconditionError(
          absl::StrCat(damaged.size(), " damaged trials of algorithm \"", e.algorithms()[a].label,
                       "\" (admin repair recomputes them first)"));
    }
    for (Metric m : kMetrics) {
      CurveRequest r = req;
      r.metric = m;
      absl::StatusOr<std::vector<AlgorithmCurve>> curves = ComputeCurves(e, trials, r);
      // regret_avg where A_t varies: GetCurves refuses it before it reads a curve.
      if (!curves.ok()) continue;
      out.curves.push_back({a, MetricName(m), EncodeCurve((*curves)[a], r)});
    }
    std::set<int64_t> steps;
    for (const CellRecord& cell : cells) {
      if (cell.algorithm == e.algorithms()[a].label) steps.insert(cell.checkpoint);
    }
    for (int64_t step : steps) {
      const auto it = std::lower_bound(grid.begin(), grid.end(), step);
      if (it == grid.end() || *it != step) continue;  // no checkpoint: CompareRuns refuses it
      out.cells.push_back({a, step, EncodeCellValues(CellValuesOf(trials, it - grid.begin()))});
    }
  }
  return out;
}

// What a job's rows would hold once compacted (Store::JobBytes of the result).
int64_t CompactedBytes(const Store::JobCompaction& c, int64_t rows) {
  int64_t bytes = rows * Store::kResultRowBytes;
  for (const auto& curve : c.curves) bytes += static_cast<int64_t>(curve.blob.size());
  for (const auto& cell : c.cells) bytes += static_cast<int64_t>(cell.blob.size());
  return bytes;
}

// One job of a run that retention compacts: into *run (counts, bytes, or why it stays whole).
absl::Status CompactRunJob(Store* store, JobManager* jobs, const std::string& job_id,
                           const std::vector<CellRecord>& cells, bool dry_run, RunRetention* run) {
  absl::StatusOr<JobRecord> job = store->GetJob(job_id);
  if (!job.ok()) {
    if (job.status().code() != absl::StatusCode::kNotFound) return job.status();
    run->skipped.push_back(absl::StrCat("job ", job_id, ": deleted"));
    return absl::OkStatus();
  }
  ++run->jobs;
  AB_ASSIGN_OR_RETURN(const int64_t before, store->JobBytes(job_id));
  run->bytes_before += before;
  AB_ASSIGN_OR_RETURN(const std::optional<Store::CompactionInfo> done,
                      store->GetCompaction(job_id));
  if (done) {
    run->bytes_after += before;
    return absl::OkStatus();
  }
  if (job->state != JobState::kSucceeded) {
    run->bytes_after += before;
    run->skipped.push_back(
        absl::StrCat("job ", job_id, ": ", JobStateName(job->state), ", not SUCCEEDED"));
    return absl::OkStatus();
  }
  AB_ASSIGN_OR_RETURN(const std::shared_ptr<const Experiment> e, jobs->ExperimentOf(job_id));
  absl::StatusOr<Store::JobCompaction> compaction = BuildCompaction(store, job_id, *e, cells);
  if (!compaction.ok()) {
    if (compaction.status().code() != absl::StatusCode::kFailedPrecondition) {
      return compaction.status();
    }
    run->bytes_after += before;
    run->skipped.push_back(absl::StrCat("job ", job_id, ": ", compaction.status().message()));
    return absl::OkStatus();
  }
  if (dry_run) {
    using Counts = std::map<int, int64_t>;  // algorithm -> stored trials
    AB_ASSIGN_OR_RETURN(const Counts counts, store->CountResults(job_id));
    int64_t rows = 0;
    for (const auto& [algorithm, n] : counts) rows += n;
    run->bytes_after += CompactedBytes(*compaction, rows);
    ++run->jobs_compacted;
    return absl::OkStatus();
  }
  bool compacted = false;
  AB_ASSIGN_OR_RETURN(const Store::CompactionInfo info,
                      store->CompactJob(job_id, *compaction, &compacted));
  jobs->DropFinishedResults(job_id);
  run->bytes_after += info.bytes_after;
  if (compacted) ++run->jobs_compacted;
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<RetentionReport> ApplyRetention(
    Store* store, RegressStore* regress, JobManager* jobs, const RetentionQuery& q,
    const std::function<void(const RunRetention&)>& progress) {
  if (q.keep_runs < 0) return InvalidRequestField("keep_runs", "negative");
  std::vector<std::string> suites;
  if (!q.suite.empty()) {
    suites.push_back(q.suite);
  } else {
    std::string token;
    do {
      AB_ASSIGN_OR_RETURN(const SuitePage page, regress->ListSuites(kPageSize, token));
      for (const SuiteRecord& s : page.suites) suites.push_back(s.name);
      token = page.next_page_token;
    } while (!token.empty());
  }
  RetentionReport out;
  AB_ASSIGN_OR_RETURN(out.file_before, store->DatabaseBytes());
  for (const std::string& name : suites) {
    absl::StatusOr<SuiteRecord> suite = regress->GetSuite(name);
    if (!suite.ok()) {
      if (suite.status().code() != absl::StatusCode::kNotFound) return suite.status();
      return WithField(WithReason(suite.status(), kReasonNotFound), "suite");
    }
    std::vector<RunRecord> runs;  // newest first
    std::string token;
    do {
      AB_ASSIGN_OR_RETURN(const RunPage page, regress->ListRuns(name, kPageSize, token));
      runs.insert(runs.end(), page.runs.begin(), page.runs.end());
      token = page.next_page_token;
    } while (!token.empty());
    for (size_t i = 0; i < runs.size(); ++i) {
      const RunRecord& r = runs[i];
      RunRetention& run = out.runs.emplace_back();
      run.run_id = r.id;
      run.suite = name;
      run.slot = r.slot;
      AB_ASSIGN_OR_RETURN(const std::vector<BlessingRecord> blessings, regress->Blessings(r.id));
      const bool kept = i < static_cast<size_t>(q.keep_runs) || !blessings.empty();
      for (size_t spec = 0; spec < r.job_ids.size(); ++spec) {
        const std::string& job_id = r.job_ids[spec];
        if (job_id.empty()) continue;
        if (kept) {
          absl::StatusOr<int64_t> bytes = store->JobBytes(job_id);
          if (!bytes.ok() && bytes.status().code() != absl::StatusCode::kNotFound) {
            return bytes.status();
          }
          if (!bytes.ok()) continue;  // deleted
          ++run.jobs;
          run.bytes_before += *bytes;
          run.bytes_after += *bytes;
          continue;
        }
        std::vector<CellRecord> cells;
        for (const CellRecord& c : suite->cells) {
          if (c.spec == suite->specs[spec].name) cells.push_back(c);
        }
        AB_RETURN_IF_ERROR(CompactRunJob(store, jobs, job_id, cells, q.dry_run, &run));
      }
      if (kept) {
        run.action = i < static_cast<size_t>(q.keep_runs) ? "recent" : "blessed";
      } else if (!run.skipped.empty()) {
        run.action = run.jobs_compacted > 0 ? "partly compacted" : "left whole";
      } else if (run.jobs_compacted == 0) {
        run.action = "already compacted";
      } else {
        run.action = q.dry_run ? "would compact" : "compacted";
      }
      out.bytes_before += run.bytes_before;
      out.bytes_after += run.bytes_after;
      if (progress) progress(run);
    }
  }
  if (!q.dry_run) {
    AB_ASSIGN_OR_RETURN(out.reclaimed_bytes, store->ReclaimFreePages());
  }
  AB_ASSIGN_OR_RETURN(out.file_after, store->DatabaseBytes());
  return out;
}

}  // namespace alicebench
