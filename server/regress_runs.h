// Runs of a regression suite over the job lifecycle: StartRun creates one job per suite spec
// through JobManager (each labelled suite, run, slot and spec), idempotent on (suite, slot);
// GetRun adds up its jobs' states. Internal types; server/regress_api.h maps the v1 API.
#ifndef ALICEBENCH_SERVER_REGRESS_RUNS_H_
#define ALICEBENCH_SERVER_REGRESS_RUNS_H_

#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/job_manager.h"
#include "server/regress_store.h"
#include "server/store.h"

namespace alicebench {

struct RunJobInfo {
  std::string spec;    // the suite spec's name
  std::string job_id;  // "" while not created
  // nullopt: not created yet (job_id empty) or gone (deleted since).
  std::optional<JobState> state;
};

struct RunInfo {
  RunRecord record;
  std::vector<RunJobInfo> jobs;           // in the suite's order
  JobState state = JobState::kQueued;     // RunState of the jobs
  std::vector<BlessingRecord> blessings;  // oldest first
};

// What a run's jobs add up to: FAILED when one failed or is gone (created, then deleted),
// else CANCELLED when one was cancelled, else SUCCEEDED when all succeeded, else RUNNING when
// one is running or has finished, else QUEUED (also for jobs not created yet).
JobState RunState(const std::vector<RunJobInfo>& jobs);

class RegressRuns {
 public:
  // Both must outlive this object.
  RegressRuns(RegressStore* store, JobManager* jobs) : store_(store), jobs_(jobs) {}

  // The run of (suite, slot), created with the server's code version and platform fingerprint
  // when there is none, and then every job of it that is not recorded yet: job i's CreateJob
  // request id is "<run id>.<i>", so a StartRun interrupted by a crash, retried or raced by
  // another creates each job once (JobManager's request-id idempotency). An empty slot is a new
  // one, "manual-<run id>". NotFound (field `suite`) for an unknown suite; JobManager's errors
  // (limits, shutting down) leave the run with the jobs created so far, which a retry of the
  // same slot completes.
  absl::StatusOr<RunInfo> StartRun(const std::string& suite, const std::string& slot);
  // NotFound (field `name`) for an unknown run.
  absl::StatusOr<RunInfo> GetRun(const std::string& id);

 private:
  RegressStore* store_;
  JobManager* jobs_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_REGRESS_RUNS_H_
