// The Dean et al. 2018 protocol (worker/controllers/dean/dean_protocol.h) and the suite end to end: K_init, the
// prime rollout (shared / per trial, not counted, state reset or continued), validation, the
// information contracts, and dean2018 at reduced size bit-identical across thread counts.
#include "worker/controllers/dean/dean_protocol.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>
#include <string>
#include <vector>

#include "tests/worker/controllers/dean/dean_test_util.h"
#include "worker/controllers/controller.h"
#include "worker/controllers/dean/nominal.h"
#include "worker/experiment/algorithms.h"
#include "worker/experiment/prime.h"
#include "worker/model/numpy_random.h"
#include "worker/model/proto_eigen.h"
#include "worker/runner/runner.h"
#include "worker/solvers/riccati.h"

namespace alicebench {
namespace {

using dean_test::Create;
using dean_test::DeanPreset;
using dean_test::FromJson;
using dean_test::ToJson;

v1::ExperimentSpec Reduced(int64_t trials, int64_t horizon) {
  v1::ExperimentSpec s = DeanPreset();
  s.set_trials(trials);
  s.set_horizon(horizon);
  return s;
}

std::string ErrorOf(const v1::ExperimentSpec& s) {
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(s);
  EXPECT_FALSE(e.ok());
  if (e.ok()) return "";
  EXPECT_EQ(e.status().code(), absl::StatusCode::kInvalidArgument) << e.status();
  return std::string(e.status().message());
}

TEST(DeanProtocolTest, KInitIsTheirs) {
  auto e = Create(Reduced(2, 5));
  ASSERT_NE(e, nullptr);
  ASSERT_NE(e->prime(), nullptr);
  // Printed by their notebook (scipy's dlqr of (A, B, 1e-3 I, I)) to 8 decimals.
  Mat theirs(3, 3);
  theirs << -0.04373095, -0.01250864, -0.00126936, -0.01250864, -0.04500031, -0.01250864,
      -0.00126936, -0.01250864, -0.04373095;
  EXPECT_LT((e->prime()->K_init(0) - theirs).cwiseAbs().maxCoeff(), 5e-9);
  // And live from scipy, to solver precision.
  const nlohmann::json ref = dean_test::Reference(nlohmann::json::array(
      {{{"kind", "dare"}, {"A", ToJson(dean_test::DeanA())}, {"B", ToJson(Mat::Identity(3, 3))},
        {"Q", ToJson(1e-3 * Mat::Identity(3, 3))}, {"R", ToJson(Mat::Identity(3, 3))}}}));
  EXPECT_LT((e->prime()->K_init(0) - FromJson(ref[0]["K"])).norm(), 1e-10);
  EXPECT_NEAR(e->dynamics(0).J_star(), 32.8043, 5e-5);  // SPEC section 4's check value
}

TEST(DeanProtocolTest, PrimeFollowsTheDynamicsFromItsOwnStream) {
  // The PHILOX generator (the preset's is NUMPY_LEGACY, checked below and in numpy_random_test).
  v1::ExperimentSpec spec = Reduced(3, 5);
  spec.mutable_protocol()->mutable_prime()->set_generator(v1::PrimeRollout::PHILOX);
  auto e = Create(spec);
  const PrimePlan& p = *e->prime();
  EXPECT_EQ(p.length(), 100);
  EXPECT_EQ(p.excitation(), 1.0);
  EXPECT_TRUE(p.shared());
  EXPECT_FALSE(p.continues());
  PriorData d;
  p.Run(0, 0, &d);
  ASSERT_EQ(d.length(), 100);
  EXPECT_EQ(d.X.row(0).norm(), 0.0);  // from x = 0
  const Mat A = dean_test::DeanA();
  const RandomStream rs(45727, kSharedPrimeTrial, kPrimeStream);  // the preset's prime seed
  Vec g(3), h(3);
  for (int s = 0; s < 100; ++s) {
    rs.Normals(s, &g, kPrimeExcitationSlot);
    rs.Normals(s, &h, kPrimeNoiseSlot);
    const Vec x = d.X.row(s).transpose(), u = d.U.row(s).transpose();
    EXPECT_LT((u - p.K_init(0) * x - g).norm(), 1e-13) << s;                // excitation 1
    EXPECT_LT((d.X_next.row(s).transpose() - A * x - u - h).norm(), 1e-12) << s;  // sigma = 1
    if (s > 0) {
      EXPECT_EQ(d.X.row(s), d.X_next.row(s - 1));
    }
  }
  EXPECT_EQ(d.design_step, 100u);
}

// The preset's prime: their notebook's draws, numpy's RandomState(45727), g_s then h_s per step.
TEST(DeanProtocolTest, PresetPrimeIsNumpysRandomState45727) {
  auto e = Create(Reduced(3, 5));
  const PrimePlan& p = *e->prime();
  PriorData d;
  p.Run(0, 0, &d);
  ASSERT_EQ(d.length(), 100);
  const Mat A = dean_test::DeanA();
  NumpyRandomState numpy(45727);
  Vec g(3), h(3);
  for (int s = 0; s < 100; ++s) {
    for (int j = 0; j < 3; ++j) g(j) = numpy.StandardNormal();
    for (int i = 0; i < 3; ++i) h(i) = numpy.StandardNormal();
    const Vec x = d.X.row(s).transpose(), u = d.U.row(s).transpose();
    EXPECT_LT((u - p.K_init(0) * x - g).norm(), 1e-13) << s;
    EXPECT_LT((d.X_next.row(s).transpose() - A * x - u - h).norm(), 1e-12) << s;
  }
}

TEST(DeanProtocolTest, SharedPrimeIsTheSameForEveryTrialPerTrialIsNot) {
  v1::ExperimentSpec s = Reduced(3, 5);
  auto shared = Create(s);
  PriorData a, b;
  shared->prime()->Run(0, 0, &a);
  shared->prime()->Run(0, 2, &b);
  EXPECT_EQ(a.X_next, b.X_next);
  // A prime per trial comes from the prime streams (numpy's generator replays one shared prime).
  s.mutable_protocol()->mutable_prime()->set_generator(v1::PrimeRollout::PHILOX);
  s.mutable_protocol()->mutable_prime()->set_seeding(v1::PrimeRollout::PER_TRIAL);
  auto per_trial = Create(s);
  per_trial->prime()->Run(0, 0, &a);
  per_trial->prime()->Run(0, 2, &b);
  EXPECT_NE(a.X_next, b.X_next);
  // A shared prime gives every trial the same first design (their notebook's variance
  // reduction), even for ts, whose draw after the prime uses the prime's stream.
  for (const char* label : {"nominal", "ts"}) {
    for (auto* exp : {shared.get(), per_trial.get()}) {
      const int alg = exp->FindAlgorithm(label);
      std::unique_ptr<Controller> c0 = exp->algorithms()[alg].make_controller();
      std::unique_ptr<Controller> c2 = exp->algorithms()[alg].make_controller();
      exp->prime()->Run(0, 0, &a);
      exp->prime()->Run(0, 2, &b);
      c0->Reset(RandomStream(exp->seed(), 0, exp->algorithms()[alg].stream_id));
      c2->Reset(RandomStream(exp->seed(), 2, exp->algorithms()[alg].stream_id));
      c0->Prime(a);
      c2->Prime(b);
      const Mat& K0 = static_cast<DeanAdaptiveController&>(*c0).K();
      const Mat& K2 = static_cast<DeanAdaptiveController&>(*c2).K();
      if (exp == shared.get()) {
        EXPECT_EQ(K0, K2) << label;
      } else {
        EXPECT_NE(K0, K2) << label;
      }
    }
  }
}

TEST(DeanProtocolTest, ExplicitDrawsReplayAGivenPrime) {
  v1::ExperimentSpec s = Reduced(2, 5);
  v1::PrimeRollout* pr = s.mutable_protocol()->mutable_prime();
  pr->set_generator(v1::PrimeRollout::PHILOX);  // explicit draws replace the generator's
  pr->set_length(4);
  pr->set_excitation(0.5);
  Mat g(4, 3), h(4, 3);
  g << 1, 2, 3, -1, 0, 1, 0.5, 0.25, -2, 0, 0, 0;
  h << 0.1, -0.2, 0.3, 1, 1, 1, -1, 0, 2, 3, 2, 1;
  *pr->mutable_excitation_draws() = ToProto(g);
  *pr->mutable_noise_draws() = ToProto(h);
  auto e = Create(s);
  PriorData d;
  e->prime()->Run(0, 1, &d);
  const Mat A = dean_test::DeanA(), K = e->prime()->K_init(0);
  Vec x = Vec::Zero(3);
  for (int k = 0; k < 4; ++k) {
    const Vec u = K * x + 0.5 * g.row(k).transpose();
    const Vec xn = A * x + u + h.row(k).transpose();  // B = I, sigma = 1
    EXPECT_LT((d.U.row(k).transpose() - u).norm(), 1e-14) << k;
    EXPECT_LT((d.X_next.row(k).transpose() - xn).norm(), 1e-14) << k;
    x = xn;
  }
  pr->set_seeding(v1::PrimeRollout::PER_TRIAL);
  EXPECT_NE(ErrorOf(s).find("protocol.prime.excitation_draws"), std::string::npos) << ErrorOf(s);
  pr->set_seeding(v1::PrimeRollout::SHARED);
  pr->set_length(5);  // 4 rows of draws for 5 steps
  EXPECT_NE(ErrorOf(s).find("protocol.prime.excitation_draws"), std::string::npos) << ErrorOf(s);
  pr->set_length(4);
  pr->clear_noise_draws();
  EXPECT_NE(ErrorOf(s).find("go together"), std::string::npos) << ErrorOf(s);
}

TEST(DeanProtocolTest, PrimeIsNotCountedAndTheStateIsReset) {
  // optimal ignores the prime's data: with or without the protocol its results are identical,
  // so the prime neither costs anything nor disturbs the environment's noise.
  v1::ExperimentSpec with = Reduced(4, 30);
  v1::ExperimentSpec without = with;
  without.clear_protocol();
  without.clear_algorithms();
  *without.add_algorithms() = with.algorithms(0);
  ASSERT_EQ(with.algorithms(0).label(), "optimal");
  auto e1 = Create(with), e2 = Create(without);
  for (int64_t trial = 0; trial < 4; ++trial) {
    std::vector<StepRecord> r1, r2;
    const TrialResult a = RunTrial(*e1, 0, trial, &r1);
    const TrialResult b = RunTrial(*e2, 0, trial, &r2);
    EXPECT_EQ(a.digest, b.digest);
    EXPECT_EQ(r1.front().x, std::vector<double>(3, 0.0));  // x_0 = 0 after the prime (RESET)
  }
  // A Dean baseline's trial also starts at x_0 and pays from t = 0 only.
  std::vector<StepRecord> rec;
  const int nominal = e1->FindAlgorithm("nominal");
  const TrialResult r = RunTrial(*e1, nominal, 1, &rec);
  EXPECT_EQ(rec.front().x, std::vector<double>(3, 0.0));
  double cost = 0.0;
  for (const StepRecord& s : rec) cost += s.cost;
  EXPECT_NEAR(r.cum_cost.back(), cost, 1e-9 * cost);
}

TEST(DeanProtocolTest, ContinueStartsFromThePrimesLastState) {
  v1::ExperimentSpec s = Reduced(2, 10);
  s.mutable_protocol()->mutable_prime()->set_after(v1::PrimeRollout::CONTINUE);
  auto e = Create(s);
  PriorData d;
  e->prime()->Run(0, 1, &d);
  for (int alg = 0; alg < static_cast<int>(e->algorithms().size()); ++alg) {
    std::vector<StepRecord> rec;
    RunTrial(*e, alg, 1, &rec);
    for (int i = 0; i < 3; ++i) EXPECT_EQ(rec.front().x[i], d.X_next(99, i)) << alg;
  }
}

TEST(DeanProtocolTest, ValidationNamesTheField) {
  v1::ExperimentSpec s = Reduced(2, 5);
  s.mutable_protocol()->mutable_q_init()->set_rows(2);
  EXPECT_NE(ErrorOf(s).find("protocol.Q_init"), std::string::npos) << ErrorOf(s);

  s = Reduced(2, 5);
  *s.mutable_protocol()->mutable_k_init() = ToProto(Mat::Zero(3, 3));
  EXPECT_NE(ErrorOf(s).find("protocol.K_init"), std::string::npos) << ErrorOf(s);  // and Q_init
  s.mutable_protocol()->clear_q_init();
  s.mutable_protocol()->clear_r_init();
  // K = 0 leaves A (spectral radius 1.024) unstable.
  EXPECT_NE(ErrorOf(s).find("does not stabilise"), std::string::npos) << ErrorOf(s);
  *s.mutable_protocol()->mutable_k_init() = ToProto(-0.5 * Mat::Identity(3, 3));
  EXPECT_TRUE(Experiment::Create(s).ok());

  s = Reduced(2, 5);
  s.mutable_protocol()->mutable_prime()->set_length(-1);
  EXPECT_NE(ErrorOf(s).find("protocol.prime.length"), std::string::npos) << ErrorOf(s);
  s = Reduced(2, 5);
  s.mutable_protocol()->mutable_prime()->set_excitation(std::nan(""));
  EXPECT_NE(ErrorOf(s).find("protocol.prime.excitation"), std::string::npos) << ErrorOf(s);
  s = Reduced(2, 5);
  s.mutable_protocol()->set_allocated_r_init(new v1::Matrix(ToProto(-Mat::Identity(3, 3))));
  EXPECT_NE(ErrorOf(s).find("protocol.R_init"), std::string::npos) << ErrorOf(s);
  s = Reduced(2, 5);
  Mat Q = 1e-3 * Mat::Identity(3, 3);
  Q(0, 1) = 1.0;  // not symmetric
  *s.mutable_protocol()->mutable_q_init() = ToProto(Q);
  EXPECT_NE(ErrorOf(s).find("protocol.Q_init"), std::string::npos) << ErrorOf(s);
}

TEST(DeanProtocolTest, BaselinesNeedThePrimeAndCheckTheirParameters) {
  v1::ExperimentSpec s = Reduced(2, 5);
  s.clear_protocol();
  EXPECT_NE(ErrorOf(s).find("algorithms[1].nominal"), std::string::npos) << ErrorOf(s);
  s = Reduced(2, 5);
  s.mutable_protocol()->mutable_prime()->set_length(0);  // no prime: same
  EXPECT_NE(ErrorOf(s).find("prime"), std::string::npos) << ErrorOf(s);

  s = Reduced(2, 5);
  s.mutable_algorithms(1)->mutable_nominal()->set_reg(-1.0);
  EXPECT_NE(ErrorOf(s).find("algorithms[1].nominal.reg"), std::string::npos) << ErrorOf(s);
  s = Reduced(2, 5);
  s.mutable_algorithms(2)->mutable_ofu()->mutable_error_bound()->set_multiplier(0.0);
  EXPECT_NE(ErrorOf(s).find("algorithms[2].ofu.error_bound.multiplier"), std::string::npos)
      << ErrorOf(s);
  s = Reduced(2, 5);
  s.mutable_algorithms(3)->mutable_ts()->set_tau(3);
  EXPECT_NE(ErrorOf(s).find("algorithms[3].ts.tau"), std::string::npos) << ErrorOf(s);

  // The oracle error needs a constant A; BOOTSTRAP does not.
  s = Reduced(2, 20);
  v1::System* sys = s.mutable_algorithms(2)->mutable_system();
  sys->mutable_schedule()->set_kind(v1::Schedule::SWITCH);
  sys->mutable_schedule()->set_switch_time(10);
  *sys->mutable_schedule()->mutable_a_switch() = ToProto(0.5 * Mat::Identity(3, 3));
  *sys->mutable_a() = s.system().a();
  EXPECT_NE(ErrorOf(s).find("algorithms[2].ofu.error_bound"), std::string::npos) << ErrorOf(s);
  s.mutable_algorithms(2)->mutable_ofu()->mutable_error_bound()->set_mode(
      v1::ErrorBoundParams::BOOTSTRAP);
  EXPECT_TRUE(Experiment::Create(s).ok());
}

TEST(DeanProtocolTest, InformationContracts) {
  const v1::ExperimentSpec s = DeanPreset();
  for (const v1::AlgorithmSpec& a : s.algorithms()) {
    const v1::InformationContract c = ContractFor(a);
    if (a.label() == "optimal") {
      EXPECT_TRUE(c.knows_a());
      continue;
    }
    // Dean's methods estimate A and B, know the cost, and get the prime made with K_init.
    EXPECT_FALSE(c.knows_a()) << a.label();
    EXPECT_FALSE(c.knows_b()) << a.label();
    EXPECT_FALSE(c.knows_noise_scale()) << a.label();
    EXPECT_TRUE(c.knows_cost()) << a.label();
    EXPECT_TRUE(c.knows_k_init()) << a.label();
    // Every learner but nominal sizes its confidence set (ofu, ts) or its robustness margin
    // (sls_fir, sls_cl) by the true error in the preset, as their code does: oracle-informed.
    EXPECT_EQ(c.knows_true_error(), a.label() != "nominal") << a.label();
  }
  v1::AlgorithmSpec honest = s.algorithms(2);
  honest.mutable_ofu()->mutable_error_bound()->set_mode(v1::ErrorBoundParams::BOOTSTRAP);
  EXPECT_FALSE(ContractFor(honest).knows_true_error());
  honest = s.algorithms(3);
  honest.mutable_ts()->mutable_error_bound()->set_mode(v1::ErrorBoundParams::BOOTSTRAP);
  EXPECT_FALSE(ContractFor(honest).knows_true_error());
  // The contract travels with the experiment's algorithm slots (and so with every result).
  auto e = Create(Reduced(2, 5));
  EXPECT_TRUE(e->algorithms()[e->FindAlgorithm("ofu")].contract.knows_true_error());
}

// The suite at reduced size, with the honest variants and the doubling schedule too: every
// trial bit-identical for 1 and 2 threads and any block size, and equal to RunTrial alone.
TEST(DeanSuiteTest, DeterministicAcrossThreadsAndBlocks) {
  v1::ExperimentSpec s = Reduced(6, 60);
  v1::AlgorithmSpec a = s.algorithms(1);
  a.set_label("nominal_doubling");
  a.mutable_nominal()->set_epoch_schedule(v1::NominalParams::EXPONENTIAL);
  *s.add_algorithms() = a;
  a = s.algorithms(2);
  a.set_label("ofu_bootstrap");
  a.mutable_ofu()->mutable_error_bound()->set_mode(v1::ErrorBoundParams::BOOTSTRAP);
  a.mutable_ofu()->mutable_error_bound()->clear_multiplier();
  *s.add_algorithms() = a;
  a = s.algorithms(3);
  a.set_label("ts_bootstrap");
  a.mutable_ts()->mutable_error_bound()->set_mode(v1::ErrorBoundParams::BOOTSTRAP);
  *s.add_algorithms() = a;
  auto e = Create(s);
  ASSERT_NE(e, nullptr);
  RunOptions one, two;
  one.threads = 1;
  one.block_size = 16;
  two.threads = 2;
  two.block_size = 1;
  const std::vector<TrialResult> r1 = RunExperiment(*e, one), r2 = RunExperiment(*e, two);
  ASSERT_EQ(r1.size(), r2.size());
  ASSERT_EQ(r1.size(), e->algorithms().size() * 6);
  std::set<uint64_t> distinct;
  for (size_t i = 0; i < r1.size(); ++i) {
    EXPECT_EQ(r1[i].digest, r2[i].digest) << i;
    EXPECT_EQ(r1[i].outcome, Outcome::kOk) << e->algorithms()[r1[i].algorithm].label;
    EXPECT_EQ(RunTrial(*e, r1[i].algorithm, r1[i].trial).digest, r1[i].digest) << i;
    distinct.insert(r1[i].digest);
  }
  EXPECT_EQ(distinct.size(), r1.size());  // no two trials alike: the streams are live
  // Every learner redesigned at least once in 60 steps.
  for (const TrialResult& r : r1)
    if (e->algorithms()[r.algorithm].label != "optimal") {
      EXPECT_GE(r.counters.back().epochs, 1);
    }
}

}  // namespace
}  // namespace alicebench
