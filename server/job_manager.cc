#include "server/job_manager.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <iterator>
#include <random>
#include <set>
#include <tuple>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "server/errors.h"
#include "worker/common/clock.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"
#include "worker/model/spec_io.h"
#include "worker/model/sweep.h"
#include "worker/runner/runner.h"

#ifndef ALICEBENCH_CODE_VERSION
#define ALICEBENCH_CODE_VERSION "unknown"
#endif

namespace alicebench {
namespace {

// How often a blocked WaitJob looks whether its caller went away.
constexpr auto kAbandonPoll = std::chrono::milliseconds(100);

std::atomic<JobManager::RunningWriteHook> g_running_write_hook{nullptr};
std::atomic<JobManager::TaskTimeHook> g_task_time_hook{nullptr};

// Lease deadlines are kept on the steady clock (a wall-clock step must not expire them).
int64_t SteadyMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// How often the finisher thread looks for expired leases when nothing else wakes it.
constexpr auto kLeaseCheck = std::chrono::milliseconds(100);

// The missing trial indices of one algorithm as blocks of consecutive indices.
void AppendBlocks(const std::string& job_id, int algorithm, int64_t trials,
                  const std::vector<int64_t>& done, int64_t block_size, std::vector<Task>* out) {
  size_t d = 0;
  int64_t t = 0;
  while (t < trials) {
    while (d < done.size() && done[d] < t) ++d;
    if (d < done.size() && done[d] == t) {
      ++t;
      continue;
    }
    // [t, end) is missing: up to the next stored trial.
    const int64_t end = d < done.size() ? std::min(done[d], trials) : trials;
    for (int64_t first = t; first < end; first += block_size) {
      out->push_back(Task{job_id, algorithm, first, std::min(block_size, end - first)});
    }
    t = end;
  }
}

// Trial indices of one algorithm (sorted, distinct) as tasks of consecutive indices, at most
// block_size each.
void AppendTrialBlocks(const std::string& job_id, int algorithm,
                       const std::vector<int64_t>& trials, int64_t block_size,
                       std::vector<Task>* out) {
  for (size_t i = 0; i < trials.size();) {
    size_t j = i + 1;
    while (j < trials.size() && trials[j] == trials[j - 1] + 1 &&
           static_cast<int64_t>(j - i) < block_size) {
      ++j;
    }
    out->push_back(Task{job_id, algorithm, trials[i], static_cast<int64_t>(j - i)});
    i = j;
  }
}

// Block b of every algorithm, then block b + 1: algorithms progress together (a partial job
// has comparable trial sets), and the tasks of one block share its draws.
std::vector<Task> Interleave(std::vector<std::vector<Task>> per_algorithm) {
  std::vector<Task> tasks;
  for (size_t b = 0;; ++b) {
    bool any = false;
    for (std::vector<Task>& alg : per_algorithm) {
      if (b < alg.size()) {
        tasks.push_back(std::move(alg[b]));
        any = true;
      }
    }
    if (!any) return tasks;
  }
}

}  // namespace

const char* CodeVersion() { return ALICEBENCH_CODE_VERSION; }

bool AllowsVersionSkew(const JobRecord& rec) {
  return std::find(rec.labels.begin(), rec.labels.end(), kAllowVersionSkewLabel) !=
         rec.labels.end();
}

struct JobManager::Active {
  std::string id;
  std::shared_ptr<const Experiment> exp;
  std::atomic<bool> stop{false};  // RunBlock's cancel flag: a cancel, a failure or shutdown
  // Guarded by JobManager::mu_.
  JobState state = JobState::kQueued;  // QUEUED or RUNNING while active
  bool cancel_requested = false;
  absl::Status failure;
  std::vector<int64_t> done;   // durable trials per algorithm
  int64_t trials = 0;          // per algorithm
  int64_t outstanding = 0;     // tasks pushed whose results are not yet durable (or dropped)
  bool started = false;        // a task of this process started
  std::chrono::steady_clock::time_point start_time;
  int64_t done_at_start = 0;
  bool finishing = false;  // queued for the finisher
  // The stored results, kept for FinishedResults while keep_results: a job that started from
  // nothing, and only while they fit in ServerConfig::results_cache_mb.
  bool keep_results = false;
  int64_t kept_bytes = 0;
  std::vector<TrialResult> kept;
  // The draws and comparators its algorithms share, per block (worker/runner/runner.h).
  std::unique_ptr<SharedBlocks> shared;
  // Set by RepairTrials: once `repair_target` trials are stored the job goes back to
  // `restore_state` (and `restore_error`) instead of being judged by its trial count, since a
  // repaired CANCELLED or FAILED job is rightly incomplete.
  bool repairing = false;
  int64_t repair_target = 0;
  JobState restore_state = JobState::kSucceeded;
  std::string restore_error;
  // Remote workers (docs/scale-out.md): what GetSpec and a lease need of the job, and its tasks
  // by (algorithm, first trial). A task is settled once: when its first copy's results arrive
  // (true) or it ends without results (false: a stopped job); a later copy of it is then
  // skipped, or only compared with the stored results.
  std::string spec_bytes;
  uint64_t spec_hash = 0;
  std::string code_version;
  bool allow_version_skew = false;
  std::map<std::pair<int, int64_t>, bool> settled;
  std::set<std::tuple<int, int64_t, std::string>> refused;  // (algorithm, first, worker id)
};

namespace {

// What a kept TrialResult costs in memory.
int64_t ResultBytes(const TrialResult& r) {
  size_t b = sizeof(TrialResult);
  for (const std::vector<double>* s :
       {&r.cum_cost, &r.cum_comparator_cost, &r.x_norm2, &r.x_norminf, &r.u_norm2})
    b += s->capacity() * sizeof(double);
  b += r.counters.capacity() * sizeof(Counters);
  return static_cast<int64_t>(b);
}

}  // namespace

JobManager::JobManager(Store* store, const ServerConfig& config)
    : store_(store),
      config_(config),
      queue_(std::make_unique<InMemoryTaskQueue>()),
      lease_nonce_(std::random_device{}() ^ (static_cast<uint64_t>(NowMs()) << 20)),
      finished_(config.results_cache_mb << 20) {}

absl::StatusOr<std::unique_ptr<JobManager>> JobManager::Create(Store* store,
                                                               const ServerConfig& config) {
  AB_RETURN_IF_ERROR(ValidateServerConfig(config));
  std::unique_ptr<JobManager> m(new JobManager(store, config));
  JobManager* raw = m.get();
  // Before Resume: the jobs it activates are watched like any other.
  WatchHub::Options watch;
  watch.interval = std::chrono::milliseconds(config.watch_interval_ms);
  watch.max_streams = config.max_watch_streams;
  watch.max_streams_per_peer = config.max_watch_streams_per_peer;
  m->watch_hub_ = std::make_unique<WatchHub>(
      watch,
      [raw](const std::string& id) -> absl::StatusOr<JobProgressInfo> {
        AB_ASSIGN_OR_RETURN(JobInfo job, raw->GetJob(id));
        return std::move(job.progress);
      },
      [raw](const std::string& id) {
        std::lock_guard<std::mutex> lock(raw->mu_);
        return raw->active_.find(id) != raw->active_.end();
      });
  // server.threads = 0: no executor, every task is leased to remote workers.
  if (config.EffectiveThreads() > 0) {
    m->executor_ = std::make_unique<LocalExecutor>(m->queue_.get(), config.EffectiveThreads(),
                                                   [raw](const Task& t) { raw->RunTask(t); });
  }
  m->finisher_ = std::thread([raw] { raw->FinisherLoop(); });
  AB_RETURN_IF_ERROR(m->Resume());
  return m;
}

JobManager::~JobManager() { Shutdown(); }

absl::Status JobManager::Resume() {
  AB_ASSIGN_OR_RETURN(const std::vector<JobRecord> jobs, store_->ListUnfinishedJobs());
  for (const JobRecord& rec : jobs) {
    v1::ExperimentSpec spec;
    absl::StatusOr<std::shared_ptr<const Experiment>> exp =
        spec.ParseFromString(rec.spec_bytes)
            ? Experiment::Create(spec, /*prepare=*/false)
            : absl::DataLossError("the stored spec does not parse");
    if (!exp.ok()) {
      // The spec was valid when the job was created; a newer build may be stricter. The job
      // cannot resume: say why, keep its trials.
      AB_RETURN_IF_ERROR(store_->SetJobState(rec.id, JobState::kFailed,
                                             absl::StrCat("resume: ", exp.status().message())));
      continue;
    }
    std::vector<std::vector<int64_t>> done((*exp)->algorithms().size());
    for (size_t a = 0; a < done.size(); ++a) {
      AB_ASSIGN_OR_RETURN(done[a], store_->DoneTrials(rec.id, static_cast<int>(a)));
    }
    AB_RETURN_IF_ERROR(Activate(rec, *exp, done, /*resumed=*/true));
  }
  return absl::OkStatus();
}

absl::Status JobManager::Activate(const JobRecord& rec, std::shared_ptr<const Experiment> exp,
                                  const std::vector<std::vector<int64_t>>& done, bool resumed) {
  auto a = std::make_shared<Active>();
  a->id = rec.id;
  a->exp = exp;
  a->shared = std::make_unique<SharedBlocks>(*exp);
  a->spec_bytes = rec.spec_bytes;
  a->spec_hash = rec.spec_hash;
  a->code_version = rec.code_version;
  a->allow_version_skew = AllowsVersionSkew(rec);
  a->state = resumed ? rec.state : JobState::kQueued;
  a->trials = exp->trials();
  const int algorithms = static_cast<int>(exp->algorithms().size());
  a->done.assign(algorithms, 0);
  int64_t done_before = 0;
  for (const std::vector<int64_t>& d : done) done_before += static_cast<int64_t>(d.size());
  a->keep_results = config_.results_cache_mb > 0 && done_before == 0;
  // Block b of every algorithm, then block b + 1: algorithms progress together, so a partial
  // (running or cancelled) job has comparable trial sets.
  std::vector<std::vector<Task>> per_algorithm(algorithms);
  for (int alg = 0; alg < algorithms; ++alg) {
    static const std::vector<int64_t> kNone;
    const std::vector<int64_t>& d = alg < static_cast<int>(done.size()) ? done[alg] : kNone;
    a->done[alg] = static_cast<int64_t>(d.size());
    AppendBlocks(rec.id, alg, exp->trials(), d, config_.block_size, &per_algorithm[alg]);
  }
  std::vector<Task> tasks = Interleave(std::move(per_algorithm));
  const int64_t n = static_cast<int64_t>(tasks.size());
  {
    std::lock_guard<std::mutex> lock(mu_);
    a->outstanding = n;
    active_[rec.id] = a;
    if (n == 0) {
      a->finishing = true;
      to_finish_.push_back(rec.id);
    }
    Touch();
  }
  queue_->Push(std::move(tasks));
  if (executor_ != nullptr) executor_->Notify(n);
  return absl::OkStatus();
}

absl::StatusOr<JobInfo> JobManager::RepairTrials(const std::string& job_id,
                                                 std::vector<std::pair<int, int64_t>> trials) {
  AB_RETURN_IF_ERROR(CheckAccepting());
  AB_ASSIGN_OR_RETURN(const std::shared_ptr<const Experiment> exp, ExperimentOf(job_id));
  const int algorithms = static_cast<int>(exp->algorithms().size());
  for (size_t i = 0; i < trials.size(); ++i) {
    const auto [alg, trial] = trials[i];
    if (alg < 0 || alg >= algorithms || trial < 0 || trial >= exp->trials()) {
      return WithReason(
          FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat("trials[", i, "]"),
                     absl::StrCat("algorithm ", alg, " trial ", trial, " is outside the job (",
                                  algorithms, " algorithms x ", exp->trials(), " trials)")),
          kReasonInvalidRequest);
    }
  }
  std::sort(trials.begin(), trials.end());
  trials.erase(std::unique(trials.begin(), trials.end()), trials.end());

  // create_mu_: against a CancelJob or a finisher deciding this job's state, and a second
  // repair of it; the job is active before it is released.
  std::lock_guard<std::mutex> create_lock(create_mu_);
  bool active;
  {
    std::lock_guard<std::mutex> lock(mu_);
    active = active_.count(job_id) > 0;
  }
  AB_ASSIGN_OR_RETURN(const JobRecord rec, store_->GetJob(job_id));
  if (active || !IsTerminal(rec.state)) {
    return WithReason(absl::FailedPreconditionError(absl::StrCat(
                          "job ", job_id, " is ",
                          active ? "queued, running or being repaired" : JobStateName(rec.state),
                          "; repair it once it has ended (jobs wait, or jobs cancel)")),
                      kReasonFailedPrecondition, {{"job", JobName(job_id)}});
  }
  if (trials.empty()) return Describe(rec, /*with_spec=*/false);

  AB_ASSIGN_OR_RETURN(const int64_t deleted, store_->ReopenForRepair(job_id, trials));
  auto a = std::make_shared<Active>();
  a->id = job_id;
  a->exp = exp;
  a->shared = std::make_unique<SharedBlocks>(*exp);
  a->spec_bytes = rec.spec_bytes;
  a->spec_hash = rec.spec_hash;
  a->code_version = rec.code_version;
  a->allow_version_skew = AllowsVersionSkew(rec);
  a->state = JobState::kRunning;  // stored by ReopenForRepair
  a->trials = exp->trials();
  a->repairing = true;
  a->restore_state = rec.state;
  a->restore_error = rec.error;
  a->done.assign(algorithms, 0);
  AB_ASSIGN_OR_RETURN(const auto counts, store_->CountResults(job_id));
  int64_t stored = 0;
  for (const auto& [alg, count] : counts) {
    if (alg >= 0 && alg < algorithms) a->done[alg] = count;
    stored += count;
  }
  a->repair_target = stored + static_cast<int64_t>(trials.size());
  std::vector<std::vector<Task>> per_algorithm(algorithms);
  for (int alg = 0; alg < algorithms; ++alg) {
    std::vector<int64_t> mine;
    for (const auto& [ta, t] : trials) {
      if (ta == alg) mine.push_back(t);
    }
    AppendTrialBlocks(job_id, alg, mine, config_.block_size, &per_algorithm[alg]);
  }
  std::vector<Task> tasks = Interleave(std::move(per_algorithm));
  const int64_t n = static_cast<int64_t>(tasks.size());
  {
    std::lock_guard<std::mutex> lock(mu_);
    a->outstanding = n;
    active_[job_id] = a;
    Touch();
  }
  queue_->Push(std::move(tasks));
  if (executor_ != nullptr) executor_->Notify(n);
  std::fprintf(stderr,
               "alicebench-server: job %s: repairing %zu trials (%" PRId64
               " rows deleted), then back to %s\n",
               job_id.c_str(), trials.size(), deleted, JobStateName(rec.state));
  AB_ASSIGN_OR_RETURN(const JobRecord now, store_->GetJob(job_id));
  return Describe(now, /*with_spec=*/false);
}

absl::Status JobManager::CheckAccepting() {
  std::lock_guard<std::mutex> lock(mu_);
  if (shutting_down_) {
    return WithReason(absl::UnavailableError("the server is shutting down"), kReasonShuttingDown);
  }
  return absl::OkStatus();
}

absl::StatusOr<JobInfo> JobManager::CreateJob(const JobSubmission& submission,
                                              const std::function<bool()>& abandoned) {
  const std::string& prefix = submission.field_prefix;
  // The one validation, at the edge.
  // Without Prepare(): the per-step work of a drifting schedule is the job's, not the handler's
  // (Experiment::Create bounds it and checks what the spec itself holds).
  // Sweeps first become labelled entries: the expanded spec is validated, stored and run.
  const absl::StatusOr<SweepExpansion> swept = ExpandSweeps(submission.spec);
  const v1::ExperimentSpec& spec = swept.ok() ? swept->spec : submission.spec;
  absl::StatusOr<std::shared_ptr<const Experiment>> exp =
      swept.ok() ? swept->Attribute(Experiment::Create(spec, /*prepare=*/false))
                 : absl::StatusOr<std::shared_ptr<const Experiment>>(swept.status());
  if (!exp.ok()) {
    return InRequestField(exp.status(), prefix,
                          exp.status().code() == absl::StatusCode::kResourceExhausted
                              ? kReasonLimitExceeded
                              : kReasonInvalidSpec);
  }
  const int64_t algorithms = static_cast<int64_t>((*exp)->algorithms().size());
  const int64_t trials = (*exp)->trials();
  const int64_t horizon = (*exp)->horizon();
  // trials, horizon and algorithms are each capped by ValidateSpec, so the product fits.
  const int64_t trial_steps = trials * horizon * algorithms;
  if (trial_steps > config_.max_trial_steps_per_job) {
    return WithReason(
        absl::ResourceExhaustedError(absl::StrCat(
            "spec: ", trials, " trials x ", horizon, " steps x ", algorithms, " algorithms = ",
            trial_steps, " trial-steps; the limit is ", config_.max_trial_steps_per_job,
            " (limits.max_trial_steps_per_job)")),
        kReasonLimitExceeded,
        {{"limit", "max_trial_steps_per_job"},
         {"value", absl::StrCat(config_.max_trial_steps_per_job)},
         {"requested", absl::StrCat(trial_steps)}});
  }

  if (abandoned && abandoned()) {
    return absl::CancelledError("CreateJob: the call was cancelled or its deadline passed");
  }

  JobRecord rec;
  rec.id = NewJobId();
  rec.request_id = submission.request_id;
  rec.name = spec.name();
  rec.labels = submission.labels;
  rec.spec_bytes = CanonicalBytes(spec);
  rec.spec_hash = SpecHash(spec);
  rec.code_version = CodeVersion();
  rec.state = JobState::kQueued;
  rec.trials_total = trials * algorithms;

  if (submission.validate_only) {
    rec.id.clear();
    rec.create_time_ms = rec.update_time_ms = NowMs();
    JobInfo job;
    job.validated_only = true;
    job.progress.trials_total = rec.trials_total;
    for (const AlgorithmSlot& slot : (*exp)->algorithms()) {
      job.progress.algorithms.push_back(AlgorithmProgressInfo{slot.label, 0, trials});
    }
    job.record = std::move(rec);
    return job;
  }

  std::lock_guard<std::mutex> create_lock(create_mu_);
  std::vector<std::string> unfinished;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (shutting_down_) {
      return WithReason(absl::UnavailableError("the server is shutting down"),
                        kReasonShuttingDown);
    }
    for (const auto& [id, a] : active_) {
      if (!a->finishing) unfinished.push_back(id);
    }
  }
  const int64_t count = static_cast<int64_t>(unfinished.size());
  if (count >= config_.max_queued_jobs) {
    // A retry of a job that is still unfinished is not a new job: let the store answer it.
    bool retry = false;
    for (const std::string& id : unfinished) {
      if (rec.request_id.empty()) break;
      absl::StatusOr<JobRecord> r = store_->GetJob(id);
      if (r.ok() && r->request_id == rec.request_id) retry = true;
    }
    if (!retry) {
      return WithReason(
          absl::ResourceExhaustedError(absl::StrCat(
              count, " jobs are queued or running; the limit is ", config_.max_queued_jobs,
              " (limits.max_queued_jobs)")),
          kReasonLimitExceeded,
          {{"limit", "max_queued_jobs"}, {"value", absl::StrCat(config_.max_queued_jobs)}});
    }
  }
  absl::StatusOr<JobRecord> stored = store_->CreateJob(rec);
  if (!stored.ok()) {
    absl::Status s = stored.status();
    const std::optional<FieldErrorInfo> field = GetFieldError(s);
    if (field && field->path == "request_id") {
      return WithField(WithReason(s, kReasonRequestIdReused), "request_id");
    }
    return s;
  }
  if (stored->id == rec.id) {
    // A new job: nothing stored yet.
    AB_RETURN_IF_ERROR(Activate(*stored, *exp, {}, /*resumed=*/false));
  }
  return Describe(*stored, /*with_spec=*/false);
}

absl::StatusOr<JobInfo> JobManager::Describe(const JobRecord& rec, bool with_spec) {
  JobInfo job;
  job.record = rec;
  v1::ExperimentSpec spec;
  if (!spec.ParseFromString(rec.spec_bytes)) {
    return absl::DataLossError(absl::StrCat("job ", rec.id, ": the stored spec does not parse"));
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = active_.find(rec.id);
    if (it != active_.end()) {
      job.progress = ProgressLocked(*it->second);
      if (with_spec) job.spec = std::move(spec);
      return job;
    }
  }
  JobProgressInfo& p = job.progress;
  p.job_id = rec.id;
  p.state = rec.state;
  p.trials_total = rec.trials_total;
  p.eta_seconds = IsTerminal(rec.state) ? 0.0 : -1.0;
  p.update_time_ms = rec.update_time_ms;
  AB_ASSIGN_OR_RETURN(const auto counts, store_->CountResults(rec.id));
  int64_t done = 0;
  for (int alg = 0; alg < spec.algorithms_size(); ++alg) {
    auto c = counts.find(alg);
    const int64_t alg_done = c == counts.end() ? 0 : c->second;
    p.algorithms.push_back(AlgorithmProgressInfo{spec.algorithms(alg).label(), alg_done,
                                                 static_cast<int64_t>(spec.trials())});
    done += alg_done;
  }
  p.trials_done = done;
  if (with_spec) job.spec = std::move(spec);
  return job;
}

JobProgressInfo JobManager::ProgressLocked(const Active& a) const {
  JobProgressInfo p;
  p.job_id = a.id;
  p.state = a.state;
  p.cancel_requested = a.cancel_requested;
  int64_t done = 0;
  for (size_t alg = 0; alg < a.done.size(); ++alg) {
    p.algorithms.push_back(
        AlgorithmProgressInfo{a.exp->algorithms()[alg].label, a.done[alg], a.trials});
    done += a.done[alg];
  }
  const int64_t total = a.trials * static_cast<int64_t>(a.done.size());
  p.trials_done = done;
  p.trials_total = total;
  double rate = 0.0;
  if (a.started) {
    const double elapsed =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - a.start_time).count();
    if (elapsed > 0.0) rate = static_cast<double>(done - a.done_at_start) / elapsed;
  }
  p.trials_per_second = rate;
  p.eta_seconds = rate > 0.0 ? static_cast<double>(total - done) / rate : -1.0;
  p.update_time_ms = NowMs();
  return p;
}

absl::StatusOr<JobInfo> JobManager::GetJob(const std::string& id, bool with_spec) {
  absl::StatusOr<JobRecord> rec = store_->GetJob(id);
  if (!rec.ok()) {
    if (rec.status().code() == absl::StatusCode::kNotFound) {
      return WithReason(rec.status(), kReasonJobNotFound, {{"job", JobName(id)}});
    }
    return rec.status();
  }
  return Describe(*rec, with_spec);
}

absl::StatusOr<JobPage> JobManager::ListJobs(const JobQuery& query) {
  absl::StatusOr<JobPage> page = store_->ListJobs(query);
  if (!page.ok()) {
    absl::Status s = page.status();
    if (const std::optional<FieldErrorInfo> field = GetFieldError(s)) {
      s = WithField(s, field->path);
    }
    return s;
  }
  return page;
}

absl::Status JobManager::DeleteJob(const std::string& id) {
  // create_mu_: no finisher, cancel or resume changes the job between the check and the delete.
  std::lock_guard<std::mutex> create_lock(create_mu_);
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = active_.find(id);
    if (it != active_.end()) {
      // A cancelled job stays here until its running tasks have returned.
      return WithReason(absl::FailedPreconditionError(
                            absl::StrCat("job ", id, ": is ", JobStateName(it->second->state),
                                         it->second->cancel_requested ? " (cancel requested)" : "",
                                         "; cancel it and let it end before deleting it")),
                        kReasonFailedPrecondition, {{"job", JobName(id)}});
    }
  }
  absl::Status s = store_->DeleteJob(id);
  if (s.code() == absl::StatusCode::kNotFound) {
    return WithReason(s, kReasonJobNotFound, {{"job", JobName(id)}});
  }
  if (s.code() == absl::StatusCode::kFailedPrecondition) {
    return WithReason(s, kReasonFailedPrecondition, {{"job", JobName(id)}});
  }
  if (!s.ok()) return s;
  experiments_.Erase(id);
  finished_.Erase(id);
  return absl::OkStatus();
}

absl::StatusOr<JobInfo> JobManager::ResumeJob(const std::string& id) {
  std::lock_guard<std::mutex> create_lock(create_mu_);
  int64_t unfinished = 0;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (shutting_down_) {
      return WithReason(absl::UnavailableError("the server is shutting down"),
                        kReasonShuttingDown);
    }
    auto it = active_.find(id);
    if (it != active_.end()) {
      return WithReason(absl::FailedPreconditionError(absl::StrCat(
                            "job ", id, ": is ", JobStateName(it->second->state), " already")),
                        kReasonFailedPrecondition, {{"job", JobName(id)}});
    }
    for (const auto& [other, a] : active_) {
      (void)other;
      if (!a->finishing) ++unfinished;
    }
  }
  absl::StatusOr<JobRecord> rec = store_->GetJob(id);
  if (!rec.ok()) {
    if (rec.status().code() == absl::StatusCode::kNotFound) {
      return WithReason(rec.status(), kReasonJobNotFound, {{"job", JobName(id)}});
    }
    return rec.status();
  }
  // FAILED, or QUEUED/RUNNING in the store without being run here (its end could not be
  // stored, e.g. on a full disk). A cancel was the user's decision; a success has nothing left.
  if (rec->state == JobState::kSucceeded || rec->state == JobState::kCancelled) {
    return WithReason(absl::FailedPreconditionError(
                          absl::StrCat("job ", id, ": is ", JobStateName(rec->state),
                                       "; only a FAILED job (or one left unfinished) resumes")),
                      kReasonFailedPrecondition, {{"job", JobName(id)}});
  }
  if (unfinished >= config_.max_queued_jobs) {
    return WithReason(
        absl::ResourceExhaustedError(absl::StrCat(
            unfinished, " jobs are queued or running; the limit is ", config_.max_queued_jobs,
            " (limits.max_queued_jobs)")),
        kReasonLimitExceeded,
        {{"limit", "max_queued_jobs"}, {"value", absl::StrCat(config_.max_queued_jobs)}});
  }
  absl::StatusOr<std::shared_ptr<const Experiment>> exp = ExperimentOf(id);
  if (!exp.ok()) {
    return WithReason(absl::FailedPreconditionError(absl::StrCat(
                          "job ", id, ": cannot resume: ", exp.status().message())),
                      kReasonFailedPrecondition, {{"job", JobName(id)}});
  }
  std::vector<std::vector<int64_t>> done((*exp)->algorithms().size());
  for (size_t a = 0; a < done.size(); ++a) {
    AB_ASSIGN_OR_RETURN(done[a], store_->DoneTrials(id, static_cast<int>(a)));
  }
  // Durable first: a crash from here on resumes the job at the next start like any other.
  AB_RETURN_IF_ERROR(store_->SetJobState(id, JobState::kQueued));
  rec->state = JobState::kQueued;
  rec->error.clear();
  AB_RETURN_IF_ERROR(Activate(*rec, *exp, done, /*resumed=*/true));
  return Describe(*rec, /*with_spec=*/false);
}

void JobManager::SetRunningWriteHookForTesting(RunningWriteHook hook) {
  g_running_write_hook.store(hook);
}

void JobManager::SetTaskTimeHookForTesting(TaskTimeHook hook) { g_task_time_hook.store(hook); }

absl::StatusOr<JobInfo> JobManager::CancelJob(const std::string& id) {
  absl::StatusOr<JobRecord> rec = store_->GetJob(id);
  if (!rec.ok()) {
    if (rec.status().code() == absl::StatusCode::kNotFound) {
      return WithReason(rec.status(), kReasonJobNotFound, {{"job", JobName(id)}});
    }
    return rec.status();
  }
  // create_mu_ orders this against a finisher deciding the same job's end state (the finisher
  // takes it too), so the stored state and the in-memory one agree.
  std::lock_guard<std::mutex> create_lock(create_mu_);
  std::shared_ptr<Active> a;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = active_.find(id);
    if (it != active_.end()) a = it->second;
    if (a && (a->cancel_requested || a->finishing)) a.reset();  // nothing (more) to do
  }
  if (a) {
    // Durable first: a crash after this point must not resume the job.
    AB_RETURN_IF_ERROR(store_->SetJobState(id, JobState::kCancelled));
    std::lock_guard<std::mutex> lock(mu_);
    a->cancel_requested = true;
    a->stop.store(true);
    for (const Task& t : queue_->DropJob(id)) GiveUpTask(*a, t);
    // Leased tasks end now too: a worker's results of them are not stored (its heartbeat
    // learns the lease is lost, a late Complete finds the task given up).
    for (auto it = leases_.begin(); it != leases_.end();) {
      auto next = std::next(it);
      if (it->second.task.job_id == id) EndLeaseLocked(it);
      it = next;
    }
    Touch();
  } else if (!IsTerminal(rec->state)) {
    bool tracked;
    {
      std::lock_guard<std::mutex> lock(mu_);
      tracked = active_.count(id) > 0;
    }
    // Not tracked (a resume failed to start it): cancel in the store alone.
    if (!tracked) {
      AB_RETURN_IF_ERROR(store_->SetJobState(id, JobState::kCancelled));
    }
  }
  AB_ASSIGN_OR_RETURN(const JobRecord now, store_->GetJob(id));
  return Describe(now, /*with_spec=*/false);
}

std::shared_ptr<JobManager::Active> JobManager::BeginTask(const Task& task) {
  std::shared_ptr<Active> a;
  bool mark_running = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = active_.find(task.job_id);
    if (it == active_.end()) return nullptr;
    a = it->second;
    // A copy of a task whose lease expired: its results (or its end) arrived meanwhile.
    if (a->settled.count({task.algorithm, task.first}) > 0) return nullptr;
    if (a->stop.load()) {
      GiveUpTask(*a, task);
      return nullptr;
    }
    if (!a->started) {
      a->started = true;
      a->start_time = std::chrono::steady_clock::now();
      int64_t done = 0;
      for (int64_t d : a->done) done += d;
      a->done_at_start = done;
    }
    if (a->state == JobState::kQueued) {
      a->state = JobState::kRunning;
      mark_running = true;
      Touch();
    }
  }
  if (mark_running) {
    if (RunningWriteHook hook = g_running_write_hook.load()) hook(task.job_id);
    // Under create_mu_, which CancelJob holds while it stores CANCELLED: a RUNNING stored after
    // that would leave a cancelled job RUNNING in the store (WaitJob would never see it end, and
    // a restart would resume it).
    std::lock_guard<std::mutex> create_lock(create_mu_);
    bool cancelled;
    {
      std::lock_guard<std::mutex> lock(mu_);
      cancelled = a->cancel_requested;
    }
    absl::Status s = cancelled ? absl::OkStatus()
                               : store_->SetJobState(task.job_id, JobState::kRunning, "",
                                                     Store::Durability::kProcessCrash);
    if (!s.ok()) {
      std::lock_guard<std::mutex> lock(mu_);
      if (a->failure.ok()) a->failure = s;
      a->stop.store(true);
      GiveUpTask(*a, task);
      return nullptr;
    }
  }
  // The per-step dynamics of a drifting schedule, computed by the job's first task (the others
  // wait for it); a step with no LQR comparator fails the job, naming the field and the step.
  // A remote worker computes its own; this check fails the job here, once, rather than on
  // every worker.
  if (absl::Status s = a->exp->Prepare(); !s.ok()) {
    std::lock_guard<std::mutex> lock(mu_);
    if (a->failure.ok()) {
      a->failure = absl::InvalidArgumentError(absl::StrCat("spec.", s.message()));
    }
    a->stop.store(true);
    GiveUpTask(*a, task);
    return nullptr;
  }
  return a;
}

void JobManager::RunTask(const Task& task) {
  const std::shared_ptr<Active> a = BeginTask(task);
  if (a == nullptr) return;
  // Block b of every algorithm is queued side by side, so they share its SharedBlock.
  const std::shared_ptr<const SharedBlock> shared = a->shared->Get(task.first, task.count);
  // The task's CPU time is RunBlock's on this thread (it runs the block on one thread, and the
  // SDP libraries' BLAS is kept to one, worker/solvers/sdp.h) without the shared draws: each
  // trial of the block is drawn for every algorithm by the first task to reach it, so they
  // would be charged to whichever algorithm happened to get there first.
  const auto wall_start = std::chrono::steady_clock::now();
  const int64_t cpu_start = ThreadCpuNs();
  const int64_t draws_start = SharedDrawCpuNs();
  std::vector<TrialResult> results =
      RunBlock(*a->exp, task.algorithm, task.first, task.count, &a->stop, shared.get());
  auto own_cpu_ns = [&] { return ThreadCpuNs() - cpu_start - (SharedDrawCpuNs() - draws_start); };
  if (TaskTimeHook hook = g_task_time_hook.load()) hook(task.job_id, task.algorithm, own_cpu_ns());
  const int64_t cpu_ns = own_cpu_ns();
  const int64_t wall_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                              std::chrono::steady_clock::now() - wall_start)
                              .count();
  (void)TaskResults(a, task, std::move(results), cpu_ns, wall_ns);
}

bool JobManager::TaskResults(const std::shared_ptr<Active>& a, const Task& task,
                             std::vector<TrialResult> results, int64_t cpu_ns, int64_t wall_ns) {
  bool count;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (results.empty()) {
      GiveUpTask(*a, task);
      return false;
    }
    const auto [it, first_copy] = a->settled.emplace(std::make_pair(task.algorithm, task.first),
                                                     /*with_results=*/true);
    // A task given up (its job stopped) takes no late copy: the job may be ending already.
    if (!first_copy && !it->second) return false;
    count = first_copy;
  }
  const int64_t n = static_cast<int64_t>(results.size());
  const int algorithm = task.algorithm;
  const std::string job_id = task.job_id;
  if (count) {
    // Queued before the results, so the writer commits it no later than them: once the job has
    // all its trials, it has their times. A time that cannot be stored leaves its block out of
    // a speed comparison; it does not fail the job (its results are what the job is for).
    const int64_t first = task.first;
    store_->PutTaskTimeAsync(job_id, TaskTime{algorithm, first, n, cpu_ns, wall_ns},
                             [job_id, algorithm, first](absl::Status s) {
                               if (s.ok()) return;
                               std::fprintf(stderr,
                                            "alicebench-server: job %s: storing the time of "
                                            "algorithm %d block %" PRId64 " failed: %s\n",
                                            job_id.c_str(), algorithm, first,
                                            std::string(s.message()).c_str());
                             });
  }
  // The store encodes them during the call; they stay here for FinishedResults. A second copy
  // goes to the store too: its rows are already there, so it only has its digests compared
  // (a difference marks the job nondeterministic) and is never stored twice.
  auto stored = std::make_shared<std::vector<TrialResult>>(std::move(results));
  store_->PutResultsAsync(
      job_id, *stored, [this, a, algorithm, n, stored, count, job_id](absl::Status s) {
        if (!count) {
          if (!s.ok()) {
            std::fprintf(stderr,
                         "alicebench-server: job %s: a second copy of a task of algorithm %d "
                         "was not checked: %s\n",
                         job_id.c_str(), algorithm, std::string(s.message()).c_str());
          }
          return;
        }
        std::lock_guard<std::mutex> lock(mu_);
        if (s.ok()) {
          a->done[algorithm] += n;
          KeepResults(*a, stored.get());
        } else {
          if (a->failure.ok()) a->failure = s;
          a->stop.store(true);
        }
        TaskFinished(*a, 1);
        Touch();
      },
      // Each digest is computed once already: by RunBlock in process, and for a remote task by
      // the Workers service when its results arrived (VerifyRemoteResults), never the worker's.
      DigestCheck::kTrusted);
  return count;
}

void JobManager::GiveUpTask(Active& a, const Task& task) {
  if (a.settled.emplace(std::make_pair(task.algorithm, task.first), /*with_results=*/false)
          .second) {
    TaskFinished(a, 1);
  }
}

void JobManager::TaskFinished(Active& a, int64_t n) {
  if (n <= 0) return;
  a.outstanding -= n;
  if (a.outstanding == 0 && !a.finishing) {
    a.finishing = true;
    to_finish_.push_back(a.id);
    changed_.notify_all();
  }
}

absl::StatusOr<std::vector<LeasedTaskInfo>> JobManager::LeaseTasks(
    const std::string& worker_id, int capacity, const std::string& code_version) {
  AB_RETURN_IF_ERROR(CheckAccepting());
  // What this worker may take, decided under mu_; the queue is then searched without mu_ (its
  // predicate runs under the queue's lock, which is taken under mu_ elsewhere).
  std::set<std::string> eligible;
  std::set<std::tuple<std::string, int, int64_t>> refused;
  {
    std::lock_guard<std::mutex> lock(mu_);
    ExpireLeasesLocked();
    for (const auto& [id, a] : active_) {
      if (a->stop.load() || (a->code_version != code_version && !a->allow_version_skew)) continue;
      eligible.insert(id);
      for (const auto& [alg, first, worker] : a->refused) {
        if (worker == worker_id) refused.insert({id, alg, first});
      }
    }
  }
  std::vector<LeasedTaskInfo> out;
  while (static_cast<int>(out.size()) < capacity && !eligible.empty()) {
    std::optional<Task> t = queue_->TryPopIf([&](const Task& task) {
      return eligible.count(task.job_id) > 0 &&
             refused.count({task.job_id, task.algorithm, task.first}) == 0;
    });
    if (!t) break;
    const std::shared_ptr<Active> a = BeginTask(*t);
    if (a == nullptr) continue;
    std::lock_guard<std::mutex> lock(mu_);
    LeasedTaskInfo info;
    info.lease_id = absl::StrFormat("%016x-%d", lease_nonce_, ++next_lease_);
    info.task = *t;
    info.spec_hash = a->spec_hash;
    info.deadline_ms = NowMs() + config_.lease_ms;
    leases_[info.lease_id] = Lease{*t, worker_id, SteadyMs() + config_.lease_ms, a};
    out.push_back(std::move(info));
  }
  return out;
}

int64_t JobManager::RenewLeases(const std::string& worker_id,
                                const std::vector<std::string>& lease_ids,
                                std::vector<std::string>* lost) {
  std::lock_guard<std::mutex> lock(mu_);
  ExpireLeasesLocked();
  const int64_t deadline = SteadyMs() + config_.lease_ms;
  for (const std::string& id : lease_ids) {
    auto it = leases_.find(id);
    if (it == leases_.end() || it->second.worker_id != worker_id || it->second.job->stop.load()) {
      lost->push_back(id);
      continue;
    }
    it->second.deadline = deadline;
  }
  return NowMs() + config_.lease_ms;
}

absl::StatusOr<bool> JobManager::CompleteLease(const std::string& worker_id,
                                               const std::string& lease_id, const VerifyFn& verify,
                                               int64_t cpu_ns, int64_t wall_ns) {
  Task task;
  std::shared_ptr<Active> a;
  {
    std::lock_guard<std::mutex> lock(mu_);
    ExpireLeasesLocked();
    auto it = leases_.find(lease_id);
    if (it == leases_.end()) {
      it = ended_leases_.find(lease_id);
      if (it == ended_leases_.end()) it = leases_.end();
    }
    if (it == leases_.end()) {
      return WithField(absl::NotFoundError(absl::StrCat(
                           "lease_id: lease ", lease_id,
                           " is unknown (its job has ended, or the server restarted)")),
                       "lease_id");
    }
    if (it->second.worker_id != worker_id) {
      return WithField(absl::FailedPreconditionError(absl::StrCat("worker_id: lease ", lease_id,
                                                                  " belongs to another worker")),
                       "worker_id");
    }
    task = it->second.task;
    a = it->second.job;
  }
  absl::StatusOr<std::vector<TrialResult>> results = verify(task, *a->exp);
  std::unique_lock<std::mutex> lock(mu_);
  auto live = leases_.find(lease_id);
  if (!results.ok()) {
    // Never again to this worker; the task runs elsewhere (a live lease's task is queued now;
    // an expired one's was queued when it expired).
    a->refused.insert({task.algorithm, task.first, worker_id});
    if (live != leases_.end()) EndLeaseLocked(live);
    return results.status();
  }
  if (live != leases_.end()) {
    ended_leases_.insert(leases_.extract(live));
  }
  lock.unlock();
  return TaskResults(a, task, std::move(*results), cpu_ns, wall_ns);
}

void JobManager::ReleaseLeases(const std::string& worker_id,
                               const std::vector<std::string>& lease_ids) {
  std::lock_guard<std::mutex> lock(mu_);
  for (const std::string& id : lease_ids) {
    auto it = leases_.find(id);
    if (it != leases_.end() && it->second.worker_id == worker_id) EndLeaseLocked(it);
  }
}

void JobManager::EndLeaseLocked(std::map<std::string, Lease>::iterator it) {
  const std::shared_ptr<Active> a = it->second.job;
  const Task task = it->second.task;
  ended_leases_.insert(leases_.extract(it));
  if (a->settled.count({task.algorithm, task.first}) > 0) return;
  if (a->stop.load()) {
    GiveUpTask(*a, task);
    return;
  }
  queue_->Push({task});
  if (executor_ != nullptr) executor_->Notify(1);
}

void JobManager::ExpireLeasesLocked() {
  const int64_t now = SteadyMs();
  for (auto it = leases_.begin(); it != leases_.end();) {
    auto next = std::next(it);
    if (it->second.deadline < now) EndLeaseLocked(it);
    it = next;
  }
}

void JobManager::EraseLeasesLocked(const std::string& job_id) {
  for (std::map<std::string, Lease>* m : {&leases_, &ended_leases_}) {
    for (auto it = m->begin(); it != m->end();) {
      it = it->second.task.job_id == job_id ? m->erase(it) : std::next(it);
    }
  }
}

absl::StatusOr<std::string> JobManager::SpecBytesByHash(uint64_t spec_hash) {
  std::lock_guard<std::mutex> lock(mu_);
  for (const auto& [id, a] : active_) {
    (void)id;
    if (a->spec_hash == spec_hash) return a->spec_bytes;
  }
  return WithField(absl::NotFoundError(absl::StrFormat(
                       "spec_hash: no queued or running job has the spec %016x", spec_hash)),
                   "spec_hash");
}

int64_t JobManager::LiveLeasesForTesting() {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int64_t>(leases_.size());
}

void JobManager::KeepResults(Active& job, std::vector<TrialResult>* stored) {
  if (!job.keep_results) return;
  int64_t bytes = 0;
  for (const TrialResult& r : *stored) bytes += ResultBytes(r);
  // One budget for every job being kept (several may run at once), as for the finished ones.
  if (kept_bytes_ + bytes > (config_.results_cache_mb << 20)) {
    job.keep_results = false;  // too large to keep: its queries read the store
    std::vector<TrialResult>().swap(job.kept);
    kept_bytes_ -= job.kept_bytes;
    job.kept_bytes = 0;
    return;
  }
  job.kept_bytes += bytes;
  kept_bytes_ += bytes;
  for (TrialResult& r : *stored) job.kept.push_back(std::move(r));
}

std::shared_ptr<const std::vector<TrialResult>> JobManager::FinishedResults(
    const std::string& job_id) {
  return finished_.Get(job_id);
}

void JobManager::FinisherLoop() {
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    // Woken at least every kLeaseCheck: a dead worker's lease expires (and its task is queued
    // again) even when no call comes in.
    changed_.wait_for(lock, kLeaseCheck, [this] { return !to_finish_.empty() || stopped_.load(); });
    if (!leases_.empty()) ExpireLeasesLocked();
    if (to_finish_.empty()) {
      if (stopped_.load()) return;
      continue;
    }
    std::string id = std::move(to_finish_.front());
    to_finish_.pop_front();
    lock.unlock();
    Finish(id);
    lock.lock();
  }
}

void JobManager::Finish(const std::string& id) {
  std::lock_guard<std::mutex> create_lock(create_mu_);
  std::shared_ptr<Active> a;
  JobState state = JobState::kFailed;
  std::string error;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = active_.find(id);
    if (it == active_.end()) return;
    a = it->second;
    int64_t done = 0;
    for (int64_t d : a->done) done += d;
    const int64_t total = a->trials * static_cast<int64_t>(a->done.size());
    if (a->cancel_requested) {
      state = JobState::kCancelled;  // already durable
    } else if (!a->failure.ok()) {
      state = JobState::kFailed;
      error = std::string(a->failure.message());
      // A full disk (SQLITE_FULL), an I/O error or any other store failure is not the job's
      // fault: every stored trial is kept, and ResumeJob runs the missing ones once the store
      // works again. (InvalidArgument is the spec's: a step without a comparator.)
      if (a->failure.code() != absl::StatusCode::kInvalidArgument) {
        absl::StrAppend(&error, " (resumable once the store has space: alicebench jobs resume ",
                        JobName(id), ")");
      }
    } else if (a->repairing && done == a->repair_target) {
      state = a->restore_state;
      error = a->restore_error;
    } else if (done == total) {
      state = JobState::kSucceeded;
    } else if (shutting_down_) {
      // Interrupted by the shutdown: stays RUNNING in the store and resumes at the next start.
      kept_bytes_ -= it->second->kept_bytes;
      active_.erase(it);
      EraseLeasesLocked(id);
      Touch();
      return;
    } else {
      state = JobState::kFailed;
      error = absl::StrCat("internal: the tasks ended with ", total - done, " trials missing");
    }
  }
  absl::Status s = absl::OkStatus();
  // kProcessCrash: an fsync here waited for every results frame the job wrote since the last
  // checkpoint (docs/storage.md, Durability, has the cost). A power loss that rolls this state back
  // rolls back no less than what came after it, so the job is RUNNING with a prefix of its
  // trials and resumes; a kill -9 loses nothing (docs/storage.md, Durability).
  // A repair that restores CANCELLED must store it; a cancel stored it already.
  if (!(state == JobState::kCancelled && a->cancel_requested)) {
    s = store_->SetJobState(id, state, error, Store::Durability::kProcessCrash);
  }
  std::lock_guard<std::mutex> lock(mu_);
  if (!s.ok()) {
    // The state could not be stored: the job stays unfinished in the store and resumes (and
    // finishes) at the next start; forget it here.
    std::fprintf(stderr, "alicebench-server: job %s: storing state %s failed: %s\n", id.c_str(),
                 JobStateName(state), std::string(s.message()).c_str());
  } else if (state == JobState::kSucceeded && a->keep_results &&
             static_cast<int64_t>(a->kept.size()) ==
                 a->trials * static_cast<int64_t>(a->done.size())) {
    // Before the job leaves active_: StateOf says SUCCEEDED only once this is in place.
    finished_.Put(id, std::move(a->kept), a->kept_bytes);
  }
  experiments_.Put(id, a->exp);
  kept_bytes_ -= a->kept_bytes;
  active_.erase(id);
  EraseLeasesLocked(id);
  Touch();
}

void JobManager::Touch() {
  ++version_;
  changed_.notify_all();
  if (watch_hub_ != nullptr) watch_hub_->Notify();
}

absl::StatusOr<std::shared_ptr<const Experiment>> JobManager::ExperimentOf(
    const std::string& job_id) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = active_.find(job_id);
    if (it != active_.end()) return it->second->exp;
  }
  if (std::shared_ptr<const Experiment> e = experiments_.Get(job_id)) return e;
  absl::StatusOr<JobRecord> rec = store_->GetJob(job_id);
  if (!rec.ok()) {
    if (rec.status().code() == absl::StatusCode::kNotFound) {
      return WithField(WithReason(rec.status(), kReasonJobNotFound, {{"job", JobName(job_id)}}),
                       "job");
    }
    return rec.status();
  }
  v1::ExperimentSpec spec;
  if (!spec.ParseFromString(rec->spec_bytes)) {
    return absl::DataLossError(absl::StrCat("job ", job_id, ": the stored spec does not parse"));
  }
  // Queries read J* and the schedule's kind, never the per-step dynamics: no Prepare().
  absl::StatusOr<std::shared_ptr<const Experiment>> exp =
      Experiment::Create(spec, /*prepare=*/false);
  if (!exp.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("job ", job_id, ": the stored spec no longer validates: ",
                     exp.status().message()));
  }
  experiments_.Put(job_id, *exp);
  return *exp;
}

absl::StatusOr<JobState> JobManager::StateOf(const std::string& job_id) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = active_.find(job_id);
    if (it != active_.end()) return it->second->state;
  }
  AB_ASSIGN_OR_RETURN(const JobRecord rec, store_->GetJob(job_id));
  return rec.state;
}

absl::StatusOr<JobInfo> JobManager::WaitJob(const std::string& id, absl::Duration timeout,
                                            const std::function<bool()>& abandoned) {
  const absl::Duration max_wait = absl::Milliseconds(config_.max_wait_ms);
  if (timeout == absl::ZeroDuration() || timeout > max_wait) timeout = max_wait;
  const auto deadline =
      std::chrono::steady_clock::now() + absl::ToChronoMilliseconds(timeout);
  for (;;) {
    // The version is taken before the state is read: a change between the two then wakes the
    // wait below at once (taken after, it was lost and the wait ran to the deadline).
    uint64_t seen;
    {
      std::lock_guard<std::mutex> lock(mu_);
      seen = version_;
    }
    absl::StatusOr<JobInfo> job = GetJob(id);
    if (!job.ok() || IsTerminal(job->progress.state)) return job;
    std::unique_lock<std::mutex> lock(mu_);
    while (version_ == seen && !shutting_down_) {
      const auto now = std::chrono::steady_clock::now();
      if (now >= deadline || (abandoned && abandoned())) break;
      changed_.wait_for(lock, std::min<std::chrono::steady_clock::duration>(kAbandonPoll,
                                                                              deadline - now));
    }
    if (shutting_down_) {
      return WithReason(absl::UnavailableError("the server is shutting down"),
                        kReasonShuttingDown);
    }
    if (std::chrono::steady_clock::now() >= deadline || (abandoned && abandoned())) {
      lock.unlock();
      return GetJob(id);
    }
  }
}

absl::Status JobManager::WatchJob(const std::string& id, const std::string& peer,
                                  WatchHub::Stream* stream) {
  return watch_hub_->Open(id, peer, stream);
}

int64_t JobManager::ActiveJobsForTesting() {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int64_t>(active_.size());
}

void JobManager::BeginShutdown() {
  std::lock_guard<std::mutex> lock(mu_);
  if (shutting_down_) return;
  shutting_down_ = true;
  for (auto& [id, a] : active_) {
    (void)id;
    a->stop.store(true);
  }
  watch_hub_->BeginShutdown();
  Touch();
}

void JobManager::Shutdown() {
  if (stopped_.load()) return;
  BeginShutdown();
  if (executor_ != nullptr) executor_->Stop();
  // The running tasks have handed their results to the store: wait until they are durable
  // (their callbacks update the jobs), then let the finisher drain and stop.
  (void)store_->Flush();
  {
    std::lock_guard<std::mutex> lock(mu_);
    stopped_.store(true);
    changed_.notify_all();
  }
  if (finisher_.joinable()) finisher_.join();
  // Last: ServiceServer shuts gRPC down before this, and its reactors need the dispatcher
  // until then.
  watch_hub_->Stop();
}

}  // namespace alicebench
