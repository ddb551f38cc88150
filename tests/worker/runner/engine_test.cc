// The trial engine end to end: hand-computed costs and regrets, the Eq. (18) [regA] check,
// explicit-noise replay, determinism across threads, outcomes.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#include "worker/analysis/curves.h"
#include "worker/controllers/alice.h"
#include "worker/controllers/controller.h"
#include "worker/experiment/experiment.h"
#include "worker/model/proto_eigen.h"
#include "worker/model/spec_io.h"
#include "worker/model/validate.h"
#include "worker/runner/runner.h"
#include "worker/solvers/riccati.h"

namespace alicebench {
namespace {

std::shared_ptr<const Experiment> Make(const std::string& toml) {
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpec(toml, SpecFormat::kToml);
  EXPECT_TRUE(spec.ok()) << spec.status();
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(*spec);
  EXPECT_TRUE(e.ok()) << e.status();
  return e.ok() ? *e : nullptr;
}

// A scalar system small enough to do by hand: A = 2, B = Q = R = 1, so the DARE
// P^2 - 4P - 1 = 0 gives P = 2 + sqrt(5) and K* = -2P/(1+P). x_0 = 1, w_1 = 0.5, w_2 = -0.25;
// Alice's warm-up (t_w = 2) plays the explicit actions u_0 = 0.3, u_1 = -0.7.
std::string TwoStepSpec(const std::string& convention) {
  return R"(
name = "two_step"
horizon = 2
trials = 1
seed = 5
[system]
A = [[2.0]]
B = [[1.0]]
[x0]
kind = "FIXED"
value = [1.0]
[disturbance]
kind = "EXPLICIT"
sigma = [1.0]
sequence = [[0.5], [-0.25]]
[cost]
convention = ")" + convention + R"("
eta = 1.0
beta = 1.0
[[algorithms]]
label = "alice"
[algorithms.alice]
t_w = 2
warmup_actions = [[0.3], [-0.7]]
)";
}

TEST(EngineTest, TwoStepHandComputedCostsAndRegrets) {
  const double P = 2 + std::sqrt(5.0), K = -2 * P / (1 + P);
  // Alice's path: x_1 = 2 + 0.3 + 0.5 = 2.8, x_2 = 5.6 - 0.7 - 0.25 = 4.65.
  // The comparator's: u = K x on the same x_0 and w.
  const double xc1 = 2 + K + 0.5, xc2 = (2 + K) * xc1 - 0.25;
  {
    std::shared_ptr<const Experiment> e = Make(TwoStepSpec("DEAN"));
    ASSERT_NE(e, nullptr);
    const TrialResult r = RunTrial(*e, 0, 0);
    ASSERT_EQ(e->checkpoints(), (std::vector<int64_t>{1, 2}));
    // DEAN: c_t = x_t'Q x_t + u_t'R u_t, t = 0, 1.
    EXPECT_DOUBLE_EQ(r.cum_cost[0], 1 + 0.09);
    EXPECT_DOUBLE_EQ(r.cum_cost[1], 1 + 0.09 + 2.8 * 2.8 + 0.49);
    const double c0 = 1 + K * K, c1 = xc1 * xc1 * (1 + K * K);
    EXPECT_NEAR(r.cum_comparator_cost[0], c0, 1e-12);
    EXPECT_NEAR(r.cum_comparator_cost[1], c0 + c1, 1e-12);
    EXPECT_NEAR(e->dynamics(0).J_star(), P, 1e-12);  // tr(P W), W = 1
    // Eq. (4) [regret] pathwise, and R_avg = cum - k J*.
    EXPECT_NEAR(MetricValue(*e, r, Metric::kRegretPath, 1), 9.42 - (c0 + c1), 1e-12);
    EXPECT_NEAR(MetricValue(*e, r, Metric::kRegretAvg, 1), 9.42 - 2 * P, 1e-12);
    EXPECT_DOUBLE_EQ(r.x_norm2[1], 4.65);
    EXPECT_DOUBLE_EQ(r.u_norm2[1], 0.7);
  }
  {
    std::shared_ptr<const Experiment> e = Make(TwoStepSpec("ALICE"));
    ASSERT_NE(e, nullptr);
    const TrialResult r = RunTrial(*e, 0, 0);
    // Eq. (3) [ft]: f_t = 1/2 x_t'Q x_t + 1/2 u_{t-1}'R u_{t-1}, t = 1, 2.
    const double f1 = 0.5 * (2.8 * 2.8 + 0.09), f2 = 0.5 * (4.65 * 4.65 + 0.49);
    EXPECT_DOUBLE_EQ(r.cum_cost[0], f1);
    EXPECT_NEAR(r.cum_cost[1], f1 + f2, 1e-12);
    const double g1 = 0.5 * (xc1 * xc1 + K * K), g2 = 0.5 * (xc2 * xc2 + K * K * xc1 * xc1);
    EXPECT_NEAR(r.cum_comparator_cost[1], g1 + g2, 1e-12);
    EXPECT_NEAR(e->dynamics(0).J_star(), P / 2, 1e-12);  // tr(P W)/2 under ALICE
    EXPECT_NEAR(MetricValue(*e, r, Metric::kRegretPath, 1), f1 + f2 - g1 - g2, 1e-12);
    EXPECT_NEAR(MetricValue(*e, r, Metric::kRegretAvg, 1), f1 + f2 - P, 1e-12);
  }
}

// Eq. (18) [regA]: with sigma = 0, lambda = 0, t_c > T and t_w = n, every solve at t >= n gives
// K_{t+1} = -eta/(eta+beta) (B'B)^+ B' A (SPEC section 3).
constexpr double kRegATol = 1e-9;

void CheckRegA(const Mat& A, const Mat& B, double eta, double beta) {
  const int n = static_cast<int>(A.rows()), m = static_cast<int>(B.cols());
  AliceConfig config;
  config.lambda = 0.0;
  config.t_w = n;
  config.t_c = 1000;  // > T
  config.eta = eta;
  config.beta = beta;
  AliceController alice(config, B, Vec::Zero(n));
  alice.Reset(RandomStream(3, 0, 99));
  const Mat BtB_pinv = (B.transpose() * B).completeOrthogonalDecomposition().pseudoInverse();
  const Mat K_expected = -eta / (eta + beta) * BtB_pinv * B.transpose() * A;
  Vec x = Vec::Ones(n), u(m);
  int solves = 0;
  for (int64_t t = 0; t < 3 * n + 5; ++t) {
    alice.Act(t, x, &u);
    if (t >= n) {
      EXPECT_LE((alice.K() - K_expected).norm(), kRegATol * std::max(1.0, K_expected.norm()))
          << "t = " << t;
      ++solves;
    }
    const Vec x_next = A * x + B * u;  // no noise
    alice.Observe(t, x_next);
    x = x_next;
    if (x.norm() < 1e-150) break;  // converged to the origin: nothing left to learn from
  }
  EXPECT_GT(solves, 0);
  EXPECT_EQ(alice.counters().solver_calls, solves);
}

TEST(EngineTest, RegAClosedFormDeanSystem) {
  Mat A(3, 3);
  A << 1.01, 0.01, 0, 0.01, 1.01, 0.01, 0, 0.01, 1.01;
  CheckRegA(A, Mat::Identity(3, 3), 10.0, 1.0);
}

TEST(EngineTest, RegAClosedFormRankDeficientB) {
  Mat A(3, 3);
  A << 0.9, 0.3, -0.2, 0.1, 1.1, 0.4, -0.3, 0.2, 0.8;
  Mat B(3, 2);
  B << 1, 0, 0, 1, 1, 1;  // m < n: B'B invertible, B B' not
  CheckRegA(A, B, 2.0, 0.5);
  Mat B2(3, 2);
  B2 << 1, 2, 0, 0, 1, 2;  // rank 1: (B'B)^+ is a true pseudo-inverse
  CheckRegA(A, B2, 1.0, 1.0);
}

const char* kGaussianSpec = R"(
name = "replay"
horizon = 300
trials = 12
seed = 20261214
[system]
A = [[1.01, 0.01, 0.0], [0.01, 1.01, 0.01], [0.0, 0.01, 1.01]]
B = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
[x0]
kind = "GAUSSIAN"
mean = [1.0, -1.0, 0.5]
cov = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
[disturbance]
sigma = [1.0, 1.0, 1.0]
[cost]
convention = "ALICE"
eta = 10.0
beta = 1.0
[[algorithms]]
label = "alice"
[algorithms.alice]
t_w = 3
[[algorithms]]
label = "optimal"
[algorithms.optimal]
)";

TEST(EngineTest, ExplicitNoiseReplayReproducesTheTrialExactly) {
  std::shared_ptr<const Experiment> e = Make(kGaussianSpec);
  ASSERT_NE(e, nullptr);
  const int64_t trial = 7;
  std::vector<StepRecord> steps;
  const TrialResult original = RunTrial(*e, 0, trial, &steps);
  ASSERT_EQ(steps.size(), 300u);

  // The same experiment with x_0 and every w written out explicitly.
  v1::ExperimentSpec spec = e->spec();
  spec.mutable_x0()->Clear();
  spec.mutable_x0()->set_kind(v1::InitialState::FIXED);
  for (double v : steps[0].x) spec.mutable_x0()->add_value(v);
  v1::Disturbance* d = spec.mutable_disturbance();
  d->set_kind(v1::Disturbance::EXPLICIT);
  Mat W(300, 3);
  for (int t = 0; t < 300; ++t)
    for (int j = 0; j < 3; ++j) W(t, j) = steps[t].w[j];
  *d->mutable_sequence() = ToProto(W);
  absl::StatusOr<std::shared_ptr<const Experiment>> replay = Experiment::Create(spec);
  ASSERT_TRUE(replay.ok()) << replay.status();
  // Same seed and trial index: Alice's own stream (her warm-up draws) is the same too.
  const TrialResult again = RunTrial(**replay, 0, trial);
  EXPECT_EQ(again.digest, original.digest);
  EXPECT_EQ(again.cum_cost, original.cum_cost);
  // And a different trial index changes Alice's warm-up, so the digest would catch a mismatch.
  EXPECT_NE(RunTrial(**replay, 0, trial + 1).digest, original.digest);
}

TEST(EngineTest, BitIdenticalForAnyThreadCountAndBlockSize) {
  std::shared_ptr<const Experiment> e = Make(kGaussianSpec);
  ASSERT_NE(e, nullptr);
  auto digests = [&](int threads, int64_t block) {
    RunOptions o;
    o.threads = threads;
    o.block_size = block;
    std::vector<uint64_t> d;
    for (const TrialResult& r : RunExperiment(*e, o)) d.push_back(r.digest);
    return d;
  };
  const std::vector<uint64_t> one = digests(1, 16);
  ASSERT_EQ(one.size(), 24u);
  EXPECT_EQ(digests(2, 16), one);
  EXPECT_EQ(digests(2, 1), one);
  EXPECT_EQ(digests(2, 5), one);
  EXPECT_EQ(digests(1, 16), one);
  // Trials differ from each other (the seeds matter).
  EXPECT_NE(one[0], one[1]);
}

// RunBlock with a SharedBlock takes each trial's x_0 and w from it, and the comparator that it
// ran once per dynamics. Every result must equal RunTrial's, which shares nothing, bit for bit,
// on every preset (the Dean protocol's prime, switching and drifting A, an algorithm with its
// own schedule) and on the rich test spec (Gaussian x_0, Student-t noise, a piecewise schedule
// of its own); also for a block inside the shared one, and with two threads asking for the
// same block at once (the second waits for the first's draws).
TEST(EngineTest, SharedDrawsAndComparatorsAreBitIdenticalToSingleTrials) {
  const std::string src = ALICEBENCH_SOURCE_DIR;
  for (const std::string& path :
       {src + "/experiments/alice_exp1.toml", src + "/experiments/alice_exp2.toml",
        src + "/experiments/alice_exp3.toml", src + "/experiments/dean2018.toml",
        src + "/tests/data/specs/rich.toml"}) {
    absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecFile(path);
    ASSERT_TRUE(spec.ok()) << spec.status();
    spec->set_trials(4);
    spec->set_horizon(std::min<int64_t>(spec->horizon(), 120));
    absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(*spec);
    ASSERT_TRUE(e.ok()) << path << ": " << e.status();
    const int algorithms = static_cast<int>((*e)->algorithms().size());
    SharedBlocks cache(**e);
    std::vector<std::vector<TrialResult>> got(static_cast<size_t>(algorithms));
    std::vector<std::thread> threads;
    for (int a = 0; a < algorithms; ++a) {  // every algorithm at once on the same block
      threads.emplace_back([&, a] {
        const std::shared_ptr<const SharedBlock> b = cache.Get(0, 4);
        got[static_cast<size_t>(a)] = RunBlock(**e, a, 0, 4, nullptr, b.get());
      });
    }
    for (std::thread& t : threads) t.join();
    const std::shared_ptr<const SharedBlock> b = cache.Get(0, 4);
    ASSERT_NE(b, nullptr);
    for (int a = 0; a < algorithms; ++a) {
      const std::string label = (*e)->algorithms()[a].label;
      ASSERT_EQ(got[static_cast<size_t>(a)].size(), 4u) << path;
      const std::vector<TrialResult> inner = RunBlock(**e, a, 1, 2, nullptr, b.get());
      ASSERT_EQ(inner.size(), 2u);
      for (int64_t i = 0; i < 4; ++i) {
        const TrialResult alone = RunTrial(**e, a, i);
        const TrialResult& r = got[static_cast<size_t>(a)][static_cast<size_t>(i)];
        EXPECT_EQ(r.trial, i);
        EXPECT_EQ(r.digest, alone.digest) << path << ": " << label << " trial " << i;
        EXPECT_EQ(r.digest, ComputeDigest(r));
        if (i >= 1 && i <= 2) {
          EXPECT_EQ(inner[static_cast<size_t>(i - 1)].digest, alone.digest);
        }
      }
    }
  }
}

TEST(EngineTest, CommonRandomNumbersAndZeroRegretOfOptimal) {
  std::shared_ptr<const Experiment> e = Make(kGaussianSpec);
  ASSERT_NE(e, nullptr);
  std::vector<StepRecord> a, o;
  RunTrial(*e, 0, 3, &a);
  const TrialResult opt = RunTrial(*e, 1, 3, &o);
  // Every algorithm of a trial sees the same x_0 and the same w sequence.
  EXPECT_EQ(a[0].x, o[0].x);
  for (size_t t = 0; t < a.size(); ++t) ASSERT_EQ(a[t].w, o[t].w) << t;
  // optimal plays the comparator's gains on the comparator's states: R_path == 0 exactly.
  for (size_t i = 0; i < opt.cum_cost.size(); ++i)
    ASSERT_EQ(MetricValue(*e, opt, Metric::kRegretPath, i), 0.0) << i;
}

// `stream_label`: an entry drawing from another label's stream plays that entry's warm-up draws
// exactly (common random numbers across variants); without it, its own label's stream differs.
TEST(EngineTest, StreamLabelSharesTheNamedEntrysDraws) {
  std::string spec = kGaussianSpec;
  spec += R"(
[[algorithms]]
label = "alice_crn"
stream_label = "alice"
[algorithms.alice]
t_w = 3
[[algorithms]]
label = "alice_own"
[algorithms.alice]
t_w = 3
)";
  std::shared_ptr<const Experiment> e = Make(spec);
  ASSERT_NE(e, nullptr);
  ASSERT_EQ(e->algorithms().size(), 4u);
  std::vector<StepRecord> base, crn, own;
  const TrialResult rb = RunTrial(*e, 0, 2, &base);
  const TrialResult rc = RunTrial(*e, 2, 2, &crn);
  RunTrial(*e, 3, 2, &own);
  ASSERT_EQ(base.size(), crn.size());
  for (size_t t = 0; t < base.size(); ++t) {
    ASSERT_EQ(base[t].u, crn[t].u) << t;
    ASSERT_EQ(base[t].x, crn[t].x) << t;
  }
  EXPECT_EQ(rb.digest, rc.digest);
  // The warm-up u_0 (t_w = 3) of its own stream is another draw.
  EXPECT_NE(base[0].u, own[0].u);
}

TEST(EngineTest, DivergedTrialsRankWorstFromTheirFailureStep) {
  std::string spec = kGaussianSpec;
  spec.replace(spec.find("seed = 20261214"), 15, "seed = 1\ndivergence_cap = 3.0");
  std::shared_ptr<const Experiment> e = Make(spec);
  ASSERT_NE(e, nullptr);
  const TrialResult r = RunTrial(*e, 0, 0);
  ASSERT_EQ(r.outcome, Outcome::kDiverged);
  ASSERT_GE(r.failure_step, 1);
  for (size_t i = 0; i < e->checkpoints().size(); ++i) {
    const bool failed = e->checkpoints()[i] >= r.failure_step;
    EXPECT_EQ(std::isinf(r.cum_cost[i]), failed) << i;
    EXPECT_TRUE(std::isfinite(r.cum_comparator_cost[i]));
  }
}

TEST(EngineTest, TimeVaryingScheduleUsesTheTrackingOracle) {
  std::string spec = kGaussianSpec;
  spec += R"(
[system.schedule]
kind = "DRIFT"
D = [[0.1, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
)";
  std::shared_ptr<const Experiment> e = Make(spec);
  ASSERT_NE(e, nullptr);
  const Dynamics& d = e->dynamics(0);
  ASSERT_TRUE(d.time_varying());
  EXPECT_TRUE(std::isnan(d.J_star()));  // R_avg is not defined
  Mat A100(3, 3);
  A100 << 11.01, 0.01, 0, 0.01, 1.01, 0.01, 0, 0.01, 1.01;  // A + 100 D
  EXPECT_LE((d.A(100) - A100).norm(), 1e-12);
  absl::StatusOr<DareSolution> s = SolveDare(A100, e->B(), e->Q(), e->R());
  ASSERT_TRUE(s.ok());
  EXPECT_LE((d.ComparatorGain(100) - s->K).norm(), 1e-12);
}

TEST(EngineTest, NotStabilisableIsRejectedNamingTheField) {
  std::string spec = kGaussianSpec;
  // No input reaches the unstable modes of A (all near 1.01): no stabilising LQR exists.
  const std::string B = "B = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]";
  spec.replace(spec.find(B), B.size(), "B = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]");
  absl::StatusOr<v1::ExperimentSpec> parsed = ParseSpec(spec, SpecFormat::kToml);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(*parsed);
  ASSERT_FALSE(e.ok());
  EXPECT_EQ(e.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(e.status().message().find("system"), std::string::npos) << e.status();
  EXPECT_NE(e.status().message().find("stabilisable"), std::string::npos) << e.status();
}

}  // namespace
}  // namespace alicebench

namespace alicebench {
namespace {

// ---------------------------------------------------------------------------------------------
// A drifting A_t: its per-step DAREs are Prepare()'s, not Create()'s (issue 9, item 2).

// A_t = A + t D with an unstable mode that B cannot reach for t = 3..7 only: the 2x2 block
// [[0, 2.4 (1 - s)], [2.4 s, 0]], s = t / 10, has spectral radius 2.4 sqrt(s (1 - s)).
constexpr char kDriftBadMiddle[] = R"(
horizon = 11
trials = 2
[system]
A = [[0.0, 2.4, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
B = [[0.0], [0.0], [1.0]]
[system.schedule]
kind = "DRIFT"
D = [[0.0, -0.24, 0.0], [0.24, 0.0, 0.0], [0.0, 0.0, 0.0]]
[disturbance]
sigma = [1.0, 1.0, 1.0]
[cost]
eta = 1.0
beta = 1.0
[[algorithms]]
label = "o"
optimal = {}
)";

TEST(DriftTest, CreateWithoutPrepareSolvesOnlyWhatTheSpecHolds) {
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpec(kDriftBadMiddle, SpecFormat::kToml);
  ASSERT_TRUE(spec.ok()) << spec.status();
  // The ends (t = 0 and t = 10) are stabilisable: without Prepare, Create succeeds.
  absl::StatusOr<std::shared_ptr<const Experiment>> lazy = Experiment::Create(*spec, false);
  ASSERT_TRUE(lazy.ok()) << lazy.status();
  EXPECT_TRUE((*lazy)->dynamics(0).time_varying());
  const std::string expected = "system.schedule.D: A_t at t = 3: no LQR comparator: ";
  const absl::Status first = (*lazy)->Prepare();
  EXPECT_EQ(first.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(std::string(first.message()).substr(0, expected.size()), expected) << first;
  EXPECT_EQ((*lazy)->Prepare(), first);  // once, then the same answer
  // With Prepare (the engine's default), Create says the same.
  absl::StatusOr<std::shared_ptr<const Experiment>> eager = Experiment::Create(*spec);
  EXPECT_EQ(eager.status(), first);
}

TEST(DriftTest, PreparedScheduleIsThePerStepFormulaExactly) {
  // Exp. 3's drift (A_t[0,0] = 1.01 + 0.1 t), then a switch to a constant segment.
  const std::string toml = R"(
horizon = 40
trials = 1
[system]
A = [[1.01, 0.01, 0.0], [0.01, 1.01, 0.01], [0.0, 0.01, 1.01]]
B = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
[system.schedule]
kind = "PIECEWISE"
[[system.schedule.segments]]
start = 0
A = [[1.01, 0.01, 0.0], [0.01, 1.01, 0.01], [0.0, 0.01, 1.01]]
D = [[0.1, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
[[system.schedule.segments]]
start = 25
A = [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.5]]
[disturbance]
sigma = [0.1, 0.1, 0.1]
[cost]
convention = "ALICE"
eta = 10.0
beta = 1.0
[[algorithms]]
label = "o"
optimal = {}
)";
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpec(toml, SpecFormat::kToml);
  ASSERT_TRUE(spec.ok()) << spec.status();
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(*spec, false);
  ASSERT_TRUE(e.ok()) << e.status();
  ASSERT_TRUE((*e)->Prepare().ok());
  const Dynamics& d = (*e)->dynamics(0);
  Mat A0(3, 3), D = Mat::Zero(3, 3), A1 = 0.5 * Mat::Identity(3, 3);
  A0 << 1.01, 0.01, 0.0, 0.01, 1.01, 0.01, 0.0, 0.01, 1.01;
  D(0, 0) = 0.1;
  const Mat B = Mat::Identity(3, 3), Q = 10.0 * Mat::Identity(3, 3), R = Mat::Identity(3, 3);
  for (int64_t t = 0; t < 40; ++t) {
    const Mat A_t = t < 25 ? Mat(A0 + static_cast<double>(t) * D) : A1;
    EXPECT_EQ(d.A(t), A_t) << t;  // bit for bit
    absl::StatusOr<DareSolution> dare = SolveDare(A_t, B, Q, R);
    ASSERT_TRUE(dare.ok()) << t;
    EXPECT_EQ(d.ComparatorGain(t), dare->K) << t;
  }
  EXPECT_EQ(d.A_initial(), A0);
  // And the trials are those of the eagerly prepared experiment.
  absl::StatusOr<std::shared_ptr<const Experiment>> eager = Experiment::Create(*spec);
  ASSERT_TRUE(eager.ok());
  EXPECT_EQ(RunTrial(**e, 0, 0).digest, RunTrial(**eager, 0, 0).digest);
}

TEST(DriftTest, WorkAndMemoryBoundsAreCheckedBeforeAnythingIsSolved) {
  auto drift = [](int n, int64_t T) {
    v1::ExperimentSpec s;
    s.set_horizon(T);
    s.set_trials(1);
    v1::System* sys = s.mutable_system();
    for (v1::Matrix* m : {sys->mutable_a(), sys->mutable_b()}) {
      m->set_rows(n);
      m->set_cols(n);
      for (int i = 0; i < n * n; ++i) m->add_data(i % (n + 1) == 0 ? 0.5 : 0.0);
    }
    sys->mutable_schedule()->set_kind(v1::Schedule::DRIFT);
    v1::Matrix* D = sys->mutable_schedule()->mutable_d();
    D->set_rows(n);
    D->set_cols(n);
    for (int i = 0; i < n * n; ++i) D->add_data(i == 0 ? 1e-12 : 0.0);
    for (int i = 0; i < n; ++i) s.mutable_disturbance()->add_sigma(1.0);
    s.mutable_cost()->set_eta(1.0);
    s.mutable_cost()->set_beta(1.0);
    s.mutable_checkpoints()->set_dense_until(10);
    auto* a = s.add_algorithms();
    a->set_label("o");
    a->mutable_optimal();
    return s;
  };
  // n = 64 over 10^6 steps: 2.6e11 n^3 units of work.
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(drift(64, 1'000'000));
  EXPECT_EQ(e.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(e.status().message().find("system.schedule: a drifting A_t needs one DARE per step"),
            std::string::npos)
      << e.status();
  EXPECT_NE(e.status().message().find("kMaxDriftWork"), std::string::npos);
  // n = 3 over 10^7 steps: little work per step, but 1.44 GB of A_t and K*(A_t).
  e = Experiment::Create(drift(3, kMaxHorizon), false);
  EXPECT_EQ(e.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_NE(e.status().message().find("kMaxDriftBytes"), std::string::npos) << e.status();
  // Below both bounds it is accepted.
  e = Experiment::Create(drift(3, 100'000), false);
  ASSERT_TRUE(e.ok()) << e.status();
}

}  // namespace
}  // namespace alicebench
