// The cost of the service path, measured against the engine alone in the same run.
//
//  1. Overhead: an experiment (default experiments/alice_exp1.toml) through the in-process
//     server, as `alicebench run` does it (server start on a fresh SQLite file, CreateJob,
//     WatchJob to the end, the summary table's GetJob and GetCurves), versus RunExperiment
//     alone with the same thread count. Alternating repetitions (engine, service, engine,
//     ...); medians and the median of the per-repetition ratios. Target: ratio <= 1.25. The
//     server's shutdown (with the close's last WAL checkpoint) comes after the table and is
//     not in the window. The process's CPU time (all threads) over each window is printed
//     beside the wall time.
//  2. GetCurves of the finished job, every checkpoint, quartiles and median CI, over gRPC and
//     in process (alice_exp1: 500 trials x 1000 checkpoints x 2 algorithms). Target: < 100 ms.
//     Twice: on the server that ran the job (it keeps the finished job's results in memory), and
//     on one restarted on the same file (every call reads and decodes the stored series).
//  3. The database size per job and per stored trial-checkpoint.
//
//   service_bench [--spec FILE] [--threads N] [--reps R] [--trials N] [--horizon T]
//                 [--algorithms LABEL,LABEL]   (keep only these algorithms of the spec)
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <sys/resource.h>
#include <unistd.h>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "client/report.h"
#include "client/service_client.h"
#include "client/service_commands.h"
#include "server/results_api.h"
#include "server/server.h"
#include "worker/experiment/experiment.h"
#include "worker/runner/runner.h"
#include "worker/solvers/sdp.h"
#include "worker/model/spec_io.h"

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// CPU time of the whole process (every thread: trial threads, writer, checkpointer, gRPC).
double CpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) +
         1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

using alicebench::bench::Median;

int64_t FileBytes(const std::string& path) {
  std::error_code ec;
  const auto n = std::filesystem::file_size(path, ec);
  return ec ? 0 : static_cast<int64_t>(n);
}

int Fail(const std::string& what) {
  std::fprintf(stderr, "service_bench: %s\n", what.c_str());
  return 1;
}

// The in-process server `alicebench run` starts: loopback, an ephemeral port.
absl::StatusOr<std::unique_ptr<alicebench::ServiceServer>> StartServer(const std::string& db,
                                                                        int threads) {
  alicebench::ServerConfig c;
  c.listen = "127.0.0.1:0";
  c.db = db;
  c.threads = threads;
  return alicebench::ServiceServer::Start(c);
}

}  // namespace

int main(int argc, char** argv) {
  alicebench::LimitBlasToOneThread();  // as the alicebench binaries do (worker/solvers/sdp.h)
  using namespace alicebench;
  std::string spec_path = std::string(ALICEBENCH_SOURCE_DIR) + "/experiments/alice_exp1.toml";
  int threads = 2, reps = 3;
  int64_t trials = 0, horizon = 0;
  std::string keep;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--spec") spec_path = argv[i + 1];
    else if (a == "--threads") threads = std::atoi(argv[i + 1]);
    else if (a == "--reps") reps = std::atoi(argv[i + 1]);
    else if (a == "--trials") trials = std::atoll(argv[i + 1]);
    else if (a == "--horizon") horizon = std::atoll(argv[i + 1]);
    else if (a == "--algorithms") keep = argv[i + 1];
    else return Fail("unknown flag " + a);
  }
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecFile(spec_path);
  if (!spec.ok()) return Fail(std::string(spec.status().message()));
  if (trials > 0) spec->set_trials(trials);
  if (horizon > 0) spec->set_horizon(horizon);
  if (!keep.empty()) {
    const std::vector<std::string> labels = absl::StrSplit(keep, ',');
    google::protobuf::RepeatedPtrField<v1::AlgorithmSpec> kept;
    for (const auto& a : spec->algorithms()) {
      if (std::find(labels.begin(), labels.end(), a.label()) != labels.end()) *kept.Add() = a;
    }
    *spec->mutable_algorithms() = kept;
  }
  absl::StatusOr<std::shared_ptr<const Experiment>> exp = Experiment::Create(*spec);
  if (!exp.ok()) return Fail(std::string(exp.status().message()));
  const Experiment& e = **exp;
  const int64_t total = e.trials() * static_cast<int64_t>(e.algorithms().size());
  std::printf("%s: %lld trials x %lld steps x %zu algorithms, %zu checkpoints, %d threads\n",
              spec_path.c_str(), static_cast<long long>(e.trials()),
              static_cast<long long>(e.horizon()), e.algorithms().size(), e.checkpoints().size(),
              threads);

  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / absl::StrCat("alicebench-service-bench-", getpid());
  std::filesystem::create_directories(dir);
  std::vector<double> engine_s, service_s, ratios, engine_cpu, service_cpu;
  std::unique_ptr<ServiceServer> last_server;
  std::string last_job, last_db;
  for (int r = 0; r < reps; ++r) {
    // The engine alone.
    RunOptions opts;
    opts.threads = threads;
    const double c0 = CpuSeconds();
    const auto t0 = Clock::now();
    const std::vector<TrialResult> results = RunExperiment(e, opts);
    const auto t1 = Clock::now();
    engine_cpu.push_back(CpuSeconds() - c0);
    if (static_cast<int64_t>(results.size()) != total) return Fail("engine: wrong trial count");
    engine_s.push_back(Seconds(t0, t1));

    // The service path, from a cold start on a fresh database.
    last_server.reset();
    const std::string db = (dir / absl::StrCat("rep", r, ".db")).string();
    const double sc0 = CpuSeconds();
    const auto s0 = Clock::now();
    absl::StatusOr<std::unique_ptr<ServiceServer>> server = StartServer(db, threads);
    if (!server.ok()) return Fail(std::string(server.status().message()));
    auto client = ServiceClient::Connect((*server)->address(), absl::Seconds(120));
    v1::CreateJobRequest req;
    *req.mutable_spec() = *spec;
    absl::StatusOr<v1::Job> job = client->CreateJob(req);
    if (!job.ok()) return Fail(std::string(job.status().message()));
    const auto s_created = Clock::now();
    absl::StatusOr<v1::JobProgress> done = client->WatchJob(job->name(), nullptr);
    if (!done.ok() || done->state() != v1::Job::SUCCEEDED) return Fail("service: job failed");
    const auto s_done = Clock::now();
    std::string per_metric;
    absl::StatusOr<v1::ReportInfo> info = FetchReportInfo(*client, job->name());
    if (!info.ok()) return Fail(std::string(info.status().message()));
    for (v1::Metric m : ReportMetrics(*info)) {
      const auto m0 = Clock::now();
      absl::StatusOr<std::vector<v1::GetCurvesResponse>> table =
          FetchCurves(*client, job->name(), {m}, {0.25, 0.5, 0.75}, SummarySteps(*info), 0.95);
      if (!table.ok()) return Fail(std::string(table.status().message()));
      absl::StrAppend(&per_metric, per_metric.empty() ? "" : " ", MetricName(m), " ",
                      absl::StrFormat("%.0f ms", Seconds(m0, Clock::now()) * 1e3));
    }
    const auto s1 = Clock::now();
    service_cpu.push_back(CpuSeconds() - sc0);
    service_s.push_back(Seconds(s0, s1));
    ratios.push_back(service_s.back() / engine_s.back());
    std::printf("rep %d: engine %.3f s, service %.3f s (start %.3f, job %.3f, table %.3f: %s), "
                "ratio %.3f; CPU engine %.3f s, service %.3f s\n",
                r + 1, engine_s.back(), service_s.back(), Seconds(s0, s_created),
                Seconds(s_created, s_done), Seconds(s_done, s1), per_metric.c_str(),
                ratios.back(), engine_cpu.back(), service_cpu.back());
    std::fflush(stdout);
    last_server = std::move(*server);
    last_job = job->name();
    last_db = db;
  }
  std::printf("overhead: engine median %.3f s, service median %.3f s; ratio of medians %.3f, "
              "median ratio %.3f (target <= 1.25)\n",
              Median(engine_s), Median(service_s), Median(service_s) / Median(engine_s),
              Median(ratios));
  // On a machine with as many cores as trial threads, the service's extra CPU (encoding, the
  // writer, the checkpointer) is taken from the trials, so the wall ratio follows this one.
  std::printf("CPU of the process (all threads): engine median %.3f s, service median %.3f s; "
              "ratio of medians %.3f\n",
              Median(engine_cpu), Median(service_cpu), Median(service_cpu) / Median(engine_cpu));

  // GetCurves of the last job: every checkpoint. First on the server that ran it (which keeps
  // the finished job's results in memory, ServerConfig::results_cache_mb), then on a server
  // started afresh on the same file, which must read and decode every stored series.
  auto curves_bench = [&](ServiceServer& server, const char* what) -> bool {
    auto client = ServiceClient::Connect(server.address(), absl::Seconds(120));
    v1::GetCurvesRequest creq;
    creq.set_job(last_job);
    for (double q : {0.25, 0.5, 0.75}) creq.add_quantiles(q);
    std::vector<double> wire, inproc;
    double cold_ms = 0.0;
    size_t steps = 0;
    // In process: the same query without gRPC (what the store read and the statistics cost).
    ResultQueries queries(server.store(), server.jobs());
    for (int i = 0; i < 11; ++i) {
      const auto t0 = Clock::now();
      absl::StatusOr<v1::GetCurvesResponse> resp = client->GetCurves(creq);
      const auto t1 = Clock::now();
      if (!resp.ok()) {
        Fail(std::string(resp.status().message()));
        return false;
      }
      steps = static_cast<size_t>(resp->curves(0).steps_size());
      absl::StatusOr<v1::GetCurvesResponse> local = results_api::GetCurves(queries, creq);
      const auto t2 = Clock::now();
      if (!local.ok()) {
        Fail(std::string(local.status().message()));
        return false;
      }
      if (i == 0) {
        cold_ms = Seconds(t0, t1) * 1e3;  // the first query
      } else {
        wire.push_back(Seconds(t0, t1) * 1e3);
        inproc.push_back(Seconds(t1, t2) * 1e3);
      }
    }
    std::printf("GetCurves %s (%lld trials x %zu checkpoints x %zu algorithms, 3 quantiles + "
                "CI): over gRPC first call %.1f ms, then median %.1f ms; in process median "
                "%.1f ms (target < 100 ms; %lld of the queries served from memory)\n",
                what, static_cast<long long>(e.trials()), steps, e.algorithms().size(), cold_ms,
                Median(wire), Median(inproc),
                static_cast<long long>(server.jobs()->finished_results_hits()));
    return true;
  };
  if (!curves_bench(*last_server, "after the run (results kept in memory)")) return 1;
  last_server.reset();
  {
    absl::StatusOr<std::unique_ptr<ServiceServer>> server = StartServer(last_db, threads);
    if (!server.ok()) return Fail(std::string(server.status().message()));
    last_server = std::move(*server);
  }
  if (!curves_bench(*last_server, "after a restart (every call reads and decodes the store)"))
    return 1;

  // Database size: flush, let the WAL checkpoint at close, then measure the file.
  last_server.reset();
  const int64_t bytes = FileBytes(last_db) + FileBytes(last_db + "-wal");
  const double per_tc = static_cast<double>(bytes) /
                        (static_cast<double>(total) * static_cast<double>(e.checkpoints().size()));
  std::printf("database: %lld bytes for one job (%.2f MB), %.2f bytes per stored "
              "trial-checkpoint (5 series + counters; raw doubles alone: 40)\n",
              static_cast<long long>(bytes), static_cast<double>(bytes) / 1e6, per_tc);
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  return 0;
}
