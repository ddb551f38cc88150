// Throughput of the trial engine on the paper's Experiment 1 (alice_exp1: 500 trials x T = 1000,
// alice + optimal), on 1 and 2 threads, and of the whole `alicebench run` process.
//
// Targets (issue 2): the whole process within 0.3 s wall on 2 threads without --out; 2-thread
// speedup >= 1.7. The machines are shared and noisy, so every figure is a median of interleaved
// repetitions and is printed next to a reference measured in the same run: the same experiment
// with `optimal` alone (the environment, comparator and bookkeeping without Alice's solves).
//
//   bench/engine_bench [repetitions=7]
#include <sys/wait.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "worker/experiment/experiment.h"
#include "worker/runner/runner.h"
#include "worker/solvers/sdp.h"
#include "worker/model/spec_io.h"

#include <fstream>
#include <google/protobuf/util/json_util.h>

namespace {

using Clock = std::chrono::steady_clock;

using alicebench::bench::Median;

double TimeRun(const alicebench::Experiment& e, int threads) {
  alicebench::RunOptions o;
  o.threads = threads;
  const auto t0 = Clock::now();
  const auto results = alicebench::RunExperiment(e, o);
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  if (results.size() != static_cast<size_t>(e.trials()) * e.algorithms().size()) std::abort();
  return s;
}

double TimeProcess(const std::string& cmd) {
  const auto t0 = Clock::now();
  if (std::system(cmd.c_str()) != 0) {
    std::fprintf(stderr, "failed: %s\n", cmd.c_str());
    std::exit(1);
  }
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  alicebench::LimitBlasToOneThread();  // as the alicebench binaries do (worker/solvers/sdp.h)
  const int reps = argc > 1 ? std::atoi(argv[1]) : 7;
  const std::string preset = std::string(ALICEBENCH_SOURCE_DIR) + "/experiments/alice_exp1.toml";
  auto spec = alicebench::ParseSpecFile(preset);
  if (!spec.ok()) {
    std::fprintf(stderr, "%s\n", std::string(spec.status().message()).c_str());
    return 1;
  }
  // The target is for the paper's pair, alice and optimal (the preset also carries the Dean set).
  {
    alicebench::v1::ExperimentSpec pair = *spec;
    pair.clear_algorithms();
    for (const auto& a : spec->algorithms())
      if (a.has_alice() || a.has_optimal()) *pair.add_algorithms() = a;
    *spec = pair;
  }
  const std::string pair_path = "/tmp/engine_bench_alice_exp1_pair.json";
  {
    std::string json;
    if (!google::protobuf::util::MessageToJsonString(*spec, &json).ok()) return 1;
    std::ofstream(pair_path) << json;
  }
  auto exp = alicebench::Experiment::Create(*spec);
  // The reference: the same experiment with `optimal` alone.
  alicebench::v1::ExperimentSpec ref_spec = *spec;
  ref_spec.clear_algorithms();
  for (const auto& a : spec->algorithms())
    if (a.has_optimal()) *ref_spec.add_algorithms() = a;
  auto ref = alicebench::Experiment::Create(ref_spec);
  if (!exp.ok() || !ref.ok()) return 1;

  // The whole process both ways: through the in-process server (the default; a fresh database
  // file each time, removed after) and with --local (the engine alone, no server, no SQLite).
  const std::string db = "/tmp/engine_bench_run.db";
  const std::string rm_db = "rm -f " + db + " " + db + "-wal " + db + "-shm";
  const std::string cli = std::string(ALICEBENCH_CLI) + " run " + pair_path +
                          " -q --threads 2 --db " + db + " > /dev/null";
  const std::string cli_local = std::string(ALICEBENCH_CLI) + " run " + pair_path +
                                " -q --threads 2 --local > /dev/null";
  std::vector<double> t1, t2, tr, tp, tl;
  TimeRun(**exp, 2);  // warm-up: page in, TBB pool start
  for (int r = 0; r < reps; ++r) {
    t1.push_back(TimeRun(**exp, 1));
    t2.push_back(TimeRun(**exp, 2));
    tr.push_back(TimeRun(**ref, 1));
    if (std::system(rm_db.c_str()) != 0) return 1;
    tp.push_back(TimeProcess(cli));
    tl.push_back(TimeProcess(cli_local));
  }
  if (std::system(rm_db.c_str()) != 0) return 1;
  const double trials = static_cast<double>((*exp)->trials() * (*exp)->algorithms().size());
  const double m1 = Median(t1), m2 = Median(t2), mr = Median(tr), mp = Median(tp);
  std::printf("alice_exp1 (%lld trials x %lld algorithms x T = %lld), medians of %d\n",
              static_cast<long long>((*exp)->trials()),
              static_cast<long long>((*exp)->algorithms().size()),
              static_cast<long long>((*exp)->horizon()), reps);
  std::printf("  engine, 1 thread        %8.3f s  %9.0f trials/s\n", m1, trials / m1);
  std::printf("  engine, 2 threads       %8.3f s  %9.0f trials/s\n", m2, trials / m2);
  std::printf("  speedup 2/1 threads     %8.2f x  (target >= 1.7)\n", m1 / m2);
  std::printf("  alicebench run, 2 thr.  %8.3f s  (whole process through the in-process server, "
              "no --out; target <= 0.3 s)\n", mp);
  std::printf("  alicebench run --local  %8.3f s  (the engine alone in the process); service / "
              "local = %.2f\n", Median(tl), mp / Median(tl));
  std::printf("  reference (optimal only, 1 thread) %8.3f s; engine 1 thread / reference = %.2f\n",
              mr, m1 / mr);
  return 0;
}
