// The overhead of `regress run` over the same jobs submitted alone (docs/storage.md, Storage
// cost). On one in-process server (loopback, a fresh SQLite file), each repetition runs the
// paper suite (experiments/suites/paper.toml) twice, in alternating order:
//   regress  StartRun of a new slot (the run row, one job per spec, labelled), then every job
//            waited for;
//   alone    CreateJob of each of the suite's specs, all submitted at once as StartRun does,
//            then every job waited for.
// Printed: each repetition's wall times and their ratio, then the medians and the median of the
// ratios. The build machine is shared, so only same-run ratios mean anything.
//
//   regress_overhead_bench [--suite FILE] [--reps N] [--threads N]

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "bench/bench_util.h"
#include "bench/suite_server.h"
#include "client/service_client.h"
#include "worker/solvers/sdp.h"

namespace {

using Clock = std::chrono::steady_clock;

int Fail(const std::string& what) {
  std::fprintf(stderr, "regress_overhead_bench: %s\n", what.c_str());
  return 1;
}

using alicebench::bench::Median;

}  // namespace

int main(int argc, char** argv) {
  alicebench::LimitBlasToOneThread();  // as the alicebench binaries do (worker/solvers/sdp.h)
  using namespace alicebench;
  std::string suite_path = std::string(ALICEBENCH_SOURCE_DIR) + "/experiments/suites/paper.toml";
  int reps = 5, threads = 2;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--suite")
      suite_path = argv[i + 1];
    else if (a == "--reps")
      reps = std::atoi(argv[i + 1]);
    else if (a == "--threads")
      threads = std::atoi(argv[i + 1]);
    else
      return Fail("unknown flag " + a);
  }
  absl::StatusOr<std::unique_ptr<bench::SuiteServer>> env =
      bench::SuiteServer::Start(suite_path, threads, "regress-overhead");
  if (!env.ok()) return Fail(std::string(env.status().message()));
  const v1::Suite& suite = (*env)->suite();
  ServiceClient& client = (*env)->client();
  std::printf("%s: %d specs, %d trial threads, %d interleaved repetitions\n", suite_path.c_str(),
              suite.specs_size(), threads, reps);

  auto regress = [&](int rep) -> absl::Status {
    v1::StartRunRequest req;
    req.set_suite(suite.name());
    req.set_slot(absl::StrCat("bench-", rep));
    absl::StatusOr<v1::Run> run = client.StartRun(req);
    if (!run.ok()) return run.status();
    std::vector<std::string> jobs;
    for (const v1::RunJob& j : run->jobs()) jobs.push_back(j.job());
    return bench::WaitAll(client, jobs);
  };
  auto alone = [&]() -> absl::Status {
    std::vector<std::string> jobs;
    for (const v1::SuiteSpec& s : suite.specs()) {
      v1::CreateJobRequest req;
      *req.mutable_spec() = s.spec();
      absl::StatusOr<v1::Job> job = client.CreateJob(req);
      if (!job.ok()) return job.status();
      jobs.push_back(job->name());
    }
    return bench::WaitAll(client, jobs);
  };
  std::vector<double> regress_s, alone_s, ratios;
  for (int rep = 0; rep < reps; ++rep) {
    double t_regress = 0.0, t_alone = 0.0;
    for (int k = 0; k < 2; ++k) {
      const bool run_regress = (k + rep) % 2 == 0;
      const auto start = Clock::now();
      absl::Status s = run_regress ? regress(rep) : alone();
      if (!s.ok()) return Fail(std::string(s.message()));
      (run_regress ? t_regress : t_alone) =
          std::chrono::duration<double>(Clock::now() - start).count();
    }
    regress_s.push_back(t_regress);
    alone_s.push_back(t_alone);
    ratios.push_back(t_regress / t_alone);
    std::printf("rep %d: regress run %.2f s, jobs alone %.2f s, ratio %.3f\n", rep + 1, t_regress,
                t_alone, ratios.back());
    std::fflush(stdout);
  }
  std::printf(
      "regress run over the jobs alone: medians %.2f s / %.2f s = %.3f; median ratio %.3f\n",
      Median(regress_s), Median(alone_s), Median(regress_s) / Median(alone_s), Median(ratios));
  return 0;
}
