// Speed of the per-step solver of Alice, Eq. (9) [k] (worker/solvers/alice_solver.h).
//
// Target: median solve <= 10 us for n = m = 3 with the constraint active and lambda > 0 (it is
// on the hot path: 500 trials x 1000 steps per experiment). The machines are shared and noisy,
// so every figure is also printed as a ratio against a reference measured in the same run: an
// Eigen LLT factorisation and solve of a 9 x 9 SPD system (the size of the unconstrained,
// lambda = 0 normal equations of a 3 x 3 gain).
//
// Instances look like the controller's: B = I (the paper's experiments), A = Dean et al.'s
// system, S, Z, c summed over 50 steps of data, K_t a previous gain; the radius is placed
// strictly between the least achievable ||x_hat|| and the unconstrained one, so the constraint
// is active. 64 instances are cycled so that one problem's branch pattern is not learned.
#include <benchmark/benchmark.h>

#include <cstdio>
#include <map>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "worker/solvers/alice_solver.h"

namespace alicebench {
namespace {

constexpr int kInstances = 64;
constexpr int kSteps = 50;

struct Corpus {
  Mat B;
  std::vector<AliceStepProblem> problems;
};

Corpus MakeCorpus(bool constrained, double lambda, LambdaNorm norm) {
  std::mt19937_64 rng(2024);
  std::normal_distribution<double> N;
  const int n = 3;
  Mat A(3, 3);
  A << 1.01, 0.01, 0.0, 0.01, 1.01, 0.01, 0.0, 0.01, 1.01;
  Corpus c;
  c.B = Mat::Identity(n, n);
  AliceStepSolver solver(c.B);
  for (int k = 0; k < kInstances; ++k) {
    AliceStepProblem p;
    p.S = Mat::Zero(n, n);
    p.Z = Mat::Zero(n, n);
    p.eta = 10.0;
    p.beta = 1.0;
    p.lambda = lambda;
    p.norm = norm;
    Vec x(n), w(n);
    for (int i = 0; i < n; ++i) x(i) = 5.0 * N(rng);
    Vec x_prev = x;
    for (int t = 0; t < kSteps; ++t) {
      Vec u(n);
      for (int i = 0; i < n; ++i) u(i) = N(rng);
      for (int i = 0; i < n; ++i) w(i) = N(rng);
      const Vec x_next = A * x + c.B * u + w;
      const Vec z = x_next - c.B * u;
      p.S += x * x.transpose();
      p.Z += z * x.transpose();
      p.c += z.squaredNorm();
      x_prev = x;
      x = x_next;
      p.z_t = z;
    }
    p.x_prev = x_prev;
    p.s_terms = kSteps;    // as the controller counts: the rank tolerance of S
    p.x_prev_in_S = true;  // x_prev x_prev' is S's last term
    p.K_prev = Mat::Zero(n, n);
    for (int i = 0; i < n * n; ++i) p.K_prev.data()[i] = -0.5 * (i % 4 == 0) + 0.05 * N(rng);
    p.constrained = false;
    if (constrained) {
      AliceStepSolution s;
      solver.Solve(p, &s);
      // B = I: the least ||x_hat|| is 0; half the unconstrained value makes it active.
      p.constrained = true;
      p.radius = 0.5 * s.constraint_value;
    }
    c.problems.push_back(p);
  }
  return c;
}

void RunSolver(benchmark::State& state, bool constrained, double lambda, LambdaNorm norm) {
  const Corpus c = MakeCorpus(constrained, lambda, norm);
  AliceStepSolver solver(c.B);
  AliceStepSolution s;
  int active = 0, iterations = 0;
  for (const AliceStepProblem& p : c.problems) {
    solver.Solve(p, &s);
    active += s.constraint_active;
    iterations += s.iterations;
    if (s.status != StepStatus::kOptimal) state.SkipWithError("a solve was not optimal");
  }
  size_t k = 0;
  for (auto _ : state) {
    solver.Solve(c.problems[k], &s);
    benchmark::DoNotOptimize(s.K.data());
    benchmark::ClobberMemory();
    k = (k + 1) % c.problems.size();
  }
  state.counters["active_share"] = static_cast<double>(active) / kInstances;
  state.counters["mean_iterations"] = static_cast<double>(iterations) / kInstances;
}

void BM_FrobeniusConstrainedActive(benchmark::State& state) {
  RunSolver(state, true, 1e-3, LambdaNorm::kFrobenius);
}
void BM_FrobeniusUnconstrained(benchmark::State& state) {
  RunSolver(state, false, 1e-3, LambdaNorm::kFrobenius);
}
void BM_FrobeniusLambdaZeroConstrained(benchmark::State& state) {
  RunSolver(state, true, 0.0, LambdaNorm::kFrobenius);
}
void BM_SpectralConstrainedActive(benchmark::State& state) {
  RunSolver(state, true, 1e-3, LambdaNorm::kSpectral);
}

// Reference: Eigen LLT of a 9 x 9 SPD matrix and one solve (preallocated, as the solver is).
void BM_ReferenceEigenLlt9(benchmark::State& state) {
  std::mt19937_64 rng(7);
  std::normal_distribution<double> N;
  Mat M(9, 9);
  for (int i = 0; i < 81; ++i) M.data()[i] = N(rng);
  const Mat H = M * M.transpose() + Mat::Identity(9, 9);
  Vec b(9), x(9);
  for (int i = 0; i < 9; ++i) b(i) = N(rng);
  Eigen::LLT<Mat> llt(9);
  for (auto _ : state) {
    llt.compute(H);
    x = llt.solve(b);
    benchmark::DoNotOptimize(x.data());
    benchmark::ClobberMemory();
  }
}

constexpr int kRepetitions = 15;
BENCHMARK(BM_ReferenceEigenLlt9)->Repetitions(kRepetitions)->ReportAggregatesOnly(true);
BENCHMARK(BM_FrobeniusConstrainedActive)->Repetitions(kRepetitions)->ReportAggregatesOnly(true);
BENCHMARK(BM_FrobeniusUnconstrained)->Repetitions(kRepetitions)->ReportAggregatesOnly(true);
BENCHMARK(BM_FrobeniusLambdaZeroConstrained)
    ->Repetitions(kRepetitions)
    ->ReportAggregatesOnly(true);
BENCHMARK(BM_SpectralConstrainedActive)->Repetitions(5)->ReportAggregatesOnly(true);

// Console output plus, at the end, each median as a ratio to the reference's median.
class RatioReporter : public benchmark::ConsoleReporter {
 public:
  RatioReporter() : ConsoleReporter(OO_Tabular) {}
  void ReportRuns(const std::vector<Run>& runs) override {
    ConsoleReporter::ReportRuns(runs);
    for (const Run& r : runs)
      if (r.run_type == Run::RT_Aggregate && r.aggregate_name == "median")
        medians_[r.run_name.function_name] = {r.GetAdjustedRealTime(),
                                              r.GetAdjustedCPUTime()};
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    const auto ref = medians_.find("BM_ReferenceEigenLlt9");
    if (ref == medians_.end()) return;
    // Both clocks: on a shared machine the real time includes waiting for a core.
    std::printf("\nmedians relative to BM_ReferenceEigenLlt9 (real %.1f ns, cpu %.1f ns):\n",
                ref->second.first, ref->second.second);
    for (const auto& [name, t] : medians_)
      std::printf("  %-36s real %10.1f ns (%7.2f x)   cpu %10.1f ns (%7.2f x)\n", name.c_str(),
                  t.first, t.first / ref->second.first, t.second, t.second / ref->second.second);
  }

 private:
  std::map<std::string, std::pair<double, double>> medians_;  // real, cpu
};

}  // namespace
}  // namespace alicebench

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  alicebench::RatioReporter reporter;  // tabular, no colour codes
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
