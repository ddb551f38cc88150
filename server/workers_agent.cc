#include "server/workers_agent.h"

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cinttypes>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <map>
#include <mutex>
#include <random>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "alicebench/v1/workers.grpc.pb.h"
#include "server/fingerprint.h"
#include "server/job_manager.h"
#include "server/trial_codec.h"
#include "tbb/global_control.h"
#include "tbb/task_arena.h"
#include "worker/common/clock.h"
#include "worker/experiment/experiment.h"
#include "worker/model/spec_io.h"
#include "worker/runner/runner.h"

namespace alicebench {
namespace {

using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

// Reconnecting: the first retry after kBackoffMin, doubling up to kBackoffMax (a restarting
// server is back within seconds; a longer gap only delays the worker's first lease), each delay
// drawn from [1/2, 1] of its step so that many workers do not retry in lock step.
constexpr milliseconds kBackoffMin(100);
constexpr milliseconds kBackoffMax(5'000);
// With nothing pending, the worker asks again this often: short next to a task's run time.
constexpr milliseconds kIdlePoll(200);
// The main loop's tick: heartbeats, leases and the stop flag are looked at this often.
constexpr milliseconds kTick(20);
// Each RPC's deadline: a server that does not answer within it counts as away.
constexpr milliseconds kRpcDeadline(10'000);
// A Complete the server did not receive is retried this many times (with the backoff) before
// the task is given up (its lease then expires and the task runs again elsewhere).
constexpr int kCompleteAttempts = 8;

class Backoff {
 public:
  Backoff() : rng_(std::random_device{}()) {}
  milliseconds Next() {
    const int64_t step = std::min<int64_t>(kBackoffMax.count(), kBackoffMin.count() << shift_);
    if (step < kBackoffMax.count()) ++shift_;
    std::uniform_int_distribution<int64_t> d(step / 2, step);
    return milliseconds(d(rng_));
  }
  void Reset() { shift_ = 0; }

 private:
  std::mt19937_64 rng_;
  int shift_ = 0;
};

// The server is away or slow (not: it refused the request).
bool Retryable(const grpc::Status& s) {
  return s.error_code() == grpc::StatusCode::UNAVAILABLE ||
         s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED;
}

void SetDeadline(grpc::ClientContext* ctx) {
  ctx->set_deadline(std::chrono::system_clock::now() + kRpcDeadline);
}

// A spec fetched by hash, with what its tasks share.
struct SpecEntry {
  std::shared_ptr<const Experiment> exp;
  std::unique_ptr<SharedBlocks> shared;
};

class Worker {
 public:
  Worker(const WorkerOptions& o, std::shared_ptr<grpc::Channel> channel,
         const std::atomic<bool>* stop)
      : o_(o),
        stop_(stop),
        stub_(v1::Workers::NewStub(std::move(channel))),
        global_control_(tbb::global_control::max_allowed_parallelism,
                        static_cast<size_t>(o.threads) + 1),
        arena_(o.threads, /*reserved_for_masters=*/0) {
    const PlatformFingerprint& p = ThisPlatform();
    fingerprint_ = absl::StrFormat("%016x", p.digest);
  }

  int Run();

 private:
  struct Running {
    v1::LeasedTask task;
    std::atomic<bool> cancel{false};
    bool lost = false;  // guarded by mu_: the server said the lease is gone
  };

  void Heartbeat();
  bool LeaseMore(Backoff* backoff, Clock::time_point* next_lease);
  void RunTask(const std::shared_ptr<Running>& r);
  absl::StatusOr<std::shared_ptr<SpecEntry>> Spec(const std::string& hash);
  void Finished(const std::string& lease_id, bool release);
  void Log(const std::string& line) {
    std::fprintf(stderr, "alicebench-worker %s: %s\n", o_.worker_id.c_str(), line.c_str());
  }

  const WorkerOptions o_;
  const std::atomic<bool>* stop_;
  std::unique_ptr<v1::Workers::Stub> stub_;
  std::string fingerprint_;
  // TBB's default worker count is one less than the cores; enqueued arena jobs only get
  // workers, so the limit is raised to `threads` (as server/task_queue.cc's executor does).
  tbb::global_control global_control_;
  tbb::task_arena arena_;
  // The server's LeaseResponse says; until the first one, a beat has nothing to renew.
  int64_t heartbeat_ms_ = kTick.count();

  std::mutex mu_;
  std::condition_variable changed_;
  std::map<std::string, std::shared_ptr<Running>> running_;  // by lease id
  std::vector<std::string> to_release_;                      // leases given back at the end
  Clock::time_point last_busy_ = Clock::now();

  std::mutex spec_mu_;  // one fetch at a time; a spec is fetched once
  std::map<std::string, std::shared_ptr<SpecEntry>> specs_;
};

absl::StatusOr<std::shared_ptr<SpecEntry>> Worker::Spec(const std::string& hash) {
  std::lock_guard<std::mutex> lock(spec_mu_);
  auto it = specs_.find(hash);
  if (it != specs_.end()) return it->second;
  v1::GetSpecRequest req;
  req.set_spec_hash(hash);
  v1::GetSpecResponse resp;
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  const grpc::Status s = stub_->GetSpec(&ctx, req, &resp);
  if (!s.ok()) return absl::UnavailableError(absl::StrCat("GetSpec: ", s.error_message()));
  v1::ExperimentSpec spec;
  if (!spec.ParseFromString(resp.spec())) return absl::DataLossError("GetSpec: does not parse");
  if (absl::StrFormat("%016x", SpecHash(spec)) != hash) {
    return absl::DataLossError(absl::StrCat("GetSpec: the spec's hash is not ", hash));
  }
  absl::StatusOr<std::shared_ptr<const Experiment>> exp =
      Experiment::Create(spec, /*prepare=*/true);
  if (!exp.ok()) return exp.status();
  auto entry = std::make_shared<SpecEntry>();
  entry->exp = *exp;
  entry->shared = std::make_unique<SharedBlocks>(**exp);
  specs_[hash] = entry;
  return entry;
}

void Worker::Finished(const std::string& lease_id, bool release) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = running_.find(lease_id);
  if (it != running_.end()) {
    if (release && !it->second->lost) to_release_.push_back(lease_id);
    running_.erase(it);
  }
  last_busy_ = Clock::now();
  changed_.notify_all();
}

void Worker::RunTask(const std::shared_ptr<Running>& r) {
  const v1::LeasedTask& t = r->task;
  absl::StatusOr<std::shared_ptr<SpecEntry>> spec = Spec(t.spec_hash());
  if (!spec.ok()) {
    Log(absl::StrCat("lease ", t.lease_id(), ": ", spec.status().message()));
    Finished(t.lease_id(), /*release=*/true);
    return;
  }
  const Experiment& exp = *(*spec)->exp;
  if (t.algorithm() < 0 || t.algorithm() >= static_cast<int>(exp.algorithms().size()) ||
      t.first_trial() < 0 || t.trial_count() < 1 ||
      t.first_trial() + t.trial_count() > exp.trials()) {
    Log(absl::StrCat("lease ", t.lease_id(), ": the task is outside its spec"));
    Finished(t.lease_id(), /*release=*/true);
    return;
  }
  const std::shared_ptr<const SharedBlock> shared =
      (*spec)->shared->Get(t.first_trial(), t.trial_count());
  // Timed as the server's executor times a task (server/job_manager.cc): RunBlock's thread CPU
  // without the shared draws.
  const auto wall_start = Clock::now();
  const int64_t cpu_start = ThreadCpuNs();
  const int64_t draws_start = SharedDrawCpuNs();
  std::vector<TrialResult> results =
      RunBlock(exp, t.algorithm(), t.first_trial(), t.trial_count(), &r->cancel, shared.get());
  const int64_t cpu_ns = ThreadCpuNs() - cpu_start - (SharedDrawCpuNs() - draws_start);
  const int64_t wall_ns =
      std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - wall_start).count();
  if (r->cancel.load() || static_cast<int64_t>(results.size()) != t.trial_count()) {
    Finished(t.lease_id(), /*release=*/true);  // stopped, or the lease was lost
    return;
  }
  v1::CompleteRequest req;
  req.set_worker_id(o_.worker_id);
  req.set_lease_id(t.lease_id());
  req.set_cpu_ns(cpu_ns);
  req.set_wall_ns(wall_ns);
  for (TrialResult& res : results) {
    if (o_.damage_results_for_testing && !res.cum_cost.empty()) {
      uint64_t bits;
      std::memcpy(&bits, &res.cum_cost.back(), sizeof bits);
      bits ^= 1;
      std::memcpy(&res.cum_cost.back(), &bits, sizeof bits);
    }
    absl::StatusOr<std::string> blob = EncodeTrialSeries(res);
    if (!blob.ok()) {
      Log(absl::StrCat("lease ", t.lease_id(), ": ", blob.status().message()));
      Finished(t.lease_id(), /*release=*/true);
      return;
    }
    v1::RemoteTrial* out = req.add_results();
    out->set_trial(res.trial);
    out->set_series(std::move(*blob));
  }
  Backoff backoff;
  for (int attempt = 1;; ++attempt) {
    v1::CompleteResponse resp;
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    const grpc::Status s = stub_->Complete(&ctx, req, &resp);
    if (s.ok()) break;
    if (!Retryable(s) || attempt == kCompleteAttempts) {
      // Refused (damaged results, an unknown lease) or the server stays away: the lease
      // expires and the task runs again; nothing is lost.
      Log(absl::StrCat("lease ", t.lease_id(), ": Complete: ", s.error_message()));
      break;
    }
    std::this_thread::sleep_for(backoff.Next());
  }
  Finished(t.lease_id(), /*release=*/false);
}

void Worker::Heartbeat() {
  v1::HeartbeatRequest req;
  req.set_worker_id(o_.worker_id);
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& [id, r] : running_) {
      if (!r->lost) req.add_lease_ids(id);
    }
  }
  if (req.lease_ids_size() == 0) return;
  v1::HeartbeatResponse resp;
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  if (!stub_->Heartbeat(&ctx, req, &resp).ok()) return;  // retried at the next beat
  std::lock_guard<std::mutex> lock(mu_);
  for (const std::string& id : resp.lost_lease_ids()) {
    auto it = running_.find(id);
    if (it == running_.end()) continue;
    it->second->lost = true;
    it->second->cancel.store(true);  // RunBlock stops between trials; nothing is sent
  }
}

bool Worker::LeaseMore(Backoff* backoff, Clock::time_point* next_lease) {
  int free;
  {
    std::lock_guard<std::mutex> lock(mu_);
    free = o_.threads - static_cast<int>(running_.size());
  }
  if (free <= 0) return false;
  v1::LeaseRequest req;
  req.set_worker_id(o_.worker_id);
  req.set_capacity(free);
  req.set_code_version(CodeVersion());
  req.set_platform_fingerprint(fingerprint_);
  v1::LeaseResponse resp;
  grpc::ClientContext ctx;
  SetDeadline(&ctx);
  const grpc::Status s = stub_->Lease(&ctx, req, &resp);
  if (!s.ok()) {
    const milliseconds delay = backoff->Next();
    Log(absl::StrCat("Lease: ", s.error_message(), "; again in ", delay.count(), " ms"));
    *next_lease = Clock::now() + delay;
    return false;
  }
  backoff->Reset();
  if (resp.heartbeat_interval_ms() > 0) heartbeat_ms_ = resp.heartbeat_interval_ms();
  if (resp.tasks_size() == 0) {
    *next_lease = Clock::now() + kIdlePoll;
    return false;
  }
  for (const v1::LeasedTask& t : resp.tasks()) {
    auto r = std::make_shared<Running>();
    r->task = t;
    {
      std::lock_guard<std::mutex> lock(mu_);
      running_[t.lease_id()] = r;
      last_busy_ = Clock::now();
    }
    arena_.enqueue([this, r] { RunTask(r); });
  }
  return true;
}

int Worker::Run() {
  Log(absl::StrCat("serving ", o_.server, " with ", o_.threads, " threads, code version ",
                   CodeVersion()));
  Backoff backoff;
  Clock::time_point next_lease = Clock::now();
  Clock::time_point last_beat = Clock::now();
  while (!stop_->load()) {
    const Clock::time_point now = Clock::now();
    // Against the interval the last LeaseResponse gave (a lease just taken is renewed in time).
    if (now - last_beat >= milliseconds(heartbeat_ms_)) {
      Heartbeat();
      last_beat = now;
    }
    if (now >= next_lease) LeaseMore(&backoff, &next_lease);
    std::unique_lock<std::mutex> lock(mu_);
    if (!to_release_.empty()) {
      v1::ReleaseRequest req;
      req.set_worker_id(o_.worker_id);
      for (std::string& id : to_release_) req.add_lease_ids(std::move(id));
      to_release_.clear();
      lock.unlock();
      v1::ReleaseResponse resp;
      grpc::ClientContext ctx;
      SetDeadline(&ctx);
      // A lost Release costs only time: the leases expire and their tasks run again.
      (void)stub_->Release(&ctx, req, &resp);
      lock.lock();
    }
    if (o_.exit_when_idle_seconds > 0 && running_.empty() &&
        Clock::now() - last_busy_ >= std::chrono::duration<double>(o_.exit_when_idle_seconds)) {
      Log("idle: exiting");
      return 0;
    }
    changed_.wait_for(lock, kTick);
  }
  // Stop: every task stops between trials; what did not complete is given back at once.
  std::vector<std::string> release;
  {
    std::unique_lock<std::mutex> lock(mu_);
    for (auto& [id, r] : running_) r->cancel.store(true);
    changed_.wait(lock, [this] { return running_.empty(); });
    release.swap(to_release_);
  }
  if (!release.empty()) {
    v1::ReleaseRequest req;
    req.set_worker_id(o_.worker_id);
    for (const std::string& id : release) req.add_lease_ids(id);
    v1::ReleaseResponse resp;
    grpc::ClientContext ctx;
    SetDeadline(&ctx);
    const grpc::Status s = stub_->Release(&ctx, req, &resp);
    Log(absl::StrCat(
        "stopping: released ", release.size(), " leases",
        s.ok() ? ""
               : absl::StrCat(" (Release failed: ", s.error_message(), "; they expire instead)")));
  }
  return 0;
}

}  // namespace

int RunWorker(const WorkerOptions& options, const std::atomic<bool>* stop) {
  WorkerOptions o = options;
  if (o.threads < 1) o.threads = 1;
  if (o.worker_id.empty()) {
    char host[256] = {0};
    if (gethostname(host, sizeof host - 1) != 0) host[0] = '\0';
    o.worker_id = absl::StrCat(host, ":", getpid());
  }
  // The channel's message limit (kMaxChannelMessageBytes) holds a task's results.
  absl::StatusOr<std::shared_ptr<grpc::Channel>> channel = MakeChannel(o.server, o.channel);
  if (!channel.ok()) {
    std::fprintf(stderr, "alicebench-worker: %s\n", std::string(channel.status().message()).c_str());
    return 1;
  }
  Worker w(o, *std::move(channel), stop);
  return w.Run();
}

}  // namespace alicebench
