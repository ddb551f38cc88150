// Remote workers against the in-process executor (issue 12, docs/scale-out.md): the same job
// (default experiments/dean2018.toml) on an in-process server with `--threads` trial threads,
// and on a lease-only server (server.threads = 0) served by `--threads` alicebench-worker
// processes of one thread each, over loopback. Alternating repetitions (in-process, workers,
// ...), a fresh SQLite file each; the window is CreateJob to SUCCEEDED (the workers are
// started, and idle, before it). Medians and the median of the per-repetition ratios; the
// target is a ratio <= 1.10. Both runs' digests are compared, trial by trial.
//
//   workers_bench [--spec FILE] [--threads N] [--reps R] [--trials N]
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include "bench/bench_util.h"
#include "absl/strings/str_cat.h"
#include "client/service_client.h"
#include "server/server.h"
#include "worker/model/spec_io.h"
#include "worker/solvers/sdp.h"

#ifndef ALICEBENCH_WORKER_BIN
#error "ALICEBENCH_WORKER_BIN must name the alicebench-worker binary"
#endif

namespace {

using Clock = std::chrono::steady_clock;
// The ratio the issue asks for: remote workers within 10% of the in-process executor's wall.
constexpr double kTargetRatio = 1.10;
// Time for the worker processes to start and ask for their first lease before the window.
constexpr auto kWorkerStartup = std::chrono::milliseconds(500);

using alicebench::bench::Median;

// One run: a fresh server (`threads` trial threads; 0 with `workers` worker processes), the
// job to its end. Returns the wall time of the window and fills the digests.
double RunOnce(const alicebench::v1::ExperimentSpec& spec, const std::string& db, int threads,
               int workers, std::map<std::pair<std::string, int64_t>, std::string>* digests) {
  std::filesystem::remove(db);
  alicebench::ServerConfig c;
  c.db = db;
  c.threads = threads;
  auto server = alicebench::ServiceServer::Start(c);
  if (!server.ok()) {
    std::fprintf(stderr, "server: %s\n", std::string(server.status().message()).c_str());
    std::exit(1);
  }
  const std::string address = (*server)->address();
  std::vector<pid_t> pids;
  for (int w = 0; w < workers; ++w) {
    const pid_t pid = fork();
    if (pid == 0) {
      execl(ALICEBENCH_WORKER_BIN, ALICEBENCH_WORKER_BIN, "--server", address.c_str(), "--threads",
            "1", static_cast<char*>(nullptr));
      _exit(127);
    }
    pids.push_back(pid);
  }
  if (workers > 0) std::this_thread::sleep_for(kWorkerStartup);
  auto client = alicebench::ServiceClient::Connect(address, absl::Minutes(10));
  alicebench::v1::CreateJobRequest req;
  *req.mutable_spec() = spec;
  const auto start = Clock::now();
  auto job = client->CreateJob(req);
  if (!job.ok()) {
    std::fprintf(stderr, "CreateJob: %s\n", std::string(job.status().message()).c_str());
    std::exit(1);
  }
  absl::StatusOr<alicebench::v1::Job> end;
  do {
    end = client->WaitJob(job->name(), absl::Seconds(30));
  } while (end.ok() && end->state() != alicebench::v1::Job::SUCCEEDED &&
           end->state() != alicebench::v1::Job::FAILED &&
           end->state() != alicebench::v1::Job::CANCELLED);
  const double wall = std::chrono::duration<double>(Clock::now() - start).count();
  if (!end.ok() || end->state() != alicebench::v1::Job::SUCCEEDED) {
    std::fprintf(stderr, "the job did not succeed\n");
    std::exit(1);
  }
  digests->clear();
  alicebench::v1::ListTrialsRequest list;
  list.set_job(job->name());
  list.set_page_size(1000);
  for (;;) {
    auto page = client->ListTrials(list);
    if (!page.ok()) std::exit(1);
    for (const auto& t : page->trials()) (*digests)[{t.algorithm(), t.trial()}] = t.digest();
    if (page->next_page_token().empty()) break;
    list.set_page_token(page->next_page_token());
  }
  for (pid_t pid : pids) {
    kill(pid, SIGTERM);
    waitpid(pid, nullptr, 0);
  }
  (*server)->Shutdown(absl::Seconds(5));
  return wall;
}

}  // namespace

int main(int argc, char** argv) {
  alicebench::LimitBlasToOneThread();
  std::string spec_path = std::string(ALICEBENCH_SOURCE_DIR) + "/experiments/dean2018.toml";
  int threads = 2, reps = 3;
  int64_t trials = 0;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--spec")
      spec_path = argv[i + 1];
    else if (a == "--threads")
      threads = std::atoi(argv[i + 1]);
    else if (a == "--reps")
      reps = std::atoi(argv[i + 1]);
    else if (a == "--trials")
      trials = std::atoll(argv[i + 1]);
  }
  absl::StatusOr<alicebench::v1::ExperimentSpec> spec = alicebench::ParseSpecFile(spec_path);
  if (!spec.ok()) {
    std::fprintf(stderr, "%s\n", std::string(spec.status().message()).c_str());
    return 1;
  }
  if (trials > 0) spec->set_trials(trials);
  const std::string db =
      (std::filesystem::temp_directory_path() / absl::StrCat("workers_bench-", getpid(), ".db"))
          .string();
  std::printf("%s: %lld trials; in-process %d threads vs %d workers x 1 thread\n",
              spec_path.c_str(), static_cast<long long>(spec->trials()), threads, threads);
  std::vector<double> local, remote, ratios;
  std::map<std::pair<std::string, int64_t>, std::string> a, b;
  for (int r = 0; r < reps; ++r) {
    local.push_back(RunOnce(*spec, db, threads, 0, &a));
    remote.push_back(RunOnce(*spec, db, 0, threads, &b));
    ratios.push_back(remote.back() / local.back());
    std::printf("rep %d: in-process %.2f s, workers %.2f s, ratio %.3f, digests %s\n", r,
                local.back(), remote.back(), ratios.back(), a == b ? "equal" : "DIFFER");
    if (a != b) return 1;
  }
  const double ratio = Median(ratios);
  std::printf("median: in-process %.2f s, workers %.2f s, ratio %.3f (target <= %.2f): %s\n",
              Median(local), Median(remote), ratio, kTargetRatio,
              ratio <= kTargetRatio ? "met" : "NOT met");
  std::filesystem::remove(db);
  return 0;
}
