// Retention of regression runs (docs/regress.md, Retention): per suite, the newest `keep_runs`
// runs and every run ever blessed keep their full series; every SUCCEEDED job of an older run
// is compacted (Store::CompactJob) to its results rows, its materialised curves and the
// per-trial values at its suite's cells (server/compacted.h), which still answer GetCurves,
// ListTrials, GetCellHistory and CompareRuns with the same numbers. Jobs in no run are never
// touched. Admin.Compact (server/server.cc) is its API.
#ifndef ALICEBENCH_SERVER_RETENTION_H_
#define ALICEBENCH_SERVER_RETENTION_H_

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/job_manager.h"
#include "server/regress_store.h"
#include "server/store.h"

namespace alicebench {

struct RetentionQuery {
  std::string suite;     // empty: every suite
  int keep_runs = 10;    // >= 0 (ServerConfig::regress_keep_runs)
  bool dry_run = false;  // report what would be compacted, change nothing
};

// What retention did (or, in a dry run, would do) with one run.
struct RunRetention {
  std::string run_id, suite, slot;
  // "recent" (one of the newest keep_runs), "blessed", "compacted" (now), "would compact" (dry
  // run), "already compacted" (every job was), or, when some job stays whole (`skipped` says
  // why), "partly compacted" or "left whole".
  std::string action;
  int64_t jobs = 0;                  // jobs of the run found in the store
  int64_t jobs_compacted = 0;        // compacted by this call (or that would be)
  int64_t bytes_before = 0;          // Store::JobBytes of its jobs before this call
  int64_t bytes_after = 0;           // and after it (dry run: what they would be)
  std::vector<std::string> skipped;  // "job J: why it was left whole"
};

struct RetentionReport {
  std::vector<RunRetention> runs;  // suite by suite (registration order), newest run first
  int64_t bytes_before = 0, bytes_after = 0;  // sums over runs
  Store::FileBytes file_before, file_after;   // the database file around the call
  int64_t reclaimed_bytes = 0;                // Store::ReclaimFreePages
};

// Applies the policy above. `progress`, when set, is called with each run once it is decided
// (and compacted). InvalidArgument naming `keep_runs` when negative; NotFound naming `suite`.
// A job that cannot be compacted (damaged trials, not SUCCEEDED) is left whole and named in its
// run's `skipped`; store errors end the call (the jobs compacted so far stay compacted: each is
// its own transaction).
absl::StatusOr<RetentionReport> ApplyRetention(
    Store* store, RegressStore* regress, JobManager* jobs, const RetentionQuery& q,
    const std::function<void(const RunRetention&)>& progress = nullptr);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_RETENTION_H_
