// Remote workers end to end (issue 12, docs/scale-out.md): a real alicebench-server with
// server.threads = 0 (lease only) and alicebench-worker processes on loopback. Every job must
// end with exactly the trials and digests of an uninterrupted single-process run (RunExperiment
// on the same spec), whatever happens to the workers: kill -9 mid-lease, SIGSTOP past the
// lease, damaged results, SIGTERM.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <map>
#include <random>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/time.h"
#include "alicebench/v1/service.pb.h"
#include "alicebench/v1/workers.grpc.pb.h"
#include "client/service_client.h"
#include "gtest/gtest.h"
#include "tests/e2e/e2e_util.h"
#include "worker/experiment/experiment.h"
#include "worker/runner/runner.h"

#ifndef ALICEBENCH_SERVER_BIN
#error "ALICEBENCH_SERVER_BIN must name the alicebench-server binary"
#endif
#ifndef ALICEBENCH_WORKER_BIN
#error "ALICEBENCH_WORKER_BIN must name the alicebench-worker binary"
#endif

namespace alicebench {
namespace {

using testing::SmallSpec;
using testing::TempDir;

constexpr int kStartTimeoutMs = 20'000;
// A job of these tests takes a few seconds of CPU; a run that needs more than this is stuck.
constexpr auto kJobTimeout = std::chrono::seconds(240);
// The bar for kill -9 of workers over one job.
constexpr int kKills = 10;
// Short leases, so a killed or stopped worker's tasks are issued again quickly (the server's
// minimum is 400 ms).
constexpr int kShortLeaseMs = 600;
// Nothing is in flight when a test stops its server: a short grace keeps the tests short.
constexpr int kShutdownGraceMs = 500;

struct Child {
  pid_t pid = -1;
  std::string address;
};

void WriteConfig(const std::string& path, const std::string& db, const std::string& extra) {
  FILE* f = std::fopen(path.c_str(), "w");
  ASSERT_NE(f, nullptr);
  std::fprintf(f, "[server]\nlisten = \"127.0.0.1:0\"\ndb = \"%s\"\n%s", db.c_str(), extra.c_str());
  std::fclose(f);
}

// Starts the server and reads "listening on HOST:PORT" from its stdout.
Child StartServer(const std::string& config) {
  int out[2];
  EXPECT_EQ(pipe(out), 0);
  const pid_t pid = fork();
  if (pid == 0) {
    dup2(out[1], STDOUT_FILENO);
    close(out[0]);
    close(out[1]);
    execl(ALICEBENCH_SERVER_BIN, ALICEBENCH_SERVER_BIN, "--config", config.c_str(),
          static_cast<char*>(nullptr));
    _exit(127);
  }
  close(out[1]);
  Child c;
  c.pid = pid;
  std::string line;
  const auto deadline =
      std::chrono::steady_clock::now() + std::chrono::milliseconds(kStartTimeoutMs);
  while (std::chrono::steady_clock::now() < deadline) {
    pollfd p{out[0], POLLIN, 0};
    if (poll(&p, 1, 100) <= 0) continue;
    char ch;
    if (read(out[0], &ch, 1) <= 0) break;
    if (ch == '\n') {
      if (line.rfind("listening on ", 0) == 0) {
        c.address = line.substr(13);
        break;
      }
      line.clear();
    } else {
      line.push_back(ch);
    }
  }
  close(out[0]);
  EXPECT_FALSE(c.address.empty()) << "the server did not start";
  return c;
}

// A worker process; its stderr goes to `log` (appended).
pid_t StartWorker(const std::string& address, const std::string& id, const std::string& log,
                  std::vector<std::string> extra = {}) {
  const pid_t pid = fork();
  if (pid == 0) {
    const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0600);
    if (fd >= 0) dup2(fd, STDERR_FILENO);
    std::vector<std::string> args = {ALICEBENCH_WORKER_BIN, "--server", address, "--threads", "1",
                                     "--worker-id",         id};
    for (std::string& e : extra) args.push_back(std::move(e));
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(ALICEBENCH_WORKER_BIN, argv.data());
    _exit(127);
  }
  return pid;
}

// Waits for the process and returns its exit status (-1: killed by a signal or timed out).
int WaitExit(pid_t pid, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    int status = 0;
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  kill(pid, SIGKILL);
  waitpid(pid, nullptr, 0);
  return -1;
}

void Kill9(pid_t pid) {
  ASSERT_EQ(kill(pid, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  EXPECT_TRUE(WIFSIGNALED(status));
}

absl::StatusOr<v1::Job> Submit(ServiceClient& client, const v1::ExperimentSpec& spec,
                               std::map<std::string, std::string> labels = {}) {
  v1::CreateJobRequest req;
  *req.mutable_spec() = spec;
  for (auto& [k, v] : labels) (*req.mutable_labels())[k] = v;
  return client.CreateJob(req);
}

int64_t Done(ServiceClient& client, const std::string& job) {
  absl::StatusOr<v1::Job> j = client.GetJob(job);
  return j.ok() ? j->progress().trials_done() : -1;
}

v1::Job WaitEnd(ServiceClient& client, const std::string& job) {
  const auto give_up = std::chrono::steady_clock::now() + kJobTimeout;
  for (;;) {
    absl::StatusOr<v1::Job> j = client.WaitJob(job, absl::Seconds(5));
    EXPECT_TRUE(j.ok()) << j.status();
    if (!j.ok()) return v1::Job();
    if (j->state() == v1::Job::SUCCEEDED || j->state() == v1::Job::FAILED ||
        j->state() == v1::Job::CANCELLED || std::chrono::steady_clock::now() > give_up) {
      return *j;
    }
  }
}

// (algorithm label, trial) -> digest of every stored trial; a trial listed twice fails.
std::map<std::pair<std::string, int64_t>, std::string> StoredDigests(ServiceClient& client,
                                                                     const std::string& job) {
  std::map<std::pair<std::string, int64_t>, std::string> out;
  v1::ListTrialsRequest req;
  req.set_job(job);
  req.set_page_size(1000);
  for (;;) {
    absl::StatusOr<v1::ListTrialsResponse> page = client.ListTrials(req);
    EXPECT_TRUE(page.ok()) << page.status();
    if (!page.ok()) return out;
    for (const v1::TrialSummary& t : page->trials()) {
      EXPECT_TRUE(t.problem().empty()) << t.problem();
      EXPECT_TRUE(out.emplace(std::make_pair(t.algorithm(), t.trial()), t.digest()).second)
          << "trial listed twice: " << t.algorithm() << " " << t.trial();
    }
    if (page->next_page_token().empty()) return out;
    req.set_page_token(page->next_page_token());
  }
}

// The same from one uninterrupted single-process run of the spec.
std::map<std::pair<std::string, int64_t>, std::string> ExpectedDigests(
    const v1::ExperimentSpec& spec) {
  std::map<std::pair<std::string, int64_t>, std::string> out;
  absl::StatusOr<std::shared_ptr<const Experiment>> exp = Experiment::Create(spec);
  EXPECT_TRUE(exp.ok()) << exp.status();
  if (!exp.ok()) return out;
  RunOptions o;
  o.threads = 2;
  for (const TrialResult& r : RunExperiment(**exp, o)) {
    out[{(*exp)->algorithms()[r.algorithm].label, r.trial}] = absl::StrFormat("%016x", r.digest);
  }
  return out;
}

void ExpectExactlyTheSingleProcessRun(ServiceClient& client, const std::string& job,
                                      const v1::ExperimentSpec& spec) {
  absl::StatusOr<v1::Job> j = client.GetJob(job);
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ(j->state(), v1::Job::SUCCEEDED) << j->error().message();
  EXPECT_FALSE(j->nondeterministic());
  const auto stored = StoredDigests(client, job);
  const auto expected = ExpectedDigests(spec);
  EXPECT_EQ(stored.size(), expected.size());
  EXPECT_TRUE(stored == expected) << "the stored digests differ from a single-process run";
  EXPECT_EQ(j->progress().trials_done(), static_cast<int64_t>(expected.size()));
}

class WorkersTest : public ::testing::Test {
 protected:
  void StartLeaseOnlyServer(int64_t lease_ms, int64_t block_size = 4) {
    WriteConfig(config_, db_,
                absl::StrCat("threads = 0\nblock_size = ", block_size, "\nlease_ms = ", lease_ms,
                             "\nshutdown_grace_ms = ", kShutdownGraceMs, "\n"));
    server_ = StartServer(config_);
    ASSERT_FALSE(server_.address.empty());
    client_ = ServiceClient::Connect(server_.address, absl::Seconds(20));
  }
  void TearDown() override {
    for (pid_t w : workers_) {
      if (kill(w, SIGKILL) == 0) waitpid(w, nullptr, 0);
    }
    if (server_.pid > 0) {
      kill(server_.pid, SIGTERM);
      WaitExit(server_.pid, std::chrono::seconds(20));
    }
  }
  pid_t Worker(const std::string& id, std::vector<std::string> extra = {}) {
    const pid_t pid = StartWorker(server_.address, id, log_, std::move(extra));
    workers_.push_back(pid);
    return pid;
  }
  void Forget(pid_t pid) { std::erase(workers_, pid); }

  TempDir dir_;
  const std::string db_ = dir_.File("workers.db");
  const std::string config_ = dir_.File("server.toml");
  const std::string log_ = dir_.File("workers.log");
  Child server_;
  std::unique_ptr<ServiceClient> client_;
  std::vector<pid_t> workers_;
};

TEST_F(WorkersTest, TwoWorkersOnALeaseOnlyServerGiveTheSingleProcessDigests) {
  ASSERT_NO_FATAL_FAILURE(StartLeaseOnlyServer(/*lease_ms=*/10'000));
  const v1::ExperimentSpec spec = SmallSpec(/*trials=*/48, /*horizon=*/300, /*seed=*/5);
  absl::StatusOr<v1::Job> job = Submit(*client_, spec);
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_FALSE(job->allow_version_skew());
  const pid_t a = Worker("a", {"--exit-when-idle", "2"});
  const pid_t b = Worker("b", {"--exit-when-idle", "2"});
  WaitEnd(*client_, job->name());
  ExpectExactlyTheSingleProcessRun(*client_, job->name(), spec);
  // Idle workers exit by themselves, cleanly.
  EXPECT_EQ(WaitExit(a, std::chrono::seconds(30)), 0);
  EXPECT_EQ(WaitExit(b, std::chrono::seconds(30)), 0);
  Forget(a);
  Forget(b);
}

TEST_F(WorkersTest, KillNineOfWorkersMidLeaseLosesAndDuplicatesNothing) {
  ASSERT_NO_FATAL_FAILURE(StartLeaseOnlyServer(kShortLeaseMs, /*block_size=*/3));
  const uint64_t seed = std::random_device{}();
  std::printf("kill schedule seed %llu\n", static_cast<unsigned long long>(seed));
  std::mt19937_64 rng(seed);
  const v1::ExperimentSpec spec = SmallSpec(/*trials=*/400, /*horizon=*/400, /*seed=*/11);
  const int64_t total = 2 * spec.trials();
  absl::StatusOr<v1::Job> job = Submit(*client_, spec);
  ASSERT_TRUE(job.ok()) << job.status();
  std::vector<pid_t> live = {Worker("w0"), Worker("w1")};
  int kills_while_running = 0;
  for (int k = 0; k < kKills; ++k) {
    // Each kill after some more progress (a few blocks), at a random moment of a lease.
    const int64_t target = Done(*client_, job->name()) + total / (2 * kKills);
    const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (Done(*client_, job->name()) < target && std::chrono::steady_clock::now() < give_up) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(rng() % 40));
    if (Done(*client_, job->name()) < total) ++kills_while_running;
    const size_t victim = rng() % live.size();
    Kill9(live[victim]);
    Forget(live[victim]);
    live[victim] = Worker(absl::StrCat("w", 2 + k));
  }
  EXPECT_GE(kills_while_running, kKills / 2) << "the job ended before most kills";
  WaitEnd(*client_, job->name());
  ExpectExactlyTheSingleProcessRun(*client_, job->name(), spec);
}

TEST_F(WorkersTest, AWorkerStoppedPastItsLeaseIsHarmlessWhenResumed) {
  ASSERT_NO_FATAL_FAILURE(StartLeaseOnlyServer(kShortLeaseMs));
  const v1::ExperimentSpec spec = SmallSpec(/*trials=*/120, /*horizon=*/400, /*seed=*/13);
  absl::StatusOr<v1::Job> job = Submit(*client_, spec);
  ASSERT_TRUE(job.ok()) << job.status();
  const pid_t paused = Worker("paused");
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (Done(*client_, job->name()) < 8 && std::chrono::steady_clock::now() < give_up) {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_EQ(kill(paused, SIGSTOP), 0);  // mid-task: it holds a lease
  const pid_t other = Worker("other");
  // Well past the lease: its task is issued to the other worker meanwhile.
  std::this_thread::sleep_for(std::chrono::milliseconds(4 * kShortLeaseMs));
  ASSERT_EQ(kill(paused, SIGCONT), 0);
  WaitEnd(*client_, job->name());
  ExpectExactlyTheSingleProcessRun(*client_, job->name(), spec);
  // Both still serve, and stop cleanly.
  for (pid_t w : {paused, other}) {
    ASSERT_EQ(kill(w, SIGTERM), 0);
    EXPECT_EQ(WaitExit(w, std::chrono::seconds(30)), 0);
    Forget(w);
  }
}

TEST_F(WorkersTest, DamagedResultsAreRefusedAndTheirTasksRunElsewhere) {
  ASSERT_NO_FATAL_FAILURE(StartLeaseOnlyServer(/*lease_ms=*/10'000));
  const v1::ExperimentSpec spec = SmallSpec(/*trials=*/40, /*horizon=*/200, /*seed=*/17);
  absl::StatusOr<v1::Job> job = Submit(*client_, spec);
  ASSERT_TRUE(job.ok()) << job.status();
  // The damaging worker starts first, so it leases (and damages) tasks before the honest one
  // is there.
  Worker("damaging", {"--damage-results-for-testing"});
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  Worker("honest");
  WaitEnd(*client_, job->name());
  ExpectExactlyTheSingleProcessRun(*client_, job->name(), spec);
  const std::string log = testing::ReadFile(log_);
  EXPECT_NE(log.find("does not match its series"), std::string::npos)
      << "no damaged result was refused:\n"
      << log;
}

TEST_F(WorkersTest, SigtermReleasesTheLeasesAtOnce) {
  // A lease far longer than the test: the job can only finish in time if the stopped
  // worker's leases were released.
  constexpr int64_t kLongLeaseMs = 600'000;
  ASSERT_NO_FATAL_FAILURE(StartLeaseOnlyServer(kLongLeaseMs, /*block_size=*/50));
  const v1::ExperimentSpec spec = SmallSpec(/*trials=*/100, /*horizon=*/2000, /*seed=*/19);
  absl::StatusOr<v1::Job> job = Submit(*client_, spec);
  ASSERT_TRUE(job.ok()) << job.status();
  const pid_t first = Worker("first");
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  for (;;) {
    absl::StatusOr<v1::Job> j = client_->GetJob(job->name());
    ASSERT_TRUE(j.ok()) << j.status();
    if (j->state() == v1::Job::RUNNING || std::chrono::steady_clock::now() > give_up) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  ASSERT_EQ(kill(first, SIGTERM), 0);
  EXPECT_EQ(WaitExit(first, std::chrono::seconds(30)), 0);
  Forget(first);
  ASSERT_LT(Done(*client_, job->name()), 2 * spec.trials()) << "the job ended before SIGTERM";
  Worker("second");
  const v1::Job end = WaitEnd(*client_, job->name());
  EXPECT_EQ(end.state(), v1::Job::SUCCEEDED);
  ExpectExactlyTheSingleProcessRun(*client_, job->name(), spec);
}

TEST_F(WorkersTest, VersionSkewIsRefusedUnlessTheJobAllowsIt) {
  ASSERT_NO_FATAL_FAILURE(StartLeaseOnlyServer(/*lease_ms=*/10'000));
  const v1::ExperimentSpec spec = SmallSpec(/*trials=*/4, /*horizon=*/50, /*seed=*/23);
  absl::StatusOr<v1::Job> strict = Submit(*client_, spec);
  ASSERT_TRUE(strict.ok()) << strict.status();
  auto stub = v1::Workers::NewStub(
      grpc::CreateChannel(server_.address, grpc::InsecureChannelCredentials()));
  auto lease = [&](const std::string& version) {
    v1::LeaseRequest req;
    req.set_worker_id("skewed");
    req.set_capacity(8);
    req.set_code_version(version);
    v1::LeaseResponse resp;
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    EXPECT_TRUE(stub->Lease(&ctx, req, &resp).ok());
    return resp;
  };
  EXPECT_EQ(lease("another-build").tasks_size(), 0);
  absl::StatusOr<v1::Job> lax = Submit(*client_, spec, {{"allow_version_skew", "true"}});
  ASSERT_TRUE(lax.ok()) << lax.status();
  EXPECT_TRUE(lax->allow_version_skew());
  const v1::LeaseResponse got = lease("another-build");
  ASSERT_GT(got.tasks_size(), 0);
  for (const v1::LeasedTask& t : got.tasks()) EXPECT_EQ(t.job(), lax->name());
  // A bad request names its field.
  v1::LeaseRequest bad;
  bad.set_worker_id("x");
  bad.set_code_version("v");
  bad.set_capacity(0);
  v1::LeaseResponse resp;
  grpc::ClientContext ctx;
  const grpc::Status s = stub->Lease(&ctx, bad, &resp);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("capacity"), std::string::npos) << s.error_message();
}

}  // namespace
}  // namespace alicebench
