// Retention (docs/regress.md, Retention): the database bytes of a nightly paper-suite run
// (experiments/suites/paper.toml) before and after compaction, and what compaction costs.
//
// Through an in-process server on a fresh SQLite file: the suite is registered and run `--runs`
// times (default 2); Admin.Compact with keep_runs 1 then compacts every run but the newest.
// Printed: each run's bytes (Store::JobBytes of its jobs: series blobs, result rows, compacted
// forms) before and after, the database file (page_count x page_size) before and after with
// the bytes given back by incremental_vacuum, and the wall time of the compaction, per run.
// A second Compact shows the no-op's cost.
//
//   retention_bench [--suite FILE] [--runs N] [--threads N]

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "bench/suite_server.h"
#include "client/service_client.h"
#include "worker/solvers/sdp.h"

namespace {

using Clock = std::chrono::steady_clock;

int Fail(const std::string& what) {
  std::fprintf(stderr, "retention_bench: %s\n", what.c_str());
  return 1;
}

double Mb(int64_t bytes) { return static_cast<double>(bytes) / 1e6; }

}  // namespace

int main(int argc, char** argv) {
  alicebench::LimitBlasToOneThread();  // as the alicebench binaries do (worker/solvers/sdp.h)
  using namespace alicebench;
  std::string suite_path = std::string(ALICEBENCH_SOURCE_DIR) + "/experiments/suites/paper.toml";
  int runs = 2, threads = 2;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--suite")
      suite_path = argv[i + 1];
    else if (a == "--runs")
      runs = std::atoi(argv[i + 1]);
    else if (a == "--threads")
      threads = std::atoi(argv[i + 1]);
    else
      return Fail("unknown flag " + a);
  }
  if (runs < 2) return Fail("--runs: at least 2 (the newest run is kept)");
  absl::StatusOr<std::unique_ptr<bench::SuiteServer>> env =
      bench::SuiteServer::Start(suite_path, threads, "retention-bench");
  if (!env.ok()) return Fail(std::string(env.status().message()));
  const v1::Suite& suite = (*env)->suite();
  ServiceClient& client = (*env)->client();
  for (int r = 0; r < runs; ++r) {
    v1::StartRunRequest req;
    req.set_suite(suite.name());
    req.set_slot(absl::StrCat("night-", r));
    const auto start = Clock::now();
    absl::StatusOr<v1::Run> run = client.StartRun(req);
    if (!run.ok()) return Fail(std::string(run.status().message()));
    std::vector<std::string> jobs;
    for (const v1::RunJob& j : run->jobs()) jobs.push_back(j.job());
    if (absl::Status s = bench::WaitAll(client, jobs); !s.ok()) {
      return Fail(std::string(s.message()));
    }
    std::printf("run %s (%d jobs) in %.1f s\n", run->name().c_str(), run->jobs_size(),
                std::chrono::duration<double>(Clock::now() - start).count());
  }

  for (int pass = 0; pass < 2; ++pass) {
    v1::CompactRequest req;
    req.set_keep_runs(1);
    int compacted = 0;
    absl::StatusOr<v1::CompactProgress> done = client.Compact(req, [&](const v1::RunCompaction& r) {
      if (r.jobs_compacted() > 0) ++compacted;
      std::printf("  %s %-17s %8.2f MB -> %6.3f MB (%.0fx)\n", r.run().c_str(), r.action().c_str(),
                  Mb(r.bytes_before()), Mb(r.bytes_after()),
                  r.bytes_after() > 0
                      ? static_cast<double>(r.bytes_before()) / static_cast<double>(r.bytes_after())
                      : 0.0);
    });
    if (!done.ok()) return Fail(std::string(done.status().message()));
    std::printf(
        "%s: runs %.2f MB -> %.2f MB; database %.2f MB -> %.2f MB (%.2f MB given back, "
        "%.2f MB free); %.2f s",
        pass == 0 ? "compact" : "compact again (no-op)", Mb(done->bytes_before()),
        Mb(done->bytes_after()), Mb(done->database_bytes_before()),
        Mb(done->database_bytes_after()), Mb(done->reclaimed_bytes()), Mb(done->free_bytes_after()),
        done->seconds());
    if (compacted > 0) std::printf(", %.2f s per run", done->seconds() / compacted);
    std::printf("\n");
  }
  return 0;
}
