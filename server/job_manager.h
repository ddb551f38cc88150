// The job lifecycle: validation at the edge, storage, tasks, progress, cancel, resume.
//
//   CreateJob: Experiment::Create (the one validation) -> limits -> the job row with its
//   canonical spec bytes, hash and code version (durable) -> tasks (block b of every algorithm,
//   then block b+1, ...) on the task queue -> returns QUEUED.
//   A task runs RunBlock on the executor, or on a remote worker that leased it (LeaseTasks,
//   docs/scale-out.md); either way its results, and its CPU and wall time (Store::TaskTime),
//   arrive in one function (TaskResults) and go to the store's writer thread; a task is counted
//   once, whichever copy of it arrives first. The job's progress counts DURABLE trials only, so
//   what a watcher sees as done is queryable.
//   The job ends SUCCEEDED when every (algorithm, trial) is stored, CANCELLED after a cancel
//   once its running tasks have returned (their finished trials are kept), FAILED on a store
//   error.
//   Start-up: every QUEUED or RUNNING job is resumed from the trials already stored: the missing
//   trial indices are run, so the job ends with exactly the trials (and digests) of a run
//   that was never interrupted.
//
// Thread-safe. It knows jobs by id and speaks internal types (server/job_info.h); the v1 API's
// names, requests and messages are mapped at the edge (server/job_api.h), under the gRPC
// service's thin handlers.
#ifndef ALICEBENCH_SERVER_JOB_MANAGER_H_
#define ALICEBENCH_SERVER_JOB_MANAGER_H_

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "alicebench/v1/spec.pb.h"
#include "server/config.h"
#include "server/job_info.h"
#include "server/results_cache.h"
#include "server/store.h"
#include "server/task_queue.h"
#include "server/watch_hub.h"
#include "worker/experiment/experiment.h"

namespace alicebench {

// The build that creates and runs jobs (stored with every job).
const char* CodeVersion();

// The label (CreateJob's labels, "key=value") by which a job lets remote workers of another
// code version run its tasks: their digests may differ from its own build's (Job's
// allow_version_skew shows it).
inline constexpr char kAllowVersionSkewLabel[] = "allow_version_skew=true";
bool AllowsVersionSkew(const JobRecord& rec);

// A worker renews its leases this many times per lease: three heartbeats may be lost before a
// lease expires under a live worker.
inline constexpr int64_t kHeartbeatsPerLease = 4;

// A task leased to a remote worker.
struct LeasedTaskInfo {
  std::string lease_id;
  Task task;
  uint64_t spec_hash = 0;
  int64_t deadline_ms = 0;  // Unix ms
};

// A CreateJob request as the API edge checked and parsed it (server/job_api.h).
struct JobSubmission {
  v1::ExperimentSpec spec;
  // The request field that holds the spec ("spec." or "spec_text."): the spec's errors name
  // their fields under it.
  std::string field_prefix = "spec.";
  std::string request_id;           // checked: ValidateRequestId
  std::vector<std::string> labels;  // sorted "key=value" strings: EncodeLabels
  bool validate_only = false;       // validate and describe the job without storing it
};

class JobManager {
 public:
  // Resumes every unfinished job of `store` (see above). `store` must outlive the manager.
  static absl::StatusOr<std::unique_ptr<JobManager>> Create(Store* store,
                                                            const ServerConfig& config);
  ~JobManager();  // Shutdown()

  const ServerConfig& config() const { return config_; }
  // Unavailable (SHUTTING_DOWN) once BeginShutdown has been called (CreateJob checks it again
  // before it stores anything).
  absl::Status CheckAccepting();

  // The one validation (Experiment::Create), the limits, then the job row and its tasks.
  // `abandoned` (the call's deadline passed or the client went away) is asked once the request
  // is validated, before anything is stored: a job is stored only for a caller still waiting.
  // A retry (the request id of a stored job) returns that job.
  absl::StatusOr<JobInfo> CreateJob(const JobSubmission& submission,
                                    const std::function<bool()>& abandoned = nullptr);
  // JOB_NOT_FOUND when absent. `with_spec`: JobInfo::spec is set.
  absl::StatusOr<JobInfo> GetJob(const std::string& id, bool with_spec = false);
  // A page of stored rows (a bad page token names its field); Describe gives each its progress.
  absl::StatusOr<JobPage> ListJobs(const JobQuery& query);
  absl::StatusOr<JobInfo> Describe(const JobRecord& rec, bool with_spec);
  absl::StatusOr<JobInfo> CancelJob(const std::string& id);
  // AIP-135: deletes a finished job and its results (service.proto's DeleteJob).
  // FailedPrecondition while it is queued or running (a cancelled one until its tasks have
  // returned), NotFound when absent.
  absl::Status DeleteJob(const std::string& id);
  // Runs a FAILED job (or one unfinished in the store that this process does not run) again
  // from its stored trials: QUEUED on return, then only the missing trials run.
  // FailedPrecondition for a running, succeeded or cancelled job or a spec that no longer
  // validates; ResourceExhausted beyond config.max_queued_jobs.
  absl::StatusOr<JobInfo> ResumeJob(const std::string& id);
  // Blocks until the job is terminal, `timeout` (>= 0; 0 or more than config.max_wait_ms:
  // config.max_wait_ms) passes, or `*abandoned` becomes true (the caller went away); then the
  // job as it is.
  absl::StatusOr<JobInfo> WaitJob(const std::string& id, absl::Duration timeout,
                                  const std::function<bool()>& abandoned);
  // Registers `stream` with the watch hub (server/watch_hub.h), which writes the current
  // progress to it at once, then a message on each change (at most once per
  // config.watch_interval_ms), the terminal message at once and then ends it OK; it ends it
  // UNAVAILABLE when the server shuts down. ResourceExhausted (LIMIT_EXCEEDED) beyond
  // config.max_watch_streams open streams or config.max_watch_streams_per_peer from `peer`'s
  // host, Unavailable after BeginShutdown: then `stream` is not registered and the caller ends
  // it. No thread waits for the stream.
  absl::Status WatchJob(const std::string& id, const std::string& peer, WatchHub::Stream* stream);
  // Where the streams of WatchJob report their completed writes and cancellations.
  WatchHub* watch_hub() { return watch_hub_.get(); }

  // Repair: recomputes exactly `trials` ((algorithm index, trial index) pairs, e.g. the
  // damaged ones Store::VerifyResults lists) of a job that has ended, through the job's normal
  // tasks. Their rows are deleted and the job is RUNNING, in the store too, until they are
  // stored again; then it returns to the state it had (SUCCEEDED; FAILED with its error;
  // CANCELLED) with its other trials untouched. A trial is a function of (spec, algorithm,
  // index), so each recomputed result is bit-identical to the one that was lost. A repair
  // interrupted by a shutdown or a crash resumes at the next start like any unfinished job
  // (which completes every missing trial of it). FailedPrecondition when the job is queued or
  // running (a repair included); InvalidArgument for a pair outside the job; JOB_NOT_FOUND.
  // Returns the job as it is once the tasks are queued.
  absl::StatusOr<JobInfo> RepairTrials(const std::string& job_id,
                                       std::vector<std::pair<int, int64_t>> trials);

  // The experiment of a job (validated and derived once, cached), for the result queries.
  absl::StatusOr<std::shared_ptr<const Experiment>> ExperimentOf(const std::string& job_id);
  absl::StatusOr<JobState> StateOf(const std::string& job_id);
  // Every trial of a job that SUCCEEDED in this process, ordered by (algorithm, trial) as
  // Store::LoadResults orders them and bit-identical to what is stored (the very results the
  // tasks stored), or null when they are not kept: ServerConfig::results_cache_mb is 0 or
  // smaller than the job, the job resumed after a restart or did not succeed, or it was dropped
  // for younger jobs. Set before the job leaves the active set, so before StateOf can say
  // SUCCEEDED.
  std::shared_ptr<const std::vector<TrialResult>> FinishedResults(const std::string& job_id);
  int64_t finished_results_hits() const { return finished_.hits(); }
  // Drops the kept results of a job (retention compacted it: its queries no longer read them).
  void DropFinishedResults(const std::string& job_id) { finished_.Erase(job_id); }

  // Refuses new jobs, interrupts running tasks between trials (their finished trials are
  // stored; the jobs stay RUNNING in the store and resume at the next start), ends every
  // WaitJob/WatchJob, and waits for the running tasks and the store's queue. Idempotent.
  void BeginShutdown();
  void Shutdown();

  // ---- Remote workers (docs/scale-out.md). Leases live in memory only: a restarted server
  // rebuilds its queue from the stored trials, and old lease ids are unknown to it.

  // Up to `capacity` pending tasks, oldest first, each under a lease of config.lease_ms,
  // skipping jobs of another code version (unless AllowsVersionSkew) and tasks whose results
  // this worker sent damaged before. Unavailable after BeginShutdown.
  absl::StatusOr<std::vector<LeasedTaskInfo>> LeaseTasks(const std::string& worker_id, int capacity,
                                                         const std::string& code_version);
  // Extends the worker's live leases by config.lease_ms and returns their new deadline (Unix
  // ms); `lost` receives the ids it no longer holds (expired, ended, or of a stopped job).
  int64_t RenewLeases(const std::string& worker_id, const std::vector<std::string>& lease_ids,
                      std::vector<std::string>* lost);
  // Checks a remote task's results (`verify` decodes them and checks them against the task)
  // and hands them to the job like the executor's. The lease may have expired: its results
  // still count when its task's have not arrived yet; otherwise they are stored idempotently
  // (a different digest marks the job nondeterministic) and not counted. Returns whether they
  // counted. `verify`'s error is returned, the worker is not given the task again, and a live
  // lease's task is queued again. NotFound for an unknown lease (its job ended, or the server
  // restarted); FailedPrecondition naming worker_id for another worker's lease.
  using VerifyFn =
      std::function<absl::StatusOr<std::vector<TrialResult>>(const Task&, const Experiment&)>;
  absl::StatusOr<bool> CompleteLease(const std::string& worker_id, const std::string& lease_id,
                                     const VerifyFn& verify, int64_t cpu_ns, int64_t wall_ns);
  // Ends the worker's named leases; their tasks are queued again at once.
  void ReleaseLeases(const std::string& worker_id, const std::vector<std::string>& lease_ids);
  // The canonical spec bytes of an active job with that spec hash; NotFound otherwise.
  absl::StatusOr<std::string> SpecBytesByHash(uint64_t spec_hash);
  int64_t heartbeat_interval_ms() const { return config_.lease_ms / kHeartbeatsPerLease; }
  int64_t LiveLeasesForTesting();

  // Testing only (fault injection): called with the job id by the task that is about to store
  // a job's RUNNING state, at the point where a concurrent CancelJob used to be lost. Null (the
  // default) disables it.
  using RunningWriteHook = void (*)(const std::string& job_id);
  static void SetRunningWriteHookForTesting(RunningWriteHook hook);
  // Testing only (fault injection): called by every task right after its RunBlock, inside the
  // region whose thread CPU and wall time are stored as the task's time (Store::TaskTime), with
  // the job id, the algorithm index and the CPU nanoseconds charged to the task so far (its
  // RunBlock's, without the shared draws); CPU the hook burns counts as the task's, so a test
  // can slow one algorithm down. Null (the default) disables it.
  using TaskTimeHook = void (*)(const std::string& job_id, int algorithm, int64_t cpu_ns);
  static void SetTaskTimeHookForTesting(TaskTimeHook hook);

  // Testing only: jobs currently tracked in memory (queued, running or finishing).
  int64_t ActiveJobsForTesting();

 private:
  struct Active;
  // A remote worker's hold on a task until deadline (steady-clock ms).
  struct Lease {
    Task task;
    std::string worker_id;
    int64_t deadline = 0;
    std::shared_ptr<Active> job;
  };

  JobManager(Store* store, const ServerConfig& config);
  absl::Status Resume();
  // Builds the tasks of the missing trials and activates the job.
  absl::Status Activate(const JobRecord& rec, std::shared_ptr<const Experiment> exp,
                        const std::vector<std::vector<int64_t>>& done, bool resumed)
      ABSL_LOCKS_EXCLUDED(mu_);
  void RunTask(const Task& task);
  // The bookkeeping before a task runs, here or remotely (the job RUNNING, in the store too);
  // null when the task is not to run (its job is gone or stopped, or a copy of it arrived).
  std::shared_ptr<Active> BeginTask(const Task& task) ABSL_LOCKS_EXCLUDED(mu_);
  // The one place a task's results arrive, from the executor or a remote worker: stored, and
  // counted (progress, completion) unless a copy of the task arrived before. Returns whether
  // they counted.
  bool TaskResults(const std::shared_ptr<Active>& a, const Task& task,
                   std::vector<TrialResult> results, int64_t cpu_ns, int64_t wall_ns)
      ABSL_LOCKS_EXCLUDED(mu_);
  // The task ends without results (stopped job, nothing run): counted as finished once.
  void GiveUpTask(Active& a, const Task& task) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  // A lease ends without results (expired, released, refused): its task is queued again, or
  // given up when its job is stopping.
  void EndLeaseLocked(std::map<std::string, Lease>::iterator it) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void ExpireLeasesLocked() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void EraseLeasesLocked(const std::string& job_id) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void TaskFinished(Active& job, int64_t n) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void KeepResults(Active& job, std::vector<TrialResult>* stored)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void FinisherLoop();
  void Finish(const std::string& job_id);
  JobProgressInfo ProgressLocked(const Active& a) const ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);
  void Touch() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);  // a change every waiter should see

  Store* const store_;
  const ServerConfig config_;
  std::unique_ptr<InMemoryTaskQueue> queue_;
  std::unique_ptr<LocalExecutor> executor_;

  std::mutex create_mu_;  // serialises CreateJob (the idempotency check and the activation)
  std::mutex mu_;
  std::condition_variable changed_;
  uint64_t version_ ABSL_GUARDED_BY(mu_) = 0;  // bumped on every change
  bool shutting_down_ ABSL_GUARDED_BY(mu_) = false;
  // Unfinished jobs, by id.
  std::map<std::string, std::shared_ptr<Active>> active_ ABSL_GUARDED_BY(mu_);
  // Active::kept_bytes of every active job.
  int64_t kept_bytes_ ABSL_GUARDED_BY(mu_) = 0;
  std::deque<std::string> to_finish_ ABSL_GUARDED_BY(mu_);  // jobs whose last task is done
  // Remote workers' live leases, by lease id, and the ended ones of active jobs (a late
  // Complete of one is still checked and stored); both lose a job's entries when it ends.
  std::map<std::string, Lease> leases_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, Lease> ended_leases_ ABSL_GUARDED_BY(mu_);
  const uint64_t lease_nonce_;  // makes this process's lease ids unlike a previous one's
  uint64_t next_lease_ ABSL_GUARDED_BY(mu_) = 0;

  // Experiments of finished jobs for the result queries.
  ExperimentCache experiments_;
  // FinishedResults: at most config_.results_cache_mb MiB in all.
  FinishedResultsCache finished_;

  std::thread finisher_;
  std::atomic<bool> stopped_{false};
  // WatchJob's streams and their dispatcher thread (created first, stopped last).
  std::unique_ptr<WatchHub> watch_hub_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_JOB_MANAGER_H_
