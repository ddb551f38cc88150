// The robust Dean et al. 2018 baselines (worker/controllers/dean/sls.h): time per design and per
// preset run.
//
//   sls_bench [--spec experiments/dean2018.toml] [--threads 2] [--repeats 5] [--trials 500]
//             [--sdp-trials 50] [--skip-preset] [--quantiles]
//
// Part 1, one design at Dean's sizes (n = m = 3, F = 12, gamma 0.98, alpha 0.5): the median wall
// and CPU time over `repeats` calls of each formulation x library, at an error size where the
// H-infinity bound is active (eps = 0.47), one where it is not (eps = 0.2, screen off and on),
// and one where nothing is feasible (eps = 2); and sls_cl. Ratios are against the LMI form on
// SDPA measured in the same run (the direct transcription of their CVXPY program), and against
// the nominal design (one DARE) on the same estimate.
//
// Part 2, the preset: dean2018 with sls_fir and sls_cl (appended with the notebook's parameters
// when the spec lacks them), each alone on `threads` threads, next to optimal alone (the
// reference: the trial loop with a fixed gain); then sls_fir with the screen off (every design
// an SDP) on `sdp-trials` trials.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <functional>
#include <string>
#include <vector>

#include "bench/bench_util.h"
#include "worker/analysis/curves.h"
#include "worker/experiment/experiment.h"
#include "worker/solvers/riccati.h"
#include "worker/runner/runner.h"
#include "worker/solvers/sls_synthesis.h"
#include "worker/solvers/sdp.h"
#include "worker/model/spec_io.h"

namespace {

using alicebench::Mat;

using alicebench::bench::Median;

struct Timing {
  double wall = 0.0;  // median seconds
  double cpu = 0.0;   // median process CPU seconds: robust on a loaded machine
};

Timing Measure(int repeats, const std::function<void()>& f) {
  std::vector<double> wall, cpu;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::clock_t c0 = std::clock();
    f();
    cpu.push_back(static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
    wall.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return {Median(wall), Median(cpu)};
}

alicebench::RobustSynthesisProblem DeanProblem(double eps) {
  Mat A(3, 3);
  A << 1.01, 0.01, 0, 0.01, 1.01, 0.01, 0, 0.01, 1.01;
  return {A, Mat::Identity(3, 3), 10.0 * Mat::Identity(3, 3), Mat::Identity(3, 3), eps, eps};
}

void PerDesign(int repeats) {
  using alicebench::SdpLibrary;
  using alicebench::SlsFirFormulation;
  std::printf("Part 1: one design, median of %d calls (wall / cpu, ms)\n", repeats);
  const alicebench::RobustSynthesisProblem p_ref = DeanProblem(0.47);
  const Timing dare = Measure(
      repeats, [&] { (void)alicebench::SolveDare(p_ref.A_hat, p_ref.B_hat, p_ref.Q, p_ref.R); });
  struct Case {
    const char* name;
    double eps;
    SlsFirFormulation formulation;
    SdpLibrary library;
    bool screen;
  };
  const std::vector<Case> cases = {
      {"active  lmi      sdpa", 0.47, SlsFirFormulation::kLmi, SdpLibrary::kSdpa, false},
      {"active  lmi      csdp", 0.47, SlsFirFormulation::kLmi, SdpLibrary::kCsdp, false},
      {"active  equality sdpa", 0.47, SlsFirFormulation::kEquality, SdpLibrary::kSdpa, false},
      {"active  equality csdp", 0.47, SlsFirFormulation::kEquality, SdpLibrary::kCsdp, false},
      {"active  default (screen+eq+csdp)", 0.47, SlsFirFormulation::kAuto, SdpLibrary::kCsdp, true},
      {"inactive lmi     sdpa", 0.2, SlsFirFormulation::kLmi, SdpLibrary::kSdpa, false},
      {"inactive equality csdp", 0.2, SlsFirFormulation::kEquality, SdpLibrary::kCsdp, false},
      {"inactive default (screen)", 0.2, SlsFirFormulation::kAuto, SdpLibrary::kCsdp, true},
      {"infeasible lmi   sdpa", 2.0, SlsFirFormulation::kLmi, SdpLibrary::kSdpa, false},
      {"infeasible equality csdp", 2.0, SlsFirFormulation::kEquality, SdpLibrary::kCsdp, false},
  };
  double reference = 0.0;
  for (const Case& c : cases) {
    const alicebench::RobustSynthesisProblem p = DeanProblem(c.eps);
    alicebench::SlsFirOptions o;
    o.formulation = c.formulation;
    o.sdp.library = c.library;
    o.screen_inactive_hinf = c.screen;
    alicebench::SlsFirDesign last;
    const Timing t = Measure(repeats, [&] {
      absl::StatusOr<alicebench::SlsFirDesign> d = alicebench::SynthesizeSlsFir(p, o);
      if (d.ok()) last = *std::move(d);
    });
    if (reference == 0.0) reference = t.cpu;
    std::printf(
        "  sls_fir %-33s %8.1f / %8.1f   cpu %5.2fx lmi-sdpa  %7.0fx dare   %-13s %-17s "
        "vars %4d  h2 %.6f\n",
        c.name, 1e3 * t.wall, 1e3 * t.cpu, t.cpu / reference, t.cpu / dare.cpu,
        last.outcome.path.c_str(), alicebench::SdpStatusName(last.outcome.status),
        last.outcome.num_variables, last.h2_squared);
  }
  for (SdpLibrary lib : {SdpLibrary::kSdpa, SdpLibrary::kCsdp}) {
    for (double eps : {0.1, 2.0}) {
      const alicebench::RobustSynthesisProblem p = DeanProblem(eps);
      alicebench::SlsClOptions o;
      o.sdp.library = lib;
      alicebench::SlsClDesign last;
      const Timing t = Measure(repeats, [&] {
        absl::StatusOr<alicebench::SlsClDesign> d = alicebench::SynthesizeSlsCommonLyapunov(p, o);
        if (d.ok()) last = *std::move(d);
      });
      std::printf(
          "  sls_cl  eps %-4.2g %-24s %8.2f / %8.2f   cpu %5.3fx lmi-sdpa  %7.0fx dare   %s\n", eps,
          alicebench::SdpLibraryName(lib), 1e3 * t.wall, 1e3 * t.cpu, t.cpu / reference,
          t.cpu / dare.cpu, alicebench::SdpStatusName(last.outcome.status));
    }
  }
  std::printf("  (reference) nominal design, one DARE: %.3f / %.3f ms\n", 1e3 * dare.wall,
              1e3 * dare.cpu);
}

std::shared_ptr<const alicebench::Experiment> Build(const alicebench::v1::ExperimentSpec& s) {
  absl::StatusOr<std::shared_ptr<const alicebench::Experiment>> e =
      alicebench::Experiment::Create(s);
  if (!e.ok()) {
    std::fprintf(stderr, "%s\n", std::string(e.status().message()).c_str());
    std::exit(1);
  }
  return *e;
}

alicebench::v1::ExperimentSpec Only(const alicebench::v1::ExperimentSpec& spec,
                                    const std::string& label, int64_t trials) {
  alicebench::v1::ExperimentSpec s = spec;
  s.clear_algorithms();
  for (const auto& a : spec.algorithms())
    if (a.label() == label) *s.add_algorithms() = a;
  s.set_trials(trials);
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  alicebench::LimitBlasToOneThread();  // as the alicebench binaries do (worker/solvers/sdp.h)
  std::string spec_path = std::string(ALICEBENCH_SOURCE_DIR) + "/experiments/dean2018.toml";
  int threads = 2, repeats = 5;
  int64_t trials = 500, sdp_trials = 50;
  bool preset = true, quantiles = false;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--spec") && i + 1 < argc)
      spec_path = argv[++i];
    else if (!std::strcmp(argv[i], "--threads") && i + 1 < argc)
      threads = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--repeats") && i + 1 < argc)
      repeats = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--trials") && i + 1 < argc)
      trials = std::atoll(argv[++i]);
    else if (!std::strcmp(argv[i], "--sdp-trials") && i + 1 < argc)
      sdp_trials = std::atoll(argv[++i]);
    else if (!std::strcmp(argv[i], "--skip-preset"))
      preset = false;
    else if (!std::strcmp(argv[i], "--quantiles"))
      quantiles = true;
    else {
      std::fprintf(stderr,
                   "usage: %s [--spec F] [--threads N] [--repeats R] [--trials T] "
                   "[--sdp-trials S] [--skip-preset] [--quantiles]\n",
                   argv[0]);
      return 2;
    }
  }
  PerDesign(repeats);
  if (!preset) return 0;

  absl::StatusOr<alicebench::v1::ExperimentSpec> spec = alicebench::ParseSpecFile(spec_path);
  if (!spec.ok()) {
    std::fprintf(stderr, "%s\n", std::string(spec.status().message()).c_str());
    return 1;
  }
  // The notebook's sls_fir_ctor / sls_cl_ctor, when the spec does not list them.
  bool has_fir = false, has_cl = false;
  for (const auto& a : spec->algorithms()) {
    has_fir |= a.label() == "sls_fir";
    has_cl |= a.label() == "sls_cl";
  }
  if (!has_fir) {
    auto* a = spec->add_algorithms();
    a->set_label("sls_fir");
    a->mutable_sls_fir();
  }
  if (!has_cl) {
    auto* a = spec->add_algorithms();
    a->set_label("sls_cl");
    a->mutable_sls_cl();
  }
  std::printf("Part 2: %s, T = %lld, %d threads, median of %d runs\n", spec->name().c_str(),
              static_cast<long long>(spec->horizon()), threads, repeats);
  auto run = [&](const alicebench::Experiment& e, std::vector<alicebench::TrialResult>* out) {
    alicebench::RunOptions opts;
    opts.threads = threads;
    return Measure(repeats, [&] {
      std::vector<alicebench::TrialResult> r = alicebench::RunExperiment(e, opts);
      if (out != nullptr) *out = std::move(r);
    });
  };
  const auto ref_e = Build(Only(*spec, "optimal", trials));
  const Timing ref = run(*ref_e, nullptr);
  std::printf("  %-34s wall %8.3f s  cpu %8.3f s\n",
              (std::to_string(trials) + " trials optimal (reference)").c_str(), ref.wall, ref.cpu);
  for (const char* label : {"sls_fir", "sls_cl"}) {
    const auto e = Build(Only(*spec, label, trials));
    std::vector<alicebench::TrialResult> results;
    const Timing t = run(*e, &results);
    int64_t calls = 0, fallbacks = 0, infeasible = 0, failed = 0;
    for (const auto& r : results) {
      calls += r.counters.back().solver_calls;
      fallbacks += r.counters.back().fallbacks;
      infeasible += r.counters.back().infeasible_steps;
      failed += r.outcome == alicebench::Outcome::kAlgorithmFailed;
    }
    std::printf(
        "  %-34s wall %8.3f s  cpu %8.3f s  (cpu %6.1fx optimal)  designs %lld (%.2f ms cpu each)"
        "  infeasible %lld  fallbacks %lld  failed trials %lld\n",
        (std::to_string(trials) + " trials " + label).c_str(), t.wall, t.cpu, t.cpu / ref.cpu,
        static_cast<long long>(calls), 1e3 * (t.cpu - ref.cpu) / std::max<int64_t>(calls, 1),
        static_cast<long long>(infeasible), static_cast<long long>(fallbacks),
        static_cast<long long>(failed));
    if (quantiles) {
      alicebench::CurveRequest req;
      req.metric = alicebench::Metric::kRegretAvg;
      req.quantiles = {0.5, 0.9};
      for (int64_t k : {10, 50, 100, 200})
        if (k <= e->horizon()) req.at.push_back(k);
      absl::StatusOr<std::vector<alicebench::AlgorithmCurve>> curves =
          alicebench::ComputeCurves(*e, results, req);
      if (curves.ok()) {
        for (const auto& c : *curves) {
          std::printf("      R_avg median / p90 at");
          for (size_t i = 0; i < c.steps.size(); ++i)
            std::printf("  t=%lld: %.1f / %.1f", static_cast<long long>(c.steps[i]),
                        c.quantiles[0][i], c.quantiles[1][i]);
          std::printf("\n");
        }
      }
    }
  }
  // Every design an SDP: the screen off.
  alicebench::v1::ExperimentSpec s = Only(*spec, "sls_fir", sdp_trials);
  s.mutable_algorithms(0)->mutable_sls_fir()->set_screen_inactive_hinf(false);
  const auto e = Build(s);
  std::vector<alicebench::TrialResult> results;
  const Timing t = run(*e, &results);
  int64_t calls = 0;
  for (const auto& r : results) calls += r.counters.back().solver_calls;
  std::printf("  %-34s wall %8.3f s  cpu %8.3f s  designs %lld (%.1f ms cpu each)\n",
              (std::to_string(sdp_trials) + " trials sls_fir, screen off").c_str(), t.wall, t.cpu,
              static_cast<long long>(calls), 1e3 * t.cpu / std::max<int64_t>(calls, 1));
  return 0;
}
