// The Dean et al. 2018 suite at full size (issue 3): optimal + nominal + ofu + ts, 500 trials x
// T = 200 on 2 threads; target about 1 s wall (their Python takes about two minutes for it).
//
//   dean_bench [--spec experiments/dean2018.toml] [--threads 2] [--repeats 5] [--quantiles]
//
// Prints the median wall and CPU time of `repeats` runs of the whole suite, and of each algorithm
// alone, with the CPU ratio to `optimal` alone measured in the same run (the reference: the trial
// loop with a fixed gain, so the ratio is the cost of each method's learning). --quantiles also prints the
// median and 90th percentile of R_avg (DEAN convention) at t = 10, 50, 100, 200.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <cstring>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "worker/analysis/curves.h"
#include "worker/experiment/experiment.h"
#include "worker/runner/runner.h"
#include "worker/solvers/sdp.h"
#include "worker/model/spec_io.h"

namespace {

using alicebench::Experiment;

using alicebench::bench::Median;

struct Timing {
  double wall = 0.0;  // median wall seconds
  double cpu = 0.0;   // median process CPU seconds (all threads): robust on a loaded machine
};

// Medians over `repeats` runs of `e`.
Timing Time(const Experiment& e, int threads, int repeats,
            std::vector<alicebench::TrialResult>* last) {
  std::vector<double> wall, cpu;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::clock_t c0 = std::clock();
    alicebench::RunOptions opts;
    opts.threads = threads;
    std::vector<alicebench::TrialResult> res = alicebench::RunExperiment(e, opts);
    cpu.push_back(static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
    wall.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    if (last != nullptr) *last = std::move(res);
  }
  return {Median(wall), Median(cpu)};
}

std::shared_ptr<const Experiment> Subset(const alicebench::v1::ExperimentSpec& spec,
                                         const std::vector<std::string>& labels) {
  alicebench::v1::ExperimentSpec s = spec;
  s.clear_algorithms();
  for (const auto& a : spec.algorithms())
    if (std::find(labels.begin(), labels.end(), a.label()) != labels.end())
      *s.add_algorithms() = a;
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(s);
  if (!e.ok()) {
    std::fprintf(stderr, "%s\n", std::string(e.status().message()).c_str());
    std::exit(1);
  }
  return *e;
}

}  // namespace

int main(int argc, char** argv) {
  alicebench::LimitBlasToOneThread();  // as the alicebench binaries do (worker/solvers/sdp.h)
  std::string spec_path = std::string(ALICEBENCH_SOURCE_DIR) + "/experiments/dean2018.toml";
  int threads = 2, repeats = 5;
  bool quantiles = false;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--spec") && i + 1 < argc) spec_path = argv[++i];
    else if (!std::strcmp(argv[i], "--threads") && i + 1 < argc) threads = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--repeats") && i + 1 < argc) repeats = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--quantiles")) quantiles = true;
    else {
      std::fprintf(stderr, "usage: %s [--spec F] [--threads N] [--repeats R] [--quantiles]\n",
                   argv[0]);
      return 2;
    }
  }
  absl::StatusOr<alicebench::v1::ExperimentSpec> spec = alicebench::ParseSpecFile(spec_path);
  if (!spec.ok()) {
    std::fprintf(stderr, "%s\n", std::string(spec.status().message()).c_str());
    return 1;
  }
  const std::vector<std::string> suite = {"optimal", "nominal", "ofu", "ts"};
  auto all = Subset(*spec, suite);
  std::printf("dean_bench: %s, %lld trials x T = %lld, %d threads, median of %d runs\n",
              spec->name().c_str(), static_cast<long long>(all->trials()),
              static_cast<long long>(all->horizon()), threads, repeats);

  std::vector<alicebench::TrialResult> results;
  const Timing ref = Time(*Subset(*spec, {"optimal"}), threads, repeats, nullptr);
  auto report = [&](const char* what, const Timing& t) {
    std::printf("  %-22s wall %7.3f s  cpu %7.3f s   (cpu %5.1fx optimal alone)\n", what, t.wall,
                t.cpu, t.cpu / ref.cpu);
  };
  report("optimal+nominal+ofu+ts", Time(*all, threads, repeats, &results));
  report("optimal (reference)", ref);
  for (const char* label : {"nominal", "ofu", "ts"})
    report(label, Time(*Subset(*spec, {label}), threads, repeats, nullptr));

  if (quantiles) {
    alicebench::CurveRequest req;
    req.metric = alicebench::Metric::kRegretAvg;
    req.quantiles = {0.5, 0.9};
    for (int64_t k : {10, 50, 100, 200})
      if (k <= all->horizon()) req.at.push_back(k);
    absl::StatusOr<std::vector<alicebench::AlgorithmCurve>> curves =
        alicebench::ComputeCurves(*all, results, req);
    if (!curves.ok()) {
      std::fprintf(stderr, "%s\n", std::string(curves.status().message()).c_str());
      return 1;
    }
    std::printf("R_avg (DEAN), median / p90 over %lld trials:\n",
                static_cast<long long>(all->trials()));
    std::printf("  %-10s", "t");
    for (int64_t k : req.at) std::printf(" %20lld", static_cast<long long>(k));
    std::printf("   outcomes ok/div/fail\n");
    for (const auto& c : *curves) {
      std::printf("  %-10s", c.label.c_str());
      for (size_t i = 0; i < c.steps.size(); ++i)
        std::printf(" %9.1f / %8.1f", c.quantiles[0][i], c.quantiles[1][i]);
      std::printf("   %lld/%lld/%lld\n", static_cast<long long>(c.outcomes.ok),
                  static_cast<long long>(c.outcomes.diverged),
                  static_cast<long long>(c.outcomes.algorithm_failed));
    }
  }
  return 0;
}
