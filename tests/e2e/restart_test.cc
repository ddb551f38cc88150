// Restart safety: the real alicebench-server binary is killed with SIGKILL at random moments
// while a job runs (a few times, bounded), the SQLite file passes PRAGMA integrity_check after
// each kill, and after the last restart the job ends with exactly the trials of an
// uninterrupted run: every (algorithm, trial) once, none lost, digests bit-identical to the
// engine's. The same while `admin compact` runs: each job whole or fully compacted.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/service_client.h"
#include "gtest/gtest.h"
#include "tests/e2e/e2e_util.h"
#include "worker/experiment/experiment.h"
#include "worker/runner/runner.h"

#ifndef ALICEBENCH_SERVER_BIN
#error "ALICEBENCH_SERVER_BIN must name the alicebench-server binary"
#endif

namespace alicebench {
namespace {

using testing::SmallSpec;
using testing::TempDir;

// The number of kills and where they fall: each after a random part of the trials still to be
// stored plus a random few ms, so at arbitrary moments of the commits and task starts while the
// job runs (at least 0.6^3 of the job is left after the last target); bounded so the test
// stays well under a minute.
constexpr int kKills = 3;
constexpr double kMinProgressPart = 0.1;  // of the trials not yet stored
constexpr double kMaxProgressPart = 0.4;
constexpr int kMaxExtraDelayMs = 30;
constexpr int kStartTimeoutMs = 20'000;

struct Child {
  pid_t pid = -1;
  std::string address;
};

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
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(kStartTimeoutMs);
  while (std::chrono::steady_clock::now() < deadline) {
    pollfd p{out[0], POLLIN, 0};
    if (poll(&p, 1, 100) <= 0) continue;
    char ch;
    const ssize_t n = read(out[0], &ch, 1);
    if (n <= 0) break;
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

void Kill9(Child& c) {
  ASSERT_EQ(kill(c.pid, SIGKILL), 0);
  int status = 0;
  ASSERT_EQ(waitpid(c.pid, &status, 0), c.pid);
  EXPECT_TRUE(WIFSIGNALED(status));
  c.pid = -1;
}

std::string IntegrityCheck(const std::string& db) {
  sqlite3* h = nullptr;
  if (sqlite3_open_v2(db.c_str(), &h, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    std::string e = sqlite3_errmsg(h);
    sqlite3_close(h);
    return "open failed: " + e;
  }
  std::string result;
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(h, "PRAGMA integrity_check", -1, &st, nullptr) == SQLITE_OK) {
    while (sqlite3_step(st) == SQLITE_ROW) {
      result += reinterpret_cast<const char*>(sqlite3_column_text(st, 0));
    }
  } else {
    result = sqlite3_errmsg(h);
  }
  sqlite3_finalize(st);
  sqlite3_close(h);
  return result;
}

int64_t Done(ServiceClient& client, const std::string& job) {
  absl::StatusOr<v1::Job> j = client.GetJob(job);
  EXPECT_TRUE(j.ok()) << j.status();
  return j.ok() ? j->progress().trials_done() : -1;
}

// Waits (bounded: 20 waits of 30 s) until the job succeeded or failed; the job as last seen.
v1::Job WaitForEnd(ServiceClient& client, const std::string& job) {
  v1::Job last;
  for (int i = 0; i < 20; ++i) {
    absl::StatusOr<v1::Job> j = client.WaitJob(job, absl::Seconds(30));
    EXPECT_TRUE(j.ok()) << j.status();
    if (!j.ok()) break;
    last = *j;
    if (j->state() == v1::Job::SUCCEEDED || j->state() == v1::Job::FAILED) break;
  }
  return last;
}

// Writes the server's config file `path`: loopback on a free port, the database `db`, and the
// further [server] keys in `extra` (TOML lines).
void WriteConfig(const std::string& path, const std::string& db, const std::string& extra) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  ASSERT_NE(f, nullptr);
  std::fprintf(f, "[server]\nlisten = \"127.0.0.1:0\"\ndb = \"%s\"\n%s", db.c_str(),
               extra.c_str());
  std::fclose(f);
}

// CreateJob on the server at `address` (with `request_id` unless empty): the job as created.
absl::StatusOr<v1::Job> Submit(const std::string& address, const v1::ExperimentSpec& spec,
                               const std::string& request_id) {
  auto client = ServiceClient::Connect(address, absl::Seconds(20));
  v1::CreateJobRequest req;
  *req.mutable_spec() = spec;
  req.set_request_id(request_id);
  return client->CreateJob(req);
}

TEST(RestartTest, KillNineAtRandomMomentsLosesAndDuplicatesNothing) {
  TempDir dir;
  const std::string db = dir.File("restart.db");
  const std::string config = dir.File("server.toml");
  // Small blocks: many commits, so a kill is likely to land inside one.
  WriteConfig(config, db, "threads = 2\nblock_size = 3\n");
  const uint64_t seed = std::random_device{}();
  std::printf("kill schedule seed %llu\n", static_cast<unsigned long long>(seed));
  std::mt19937_64 rng(seed);
  std::uniform_int_distribution<int> delay(0, kMaxExtraDelayMs);
  std::uniform_real_distribution<double> part(kMinProgressPart, kMaxProgressPart);

  // Every kill waits for a random part of what is left to be stored and then a random few ms
  // more, so it lands while the job runs (at a random moment of its commits) on a fast machine
  // as on a slow one.
  const v1::ExperimentSpec spec = SmallSpec(/*trials=*/2500, /*horizon=*/400, /*seed=*/31);
  const int64_t total = 2 * spec.trials();
  Child server = StartServer(config);
  ASSERT_FALSE(server.address.empty());
  absl::StatusOr<v1::Job> created = Submit(server.address, spec, "restart-test");
  ASSERT_TRUE(created.ok()) << created.status();
  const std::string job = created->name();

  int64_t durable = 0;  // trials the server reported as stored before a kill
  int kills_while_running = 0;
  for (int k = 0; k < kKills; ++k) {
    const int64_t target =
        durable + static_cast<int64_t>(part(rng) * static_cast<double>(total - durable));
    const int ms = delay(rng);
    {
      auto client = ServiceClient::Connect(server.address, absl::Seconds(20));
      const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
      while (Done(*client, job) < target && std::chrono::steady_clock::now() < give_up)
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
      std::this_thread::sleep_for(std::chrono::milliseconds(ms));
      const int64_t d = Done(*client, job);
      if (d >= 0) durable = std::max(durable, d);
      if (d >= 0 && d < total) ++kills_while_running;
    }
    Kill9(server);
    const std::string check = IntegrityCheck(db);
    EXPECT_EQ(check, "ok") << "after kill " << k + 1 << " (" << ms << " ms)";
    server = StartServer(config);
    ASSERT_FALSE(server.address.empty());
    auto client = ServiceClient::Connect(server.address, absl::Seconds(20));
    // The same request_id still names the same job after the crash.
    absl::StatusOr<v1::Job> again = Submit(server.address, spec, "restart-test");
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_EQ(again->name(), job);
    const int64_t after = Done(*client, job);
    EXPECT_GE(after, durable) << "trials reported stored were lost by kill " << k + 1;
    std::printf("kill %d at %lld stored + %d ms: %lld stored before, %lld after restart\n",
                k + 1, static_cast<long long>(target), ms, static_cast<long long>(durable),
                static_cast<long long>(after));
  }

  EXPECT_EQ(kills_while_running, kKills) << "a kill came after the job had ended";
  auto client = ServiceClient::Connect(server.address, absl::Seconds(60));
  const v1::Job final_job = WaitForEnd(*client, job);
  ASSERT_EQ(final_job.state(), v1::Job::SUCCEEDED) << final_job.error().message();
  EXPECT_EQ(final_job.progress().trials_done(), total);
  EXPECT_FALSE(final_job.nondeterministic());

  std::map<std::pair<std::string, int64_t>, std::string> stored;
  v1::ListTrialsRequest lreq;
  lreq.set_job(job);
  lreq.set_page_size(97);
  int64_t rows = 0;
  for (;;) {
    absl::StatusOr<v1::ListTrialsResponse> r = client->ListTrials(lreq);
    ASSERT_TRUE(r.ok()) << r.status();
    for (const auto& t : r->trials()) {
      ++rows;
      EXPECT_TRUE(stored.emplace(std::make_pair(t.algorithm(), t.trial()), t.digest()).second)
          << "duplicate " << t.algorithm() << " " << t.trial();
    }
    if (r->next_page_token().empty()) break;
    lreq.set_page_token(r->next_page_token());
  }
  EXPECT_EQ(rows, total);

  absl::StatusOr<std::shared_ptr<const Experiment>> exp = Experiment::Create(spec);
  ASSERT_TRUE(exp.ok());
  RunOptions opts;
  opts.threads = 2;
  const std::vector<TrialResult> ref = RunExperiment(**exp, opts);
  ASSERT_EQ(static_cast<int64_t>(ref.size()), total);
  int mismatches = 0;
  for (const TrialResult& r : ref) {
    auto it = stored.find({(*exp)->algorithms()[r.algorithm].label, r.trial});
    ASSERT_NE(it, stored.end()) << "lost trial " << r.trial;
    if (it->second != absl::StrFormat("%016x", r.digest)) ++mismatches;
  }
  EXPECT_EQ(mismatches, 0);

  Kill9(server);  // the end of the test: one more crash, the file is still sound
  EXPECT_EQ(IntegrityCheck(db), "ok");
}

// A regression run survives kill -9 as its jobs do: the server is killed twice while a run's
// jobs are running, each restart resumes them, a second StartRun of the slot after a crash names
// the same run (idempotent across restarts), and the finished run compares SAME, cell by cell
// and trial by trial, with a run of the same suite that nobody interrupted.
TEST(RestartTest, KillNineDuringARegressRunEndsSameAsAnUninterruptedRun) {
  constexpr int kRunKills = 2;
  constexpr int64_t kSpecTrials = 600;
  constexpr int64_t kSpecHorizon = 300;
  TempDir dir;
  const std::string db = dir.File("regress_restart.db");
  const std::string config = dir.File("server.toml");
  WriteConfig(config, db, "threads = 2\nblock_size = 4\n");
  Child server = StartServer(config);
  ASSERT_FALSE(server.address.empty());

  v1::CreateSuiteRequest suite_req;
  v1::Suite* suite = suite_req.mutable_suite();
  suite->set_name("restart");
  for (int i = 0; i < 2; ++i) {
    v1::SuiteSpec* spec = suite->add_specs();
    spec->set_name(absl::StrCat("s", i));
    *spec->mutable_spec() = SmallSpec(kSpecTrials, kSpecHorizon, /*seed=*/41 + i);
    for (const char* algorithm : {"alice", "optimal"}) {
      v1::Cell* cell = suite->add_cells();
      cell->set_spec(spec->name());
      cell->set_algorithm(algorithm);
      cell->set_delta(0.05);
      cell->set_alpha(0.05);
    }
  }
  const int64_t total = 2 * 2 * kSpecTrials;  // two specs of two algorithms
  {
    auto client = ServiceClient::Connect(server.address, absl::Seconds(20));
    absl::StatusOr<v1::Suite> created = client->CreateSuite(suite_req);
    ASSERT_TRUE(created.ok()) << created.status();
  }
  auto start_run = [&](const std::string& slot) {
    auto client = ServiceClient::Connect(server.address, absl::Seconds(20));
    v1::StartRunRequest req;
    req.set_suite("restart");
    req.set_slot(slot);
    return client->StartRun(req);
  };
  auto run_done = [&](const v1::Run& run) {
    auto client = ServiceClient::Connect(server.address, absl::Seconds(20));
    int64_t done = 0;
    for (const v1::RunJob& j : run.jobs()) done += std::max<int64_t>(Done(*client, j.job()), 0);
    return done;
  };
  absl::StatusOr<v1::Run> run = start_run("killed");
  ASSERT_TRUE(run.ok()) << run.status();
  ASSERT_EQ(run->jobs_size(), 2);

  for (int k = 0; k < kRunKills; ++k) {
    // Kill once a further tenth of the run's trials is stored (bounded: at most 60 s).
    const int64_t target = run_done(*run) + total / 10;
    const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(60);
    while (run_done(*run) < target && std::chrono::steady_clock::now() < give_up)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    const int64_t before = run_done(*run);
    EXPECT_LT(before, total) << "kill " << k + 1 << " came after the run had ended";
    Kill9(server);
    EXPECT_EQ(IntegrityCheck(db), "ok") << "after kill " << k + 1;
    server = StartServer(config);
    ASSERT_FALSE(server.address.empty());
    absl::StatusOr<v1::Run> again = start_run("killed");
    ASSERT_TRUE(again.ok()) << again.status();
    EXPECT_EQ(again->name(), run->name()) << "the slot named another run after kill " << k + 1;
    ASSERT_EQ(again->jobs_size(), 2);
    for (int j = 0; j < 2; ++j) EXPECT_EQ(again->jobs(j).job(), run->jobs(j).job());
    std::printf("regress run kill %d: %lld of %lld trials stored before, %lld after restart\n",
                k + 1, static_cast<long long>(before), static_cast<long long>(total),
                static_cast<long long>(run_done(*again)));
  }

  auto client = ServiceClient::Connect(server.address, absl::Seconds(60));
  for (const v1::RunJob& j : run->jobs()) {
    const v1::Job end = WaitForEnd(*client, j.job());
    ASSERT_EQ(end.state(), v1::Job::SUCCEEDED) << j.job() << ": " << end.error().message();
    EXPECT_FALSE(end.nondeterministic()) << j.job();
  }
  absl::StatusOr<v1::Run> reference = start_run("uninterrupted");
  ASSERT_TRUE(reference.ok()) << reference.status();
  ASSERT_NE(reference->name(), run->name());
  for (const v1::RunJob& j : reference->jobs()) {
    ASSERT_EQ(WaitForEnd(*client, j.job()).state(), v1::Job::SUCCEEDED) << j.job();
  }
  v1::CompareRunsRequest cmp;
  cmp.set_run(run->name());
  cmp.set_baseline(reference->name());
  absl::StatusOr<v1::CompareRunsResponse> verdicts = client->CompareRuns(cmp);
  ASSERT_TRUE(verdicts.ok()) << verdicts.status();
  ASSERT_EQ(verdicts->cells_size(), 4);
  for (const v1::CellVerdict& c : verdicts->cells()) {
    EXPECT_EQ(c.verdict(), v1::CellVerdict::SAME) << c.cell().key() << ": " << c.reason();
    EXPECT_EQ(c.common_trials(), kSpecTrials) << c.cell().key();
    EXPECT_EQ(c.identical_trials(), kSpecTrials) << c.cell().key();
    EXPECT_EQ(c.only_baseline() + c.only_candidate(), 0) << c.cell().key();
  }
  Kill9(server);
}

// SIGTERM while a job runs: health turns NOT_SERVING (or the port closes) and never back to
// SERVING, the process exits 0 within the grace period plus one trial, the file is sound, and
// the restarted server finishes the job with every trial once.
TEST(RestartTest, SigtermShutsDownGracefullyAndTheJobResumes) {
  TempDir dir;
  const std::string db = dir.File("term.db");
  const std::string config = dir.File("server.toml");
  WriteConfig(config, db, "threads = 1\nblock_size = 4\nshutdown_grace_ms = 2000\n");
  const v1::ExperimentSpec spec = SmallSpec(/*trials=*/2000, /*horizon=*/400, /*seed=*/37);
  const int64_t total = 2 * spec.trials();
  Child server = StartServer(config);
  ASSERT_FALSE(server.address.empty());
  absl::StatusOr<v1::Job> created = Submit(server.address, spec, "");
  ASSERT_TRUE(created.ok()) << created.status();
  const std::string job = created->name();
  {
    auto client = ServiceClient::Connect(server.address, absl::Seconds(20));
    for (int i = 0; i < 2000 && Done(*client, job) < 20; ++i)
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    ASSERT_GE(Done(*client, job), 20);
    ASSERT_LT(Done(*client, job), total) << "the job ended before the signal";
  }
  EXPECT_EQ(testing::HealthStatus(server.address), 1);
  const auto t0 = std::chrono::steady_clock::now();
  ASSERT_EQ(kill(server.pid, SIGTERM), 0);
  // Health after the signal: SERVING may still answer for a moment; once it has said
  // NOT_SERVING (2) or stopped answering (-1) it never says SERVING again.
  bool left_serving = false, served_again = false;
  int status = 0;
  pid_t done = 0;
  while ((done = waitpid(server.pid, &status, WNOHANG)) == 0) {
    const int h = testing::HealthStatus(server.address);
    if (h != 1) left_serving = true;
    if (h == 1 && left_serving) served_again = true;
    ASSERT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(30)) << "no exit";
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ASSERT_EQ(done, server.pid);
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status;
  EXPECT_FALSE(served_again);
  EXPECT_LT(secs, 10.0) << "grace 2 s plus one trial";
  std::printf("SIGTERM to exit: %.3f s (left SERVING: %d)\n", secs, left_serving ? 1 : 0);
  EXPECT_EQ(IntegrityCheck(db), "ok");

  server = StartServer(config);
  ASSERT_FALSE(server.address.empty());
  auto client = ServiceClient::Connect(server.address, absl::Seconds(60));
  const v1::Job final_job = WaitForEnd(*client, job);
  ASSERT_EQ(final_job.state(), v1::Job::SUCCEEDED) << final_job.error().message();
  EXPECT_EQ(final_job.progress().trials_done(), total);
  ASSERT_EQ(kill(server.pid, SIGTERM), 0);
  ASSERT_EQ(waitpid(server.pid, &status, 0), server.pid);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status;
}

// Retention (docs/regress.md): kill -9 at random moments while `admin compact` runs leaves
// every job of the old runs either whole (every series there and sound) or fully compacted,
// never in between; its curves are the same bytes either way, and a compact after the last
// restart compacts the rest.
TEST(RestartTest, KillNineDuringCompactionLeavesEachJobWholeOrCompacted) {
  TempDir dir;
  const std::string db = dir.File("compact.db");
  const std::string config = dir.File("server.toml");
  WriteConfig(config, db, "threads = 2\n");
  const uint64_t seed = std::random_device{}();
  std::printf("kill schedule seed %llu\n", static_cast<unsigned long long>(seed));
  std::mt19937_64 rng(seed);
  // The first kill falls a random few ms after the stream has reported the first compacted run
  // (runs are reported newest first, the kept newest one at once): while the next run's job is
  // being compacted or committed. The later ones at a random part of a dry run's time (the
  // same reads and computation, without the writes), before the rest is compacted or inside it.
  std::uniform_int_distribution<int> extra(0, kMaxExtraDelayMs);
  std::uniform_real_distribution<double> part(0.1, 1.5);
  const v1::ExperimentSpec spec = SmallSpec(/*trials=*/400, /*horizon=*/200, /*seed=*/41);

  Child server = StartServer(config);
  ASSERT_FALSE(server.address.empty());
  std::vector<std::string> old_jobs;  // of the runs retention compacts (all but the newest)
  {
    auto client = ServiceClient::Connect(server.address, absl::Seconds(60));
    v1::CreateSuiteRequest create;
    v1::Suite* suite = create.mutable_suite();
    suite->set_name("kill");
    v1::SuiteSpec* a = suite->add_specs();
    a->set_name("a");
    *a->mutable_spec() = spec;
    v1::Cell* cell = suite->add_cells();
    cell->set_spec("a");
    cell->set_algorithm("alice");
    cell->set_metric(v1::REGRET_PATH);
    cell->set_delta(0.05);
    cell->set_alpha(0.05);
    ASSERT_TRUE(client->CreateSuite(create).ok());
    constexpr int kRuns = 4;
    for (int r = 0; r < kRuns; ++r) {
      v1::StartRunRequest start;
      start.set_suite("kill");
      start.set_slot(absl::StrCat(r));
      absl::StatusOr<v1::Run> run = client->StartRun(start);
      ASSERT_TRUE(run.ok()) << run.status();
      for (const v1::RunJob& j : run->jobs()) {
        ASSERT_EQ(WaitForEnd(*client, j.job()).state(), v1::Job::SUCCEEDED);
        if (r < kRuns - 1) old_jobs.push_back(j.job());
      }
    }
  }
  auto curves = [](ServiceClient& client, const std::string& job) {
    v1::GetCurvesRequest req;
    req.set_job(job);
    absl::StatusOr<v1::GetCurvesResponse> r = client.GetCurves(req);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? r->SerializeAsString() : std::string("error");
  };
  std::map<std::string, std::string> before;
  double dry_run_ms = 0.0;
  {
    auto client = ServiceClient::Connect(server.address, absl::Seconds(60));
    for (const std::string& job : old_jobs) before[job] = curves(*client, job);
    v1::CompactRequest dry;
    dry.set_keep_runs(1);
    dry.set_dry_run(true);
    const auto t0 = std::chrono::steady_clock::now();
    ASSERT_TRUE(client->Compact(dry, nullptr).ok());
    dry_run_ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  }
  // Whole or compacted, each job, with its curves unchanged: the number compacted.
  auto check_jobs = [&](ServiceClient& client) {
    int compacted = 0;
    for (const std::string& job : old_jobs) {
      v1::GetTrialRequest trial;
      trial.set_job(job);
      trial.set_algorithm("alice");
      absl::Status s = client.GetTrial(trial).status();
      if (s.ok()) {
        absl::StatusOr<v1::CheckResponse> check = client.Check(job);
        EXPECT_TRUE(check.ok() && check->ok()) << job;
        EXPECT_EQ(check->blobs_checked(), 2 * spec.trials()) << job << " is not whole";
      } else {
        EXPECT_EQ(ErrorReason(s), "COMPACTED") << s;
        ++compacted;
      }
      EXPECT_EQ(curves(client, job), before[job]) << job;
    }
    return compacted;
  };
  for (int k = 0; k < kKills; ++k) {
    std::mutex mu;
    std::condition_variable cv;
    int reported = 0;  // runs the stream has reported
    std::thread compact([&, address = server.address] {
      auto client = ServiceClient::Connect(address, absl::Seconds(60));
      v1::CompactRequest req;
      req.set_keep_runs(1);
      // Cut short by the kill, or done before it.
      (void)client->Compact(req, [&](const v1::RunCompaction&) {
        std::lock_guard<std::mutex> lock(mu);
        ++reported;
        cv.notify_all();
      });
    });
    int ms = 0;
    if (k == 0) {
      std::unique_lock<std::mutex> lock(mu);
      cv.wait_for(lock, std::chrono::seconds(30), [&] { return reported >= 2; });
      ms = extra(rng);
    } else {
      ms = static_cast<int>(part(rng) * dry_run_ms);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(ms));
    Kill9(server);
    compact.join();
    EXPECT_EQ(IntegrityCheck(db), "ok") << "after kill " << k + 1;
    server = StartServer(config);
    ASSERT_FALSE(server.address.empty());
    auto client = ServiceClient::Connect(server.address, absl::Seconds(60));
    std::printf("kill %d at %d ms %s (a dry run took %.0f ms): %d of %zu jobs compacted\n", k + 1,
                ms, k == 0 ? "after the first compacted run" : "after the call", dry_run_ms,
                check_jobs(*client), old_jobs.size());
  }
  auto client = ServiceClient::Connect(server.address, absl::Seconds(60));
  v1::CompactRequest req;
  req.set_keep_runs(1);
  ASSERT_TRUE(client->Compact(req, nullptr).ok());
  EXPECT_EQ(check_jobs(*client), static_cast<int>(old_jobs.size()));
  int status = 0;
  ASSERT_EQ(kill(server.pid, SIGTERM), 0);
  ASSERT_EQ(waitpid(server.pid, &status, 0), server.pid);
  EXPECT_EQ(IntegrityCheck(db), "ok");
}

}  // namespace
}  // namespace alicebench
