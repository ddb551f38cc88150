// ValidateSpec: every rule of docs/spec-format.md ("Validation"), each broken on its own in an
// otherwise valid spec (tests/data/specs/base.toml: n = 3, m = 2), asserting the status code and
// the field path the message starts with; plus valid variants near each rule's boundary, so that
// an over-strict rule fails too.
#include "worker/model/validate.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "worker/model/spec_io.h"

namespace alicebench {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

v1::ExperimentSpec Base() {
  static const v1::ExperimentSpec* const base = [] {
    auto spec = ParseSpecFile(ALICEBENCH_SOURCE_DIR "/tests/data/specs/base.toml");
    if (!spec.ok()) {
      ADD_FAILURE() << spec.status();
      return new v1::ExperimentSpec();
    }
    return new v1::ExperimentSpec(*std::move(spec));
  }();
  return *base;
}

v1::Matrix M(uint32_t rows, uint32_t cols, std::vector<double> data) {
  v1::Matrix m;
  m.set_rows(rows);
  m.set_cols(cols);
  for (double d : data) m.add_data(d);
  return m;
}

v1::Matrix Diag(std::vector<double> d) {
  const uint32_t n = static_cast<uint32_t>(d.size());
  v1::Matrix m;
  m.set_rows(n);
  m.set_cols(n);
  for (uint32_t i = 0; i < n; ++i)
    for (uint32_t j = 0; j < n; ++j) m.add_data(i == j ? d[i] : 0.0);
  return m;
}

v1::Matrix DeanA() { return M(3, 3, {1.01, 0.01, 0, 0.01, 1.01, 0.01, 0, 0.01, 1.01}); }

using Mutation = std::function<void(v1::ExperimentSpec*)>;

struct Case {
  std::string name;
  Mutation mutate;
  absl::StatusCode code;
  std::string path;  // the message must start with "<path>: "
};

std::ostream& operator<<(std::ostream& os, const Case& c) { return os << c.name; }

class RuleTest : public ::testing::TestWithParam<Case> {};

TEST(ValidateBaseTest, BaseIsValid) {
  const v1::ExperimentSpec base = Base();
  ASSERT_EQ(base.system().a().rows(), 3u);
  ASSERT_EQ(base.system().b().cols(), 2u);
  EXPECT_TRUE(ValidateSpec(base).ok()) << ValidateSpec(base);
}

TEST_P(RuleTest, ReportsCodeAndPath) {
  const Case& c = GetParam();
  v1::ExperimentSpec spec = Base();
  c.mutate(&spec);
  const absl::Status s = ValidateSpec(spec);
  EXPECT_EQ(s.code(), c.code) << s;
  EXPECT_THAT(std::string(s.message()), StartsWith(c.path + ": ")) << s;
}

using absl::StatusCode;
constexpr StatusCode kIA = StatusCode::kInvalidArgument;
constexpr StatusCode kRE = StatusCode::kResourceExhausted;

v1::AlgorithmSpec* Alg(v1::ExperimentSpec* s, int i) { return s->mutable_algorithms(i); }
v1::AliceParams* Alice(v1::ExperimentSpec* s) { return s->mutable_algorithms(0)->mutable_alice(); }
v1::Schedule* Sched(v1::ExperimentSpec* s) { return s->mutable_system()->mutable_schedule(); }
void Piecewise(v1::ExperimentSpec* s) {
  v1::Schedule* sc = Sched(s);
  sc->set_kind(v1::Schedule::PIECEWISE);
  v1::Segment* a = sc->add_segments();
  a->set_start(0);
  *a->mutable_a() = DeanA();
  v1::Segment* b = sc->add_segments();
  b->set_start(20);
  *b->mutable_a() = Diag({1, 1, 1});
}

const std::vector<Case>& Cases() {
  static const auto* cases = new std::vector<Case>{
      // Horizon, trials, caps.
      {"HorizonZero", [](auto* s) { s->set_horizon(0); }, kIA, "horizon"},
      // The checkpoint grid is bounded before it is built (kMaxCheckpoints), whatever T is.
      {"LogPointsHuge",
       [](auto* s) {
         s->mutable_checkpoints()->set_dense_until(1);
         s->mutable_checkpoints()->set_log_points(std::numeric_limits<int64_t>::max());
       },
       kRE, "checkpoints.log_points"},
      {"LogPointsJustOverCap",
       [](auto* s) { s->mutable_checkpoints()->set_log_points(kMaxCheckpoints + 1); }, kRE,
       "checkpoints.log_points"},
      {"DenseGridOverCap",
       [](auto* s) {
         s->set_horizon(kMaxCheckpoints + 1);
         s->set_trials(1);
         s->mutable_checkpoints()->set_dense_until(kMaxCheckpoints + 1);
       },
       kRE, "checkpoints.dense_until"},
      {"DensePlusLogOverCap",
       [](auto* s) {
         s->set_horizon(10 * kMaxCheckpoints);
         s->set_trials(1);
         s->mutable_checkpoints()->set_dense_until(kMaxCheckpoints / 2);
         s->mutable_checkpoints()->set_log_points(kMaxCheckpoints / 2 + 1);
       },
       kRE, "checkpoints.log_points"},
      {"StepsListOverCap",
       [](auto* s) {
         s->set_horizon(kMaxCheckpoints + 1);
         s->set_trials(1);
         for (int64_t k = 1; k <= kMaxCheckpoints + 1; ++k) s->mutable_checkpoints()->add_steps(k);
       },
       kRE, "checkpoints.steps"},
      {"HorizonCap", [](auto* s) { s->set_horizon(kMaxHorizon + 1); }, kRE, "horizon"},
      {"TrialsZero", [](auto* s) { s->set_trials(0); }, kIA, "trials"},
      {"TrialsCap", [](auto* s) { s->set_trials(kMaxTrials + 1); }, kRE, "trials"},
      {"TrialStepsCap",
       [](auto* s) {
         s->set_trials(kMaxTrials);
         s->set_horizon(kMaxTrialSteps / kMaxTrials / 2 + 1);  // 2 algorithms: just over
       },
       kRE, "trials"},
      {"NoAlgorithms", [](auto* s) { s->clear_algorithms(); }, kIA, "algorithms"},
      {"TooManyAlgorithms",
       [](auto* s) {
         for (int i = 0; s->algorithms_size() <= kMaxAlgorithms; ++i) {
           v1::AlgorithmSpec* a = s->add_algorithms();
           a->set_label("extra" + std::to_string(i));
           a->mutable_optimal();
         }
       },
       kRE, "algorithms"},
      // system.A
      {"AMissing", [](auto* s) { s->mutable_system()->clear_a(); }, kIA, "system.A"},
      {"ADataSize", [](auto* s) { s->mutable_system()->mutable_a()->mutable_data()->RemoveLast(); },
       kIA, "system.A"},
      {"ANotSquare", [](auto* s) { *s->mutable_system()->mutable_a() = M(3, 2, {1, 0, 0, 1, 0, 0}); },
       kIA, "system.A"},
      {"AEmpty", [](auto* s) { *s->mutable_system()->mutable_a() = M(0, 0, {}); }, kIA, "system.A"},
      {"ATooLarge",
       [](auto* s) {
         *s->mutable_system()->mutable_a() = Diag(std::vector<double>(kMaxDimension + 1, 1.0));
       },
       kRE, "system.A"},
      {"ANotFinite", [](auto* s) { s->mutable_system()->mutable_a()->set_data(4, kNaN); }, kIA,
       "system.A"},
      // system.B
      {"BMissing", [](auto* s) { s->mutable_system()->clear_b(); }, kIA, "system.B"},
      {"BWrongRows", [](auto* s) { *s->mutable_system()->mutable_b() = M(2, 2, {1, 0, 0, 1}); },
       kIA, "system.B"},
      {"BNoColumns", [](auto* s) { *s->mutable_system()->mutable_b() = M(3, 0, {}); }, kIA,
       "system.B"},
      {"BTooWide",
       [](auto* s) {
         *s->mutable_system()->mutable_b() =
             M(3, kMaxDimension + 1, std::vector<double>(3 * (kMaxDimension + 1), 0.0));
       },
       kRE, "system.B"},
      {"BDataSize", [](auto* s) { s->mutable_system()->mutable_b()->add_data(1); }, kIA,
       "system.B"},
      {"BNotFinite", [](auto* s) { s->mutable_system()->mutable_b()->set_data(0, kInf); }, kIA,
       "system.B"},
      // system.schedule
      {"ScheduleKindUnknown", [](auto* s) { Sched(s)->set_kind(static_cast<v1::Schedule::Kind>(9)); },
       kIA, "system.schedule.kind"},
      {"ConstantWithSwitchTime", [](auto* s) { Sched(s)->set_switch_time(5); }, kIA,
       "system.schedule.switch_time"},
      {"ConstantWithASwitch", [](auto* s) { *Sched(s)->mutable_a_switch() = DeanA(); }, kIA,
       "system.schedule.A_switch"},
      {"ConstantWithD", [](auto* s) { *Sched(s)->mutable_d() = Diag({1, 0, 0}); }, kIA,
       "system.schedule.D"},
      {"ConstantWithSegments", [](auto* s) { Sched(s)->add_segments(); }, kIA,
       "system.schedule.segments"},
      {"SwitchWithoutASwitch",
       [](auto* s) {
         Sched(s)->set_kind(v1::Schedule::SWITCH);
         Sched(s)->set_switch_time(10);
       },
       kIA, "system.schedule.A_switch"},
      {"SwitchASwitchShape",
       [](auto* s) {
         Sched(s)->set_kind(v1::Schedule::SWITCH);
         *Sched(s)->mutable_a_switch() = Diag({1, 1});
       },
       kIA, "system.schedule.A_switch"},
      {"SwitchTimeNegative",
       [](auto* s) {
         Sched(s)->set_kind(v1::Schedule::SWITCH);
         Sched(s)->set_switch_time(-1);
         *Sched(s)->mutable_a_switch() = DeanA();
       },
       kIA, "system.schedule.switch_time"},
      {"SwitchTimeAfterHorizon",
       [](auto* s) {
         Sched(s)->set_kind(v1::Schedule::SWITCH);
         Sched(s)->set_switch_time(s->horizon() + 1);
         *Sched(s)->mutable_a_switch() = DeanA();
       },
       kIA, "system.schedule.switch_time"},
      {"SwitchWithD",
       [](auto* s) {
         Sched(s)->set_kind(v1::Schedule::SWITCH);
         *Sched(s)->mutable_a_switch() = DeanA();
         *Sched(s)->mutable_d() = Diag({1, 0, 0});
       },
       kIA, "system.schedule.D"},
      {"DriftWithoutD", [](auto* s) { Sched(s)->set_kind(v1::Schedule::DRIFT); }, kIA,
       "system.schedule.D"},
      {"DriftDShape",
       [](auto* s) {
         Sched(s)->set_kind(v1::Schedule::DRIFT);
         *Sched(s)->mutable_d() = M(3, 2, {0, 0, 0, 0, 0, 0});
       },
       kIA, "system.schedule.D"},
      {"DriftDNotFinite",
       [](auto* s) {
         Sched(s)->set_kind(v1::Schedule::DRIFT);
         *Sched(s)->mutable_d() = Diag({kNaN, 0, 0});
       },
       kIA, "system.schedule.D"},
      {"DriftWithASwitch",
       [](auto* s) {
         Sched(s)->set_kind(v1::Schedule::DRIFT);
         *Sched(s)->mutable_d() = Diag({0.1, 0, 0});
         *Sched(s)->mutable_a_switch() = DeanA();
       },
       kIA, "system.schedule.A_switch"},
      {"PiecewiseWithoutSegments", [](auto* s) { Sched(s)->set_kind(v1::Schedule::PIECEWISE); },
       kIA, "system.schedule.segments"},
      {"PiecewiseFirstStartNotZero",
       [](auto* s) {
         Piecewise(s);
         Sched(s)->mutable_segments(0)->set_start(1);
         Sched(s)->mutable_segments(1)->set_start(20);
       },
       kIA, "system.schedule.segments[0].start"},
      {"PiecewiseStartsNotIncreasing",
       [](auto* s) {
         Piecewise(s);
         Sched(s)->mutable_segments(1)->set_start(0);
       },
       kIA, "system.schedule.segments[1].start"},
      {"PiecewiseStartAtHorizon",
       [](auto* s) {
         Piecewise(s);
         Sched(s)->mutable_segments(1)->set_start(s->horizon());
       },
       kIA, "system.schedule.segments[1].start"},
      {"PiecewiseSegmentAMissing",
       [](auto* s) {
         Piecewise(s);
         Sched(s)->mutable_segments(1)->clear_a();
       },
       kIA, "system.schedule.segments[1].A"},
      {"PiecewiseSegmentAShape",
       [](auto* s) {
         Piecewise(s);
         *Sched(s)->mutable_segments(1)->mutable_a() = Diag({1, 1});
       },
       kIA, "system.schedule.segments[1].A"},
      {"PiecewiseSegmentDShape",
       [](auto* s) {
         Piecewise(s);
         *Sched(s)->mutable_segments(0)->mutable_d() = Diag({1, 1});
       },
       kIA, "system.schedule.segments[0].D"},
      {"PiecewiseADiffersFromFirstSegment",
       [](auto* s) {
         Piecewise(s);
         s->mutable_system()->mutable_a()->set_data(0, 1.02);
       },
       kIA, "system.A"},
      {"PiecewiseNoAAnywhere",
       [](auto* s) {
         Piecewise(s);
         s->mutable_system()->clear_a();
         Sched(s)->mutable_segments(0)->clear_a();
       },
       kIA, "system.schedule.segments[0].A"},
      {"PiecewiseWithSwitchTime",
       [](auto* s) {
         Piecewise(s);
         Sched(s)->set_switch_time(3);
       },
       kIA, "system.schedule.switch_time"},
      // algorithms[i].system
      {"OwnSystemAWrongN",
       [](auto* s) { *Alg(s, 1)->mutable_system()->mutable_a() = Diag({1, 1}); }, kIA,
       "algorithms[1].system.A"},
      {"OwnSystemAMissing",
       [](auto* s) { Alg(s, 1)->mutable_system()->mutable_schedule()->set_kind(v1::Schedule::CONSTANT); },
       kIA, "algorithms[1].system.A"},
      {"OwnSystemBDiffers",
       [](auto* s) {
         v1::System* own = Alg(s, 1)->mutable_system();
         *own->mutable_a() = DeanA();
         *own->mutable_b() = s->system().b();
         own->mutable_b()->set_data(0, 2.0);
       },
       kIA, "algorithms[1].system.B"},
      {"OwnSystemScheduleRules",
       [](auto* s) {
         v1::System* own = Alg(s, 1)->mutable_system();
         *own->mutable_a() = DeanA();
         own->mutable_schedule()->set_kind(v1::Schedule::SWITCH);
       },
       kIA, "algorithms[1].system.schedule.A_switch"},
      {"OwnSystemPiecewiseSegmentShape",
       [](auto* s) {
         v1::Schedule* sc = Alg(s, 1)->mutable_system()->mutable_schedule();
         sc->set_kind(v1::Schedule::PIECEWISE);
         v1::Segment* seg = sc->add_segments();
         *seg->mutable_a() = Diag({1, 1});
       },
       kIA, "algorithms[1].system.schedule.segments[0].A"},
      // x0
      {"X0KindUnknown", [](auto* s) { s->mutable_x0()->set_kind(static_cast<v1::InitialState::Kind>(7)); },
       kIA, "x0.kind"},
      {"X0ValueLength", [](auto* s) { s->mutable_x0()->mutable_value()->RemoveLast(); }, kIA,
       "x0.value"},
      {"X0ValueNotFinite", [](auto* s) { s->mutable_x0()->set_value(1, kInf); }, kIA, "x0.value[1]"},
      {"FixedWithMean", [](auto* s) { s->mutable_x0()->add_mean(1); }, kIA, "x0.mean"},
      {"FixedWithCov", [](auto* s) { *s->mutable_x0()->mutable_cov() = Diag({1, 1, 1}); }, kIA,
       "x0.cov"},
      {"GaussianMeanLength",
       [](auto* s) {
         v1::InitialState* x0 = s->mutable_x0();
         x0->Clear();
         x0->set_kind(v1::InitialState::GAUSSIAN);
         x0->add_mean(0);
         x0->add_mean(0);
         *x0->mutable_cov() = Diag({1, 1, 1});
       },
       kIA, "x0.mean"},
      {"GaussianCovMissing",
       [](auto* s) {
         v1::InitialState* x0 = s->mutable_x0();
         x0->Clear();
         x0->set_kind(v1::InitialState::GAUSSIAN);
         for (int i = 0; i < 3; ++i) x0->add_mean(0);
       },
       kIA, "x0.cov"},
      {"GaussianCovShape",
       [](auto* s) {
         v1::InitialState* x0 = s->mutable_x0();
         x0->Clear();
         x0->set_kind(v1::InitialState::GAUSSIAN);
         for (int i = 0; i < 3; ++i) x0->add_mean(0);
         *x0->mutable_cov() = Diag({1, 1});
       },
       kIA, "x0.cov"},
      {"GaussianCovAsymmetric",
       [](auto* s) {
         v1::InitialState* x0 = s->mutable_x0();
         x0->Clear();
         x0->set_kind(v1::InitialState::GAUSSIAN);
         for (int i = 0; i < 3; ++i) x0->add_mean(0);
         *x0->mutable_cov() = M(3, 3, {1, 0.5, 0, 0.4, 1, 0, 0, 0, 1});
       },
       kIA, "x0.cov"},
      {"GaussianCovIndefinite",
       [](auto* s) {
         v1::InitialState* x0 = s->mutable_x0();
         x0->Clear();
         x0->set_kind(v1::InitialState::GAUSSIAN);
         for (int i = 0; i < 3; ++i) x0->add_mean(0);
         *x0->mutable_cov() = M(3, 3, {1, 2, 0, 2, 1, 0, 0, 0, 1});  // eigenvalues 3, 1, -1
       },
       kIA, "x0.cov"},
      {"GaussianCovSlightlyNegativeBeyondTolerance",
       [](auto* s) {
         v1::InitialState* x0 = s->mutable_x0();
         x0->Clear();
         x0->set_kind(v1::InitialState::GAUSSIAN);
         for (int i = 0; i < 3; ++i) x0->add_mean(0);
         *x0->mutable_cov() = Diag({1, 1, -1e-6});
       },
       kIA, "x0.cov"},
      {"GaussianWithValue",
       [](auto* s) {
         v1::InitialState* x0 = s->mutable_x0();
         x0->set_kind(v1::InitialState::GAUSSIAN);
         for (int i = 0; i < 3; ++i) x0->add_mean(0);
         *x0->mutable_cov() = Diag({1, 1, 1});
       },
       kIA, "x0.value"},
      // disturbance
      {"DisturbanceKindUnknown",
       [](auto* s) { s->mutable_disturbance()->set_kind(static_cast<v1::Disturbance::Kind>(11)); },
       kIA, "disturbance.kind"},
      {"SigmaMissing", [](auto* s) { s->mutable_disturbance()->clear_sigma(); }, kIA,
       "disturbance.sigma"},
      {"SigmaLength", [](auto* s) { s->mutable_disturbance()->add_sigma(1); }, kIA,
       "disturbance.sigma"},
      {"SigmaNegative", [](auto* s) { s->mutable_disturbance()->set_sigma(1, -0.1); }, kIA,
       "disturbance.sigma[1]"},
      {"SigmaNotFinite", [](auto* s) { s->mutable_disturbance()->set_sigma(2, kNaN); }, kIA,
       "disturbance.sigma[2]"},
      {"ZeroSigmaNegative",
       [](auto* s) {
         s->mutable_disturbance()->set_kind(v1::Disturbance::ZERO);
         s->mutable_disturbance()->set_sigma(0, -1);
       },
       kIA, "disturbance.sigma[0]"},
      {"StudentDofTwo",
       [](auto* s) {
         s->mutable_disturbance()->set_kind(v1::Disturbance::STUDENT_T);
         s->mutable_disturbance()->set_dof(2.0);
       },
       kIA, "disturbance.dof"},
      {"StudentDofInfinite",
       [](auto* s) {
         s->mutable_disturbance()->set_kind(v1::Disturbance::STUDENT_T);
         s->mutable_disturbance()->set_dof(kInf);
       },
       kIA, "disturbance.dof"},
      {"GaussianWithDof", [](auto* s) { s->mutable_disturbance()->set_dof(5); }, kIA,
       "disturbance.dof"},
      {"ExplicitCsvUnresolved",
       [](auto* s) {
         s->mutable_disturbance()->set_kind(v1::Disturbance::EXPLICIT);
         s->mutable_disturbance()->set_csv_path("w.csv");
       },
       kIA, "disturbance.csv_path"},
      {"ExplicitSequenceMissing",
       [](auto* s) { s->mutable_disturbance()->set_kind(v1::Disturbance::EXPLICIT); }, kIA,
       "disturbance.sequence"},
      {"ExplicitSequenceColumns",
       [](auto* s) {
         s->mutable_disturbance()->set_kind(v1::Disturbance::EXPLICIT);
         *s->mutable_disturbance()->mutable_sequence() =
             M(50, 2, std::vector<double>(100, 0.0));
       },
       kIA, "disturbance.sequence"},
      {"ExplicitSequenceTooShort",
       [](auto* s) {
         s->mutable_disturbance()->set_kind(v1::Disturbance::EXPLICIT);
         *s->mutable_disturbance()->mutable_sequence() =
             M(49, 3, std::vector<double>(147, 0.0));
       },
       kIA, "disturbance.sequence"},
      {"ExplicitSequenceNotFinite",
       [](auto* s) {
         s->mutable_disturbance()->set_kind(v1::Disturbance::EXPLICIT);
         std::vector<double> w(150, 0.0);
         w[77] = kNaN;
         *s->mutable_disturbance()->mutable_sequence() = M(50, 3, w);
       },
       kIA, "disturbance.sequence"},
      {"ExplicitSequenceDataSize",
       [](auto* s) {
         s->mutable_disturbance()->set_kind(v1::Disturbance::EXPLICIT);
         *s->mutable_disturbance()->mutable_sequence() = M(50, 3, std::vector<double>(149, 0.0));
       },
       kIA, "disturbance.sequence"},
      {"GaussianWithSequence",
       [](auto* s) {
         *s->mutable_disturbance()->mutable_sequence() = M(50, 3, std::vector<double>(150, 0.0));
       },
       kIA, "disturbance.sequence"},
      {"GaussianWithCsvPath", [](auto* s) { s->mutable_disturbance()->set_csv_path("w.csv"); },
       kIA, "disturbance.csv_path"},
      // cost
      {"ConventionUnknown",
       [](auto* s) { s->mutable_cost()->set_convention(static_cast<v1::Cost::Convention>(5)); },
       kIA, "cost.convention"},
      {"QAndEta", [](auto* s) { *s->mutable_cost()->mutable_q() = Diag({1, 1, 1}); }, kIA,
       "cost.eta"},
      {"NoQNoEta", [](auto* s) { s->mutable_cost()->clear_eta(); }, kIA, "cost.Q"},
      {"QShape",
       [](auto* s) {
         s->mutable_cost()->clear_eta();
         *s->mutable_cost()->mutable_q() = Diag({1, 1});
       },
       kIA, "cost.Q"},
      {"QAsymmetric",
       [](auto* s) {
         s->mutable_cost()->clear_eta();
         *s->mutable_cost()->mutable_q() = M(3, 3, {1, 0, 0.1, 0, 1, 0, 0, 0, 1});
       },
       kIA, "cost.Q"},
      {"QIndefinite",
       [](auto* s) {
         s->mutable_cost()->clear_eta();
         *s->mutable_cost()->mutable_q() = Diag({1, -0.5, 1});
       },
       kIA, "cost.Q"},
      {"QNotFinite",
       [](auto* s) {
         s->mutable_cost()->clear_eta();
         *s->mutable_cost()->mutable_q() = Diag({1, kInf, 1});
       },
       kIA, "cost.Q"},
      {"EtaZero", [](auto* s) { s->mutable_cost()->set_eta(0); }, kIA, "cost.eta"},
      {"EtaNotFinite", [](auto* s) { s->mutable_cost()->set_eta(kNaN); }, kIA, "cost.eta"},
      {"RAndBeta", [](auto* s) { *s->mutable_cost()->mutable_r() = Diag({1, 1}); }, kIA,
       "cost.beta"},
      {"NoRNoBeta", [](auto* s) { s->mutable_cost()->clear_beta(); }, kIA, "cost.R"},
      {"RShape",
       [](auto* s) {
         s->mutable_cost()->clear_beta();
         *s->mutable_cost()->mutable_r() = Diag({1, 1, 1});  // m = 2
       },
       kIA, "cost.R"},
      {"RSingular",
       [](auto* s) {
         s->mutable_cost()->clear_beta();
         *s->mutable_cost()->mutable_r() = M(2, 2, {1, 1, 1, 1});  // PSD, not PD
       },
       kIA, "cost.R"},
      {"RIllConditioned",
       [](auto* s) {
         s->mutable_cost()->clear_beta();
         *s->mutable_cost()->mutable_r() = Diag({1, 1e-13});  // cond 1e13 > 1 / kPdRelTol
       },
       kIA, "cost.R"},
      {"RAsymmetric",
       [](auto* s) {
         s->mutable_cost()->clear_beta();
         *s->mutable_cost()->mutable_r() = M(2, 2, {2, 0, 1, 2});
       },
       kIA, "cost.R"},
      {"BetaNegative", [](auto* s) { s->mutable_cost()->set_beta(-1); }, kIA, "cost.beta"},
      {"AliceConventionQNotIdentityMultiple",
       [](auto* s) {
         s->mutable_cost()->set_convention(v1::Cost::ALICE);
         s->mutable_cost()->clear_eta();
         *s->mutable_cost()->mutable_q() = Diag({1, 2, 3});
         Alice(s)->set_eta(1);
       },
       kIA, "cost.Q"},
      {"AliceConventionRNotIdentityMultiple",
       [](auto* s) {
         s->mutable_cost()->set_convention(v1::Cost::ALICE);
         s->mutable_cost()->clear_beta();
         *s->mutable_cost()->mutable_r() = M(2, 2, {1, 0.1, 0.1, 1});
         Alice(s)->set_beta(1);
       },
       kIA, "cost.R"},
      // divergence_cap
      {"DivergenceCapZero", [](auto* s) { s->set_divergence_cap(0); }, kIA, "divergence_cap"},
      {"DivergenceCapInfinite", [](auto* s) { s->set_divergence_cap(kInf); }, kIA,
       "divergence_cap"},
      // checkpoints
      {"DenseUntilNegative", [](auto* s) { s->mutable_checkpoints()->set_dense_until(-1); }, kIA,
       "checkpoints.dense_until"},
      {"LogPointsNegative", [](auto* s) { s->mutable_checkpoints()->set_log_points(-1); }, kIA,
       "checkpoints.log_points"},
      {"StepZero", [](auto* s) { s->mutable_checkpoints()->add_steps(0); }, kIA,
       "checkpoints.steps[0]"},
      {"StepAfterHorizon",
       [](auto* s) {
         s->mutable_checkpoints()->add_steps(1);
         s->mutable_checkpoints()->add_steps(s->horizon() + 1);
       },
       kIA, "checkpoints.steps[1]"},
      {"StepsNotIncreasing",
       [](auto* s) {
         s->mutable_checkpoints()->add_steps(5);
         s->mutable_checkpoints()->add_steps(5);
       },
       kIA, "checkpoints.steps[1]"},
      {"StepsAndGrid",
       [](auto* s) {
         s->mutable_checkpoints()->add_steps(5);
         s->mutable_checkpoints()->set_log_points(10);
       },
       kIA, "checkpoints.steps"},
      // algorithms
      {"LabelEmpty", [](auto* s) { Alg(s, 0)->clear_label(); }, kIA, "algorithms[0].label"},
      {"LabelBadCharacter", [](auto* s) { Alg(s, 1)->set_label("opt imal"); }, kIA,
       "algorithms[1].label"},
      {"LabelTooLong", [](auto* s) { Alg(s, 1)->set_label(std::string(129, 'a')); }, kIA,
       "algorithms[1].label"},
      {"LabelDuplicate", [](auto* s) { Alg(s, 1)->set_label("alice"); }, kIA,
       "algorithms[1].label"},
      {"StreamLabelBadCharacter", [](auto* s) { Alg(s, 1)->set_stream_label("al ice"); }, kIA,
       "algorithms[1].stream_label"},
      {"StreamLabelTooLong",
       [](auto* s) { Alg(s, 1)->set_stream_label(std::string(129, 'a')); }, kIA,
       "algorithms[1].stream_label"},
      {"ParamsNotSet", [](auto* s) { Alg(s, 1)->clear_params(); }, kIA, "algorithms[1]"},
      // alice
      {"GammaOne", [](auto* s) { Alice(s)->set_gamma(1.0); }, kIA, "algorithms[0].alice.gamma"},
      {"GammaNotFinite", [](auto* s) { Alice(s)->set_gamma(kInf); }, kIA,
       "algorithms[0].alice.gamma"},
      {"AlphaBelowOneOverDefaultGamma", [](auto* s) { Alice(s)->set_alpha(0.8); }, kIA,
       "algorithms[0].alice.alpha"},
      {"AlphaOne", [](auto* s) { Alice(s)->set_alpha(1.0); }, kIA, "algorithms[0].alice.alpha"},
      {"AlphaAtOneOverGamma",
       [](auto* s) {
         Alice(s)->set_gamma(2.0);
         Alice(s)->set_alpha(0.5);
       },
       kIA, "algorithms[0].alice.alpha"},
      {"AlphaNotFinite", [](auto* s) { Alice(s)->set_alpha(kNaN); }, kIA,
       "algorithms[0].alice.alpha"},
      {"LambdaNegative", [](auto* s) { Alice(s)->set_lambda(-1e-9); }, kIA,
       "algorithms[0].alice.lambda"},
      {"LambdaNotFinite", [](auto* s) { Alice(s)->set_lambda(kInf); }, kIA,
       "algorithms[0].alice.lambda"},
      {"TwZero", [](auto* s) { Alice(s)->set_t_w(0); }, kIA, "algorithms[0].alice.t_w"},
      {"TwBeyondHorizon", [](auto* s) { Alice(s)->set_t_w(s->horizon() + 1); }, kIA,
       "algorithms[0].alice.t_w"},
      {"TwHuge", [](auto* s) { Alice(s)->set_t_w(int64_t{1'000'000'000'000'000'000}); }, kIA,
       "algorithms[0].alice.t_w"},
      {"TcZero", [](auto* s) { Alice(s)->set_t_c(0); }, kIA, "algorithms[0].alice.t_c"},
      {"ExploreScaleNegative", [](auto* s) { Alice(s)->set_explore_scale(-1); }, kIA,
       "algorithms[0].alice.explore_scale"},
      {"ExploreScaleNotFinite", [](auto* s) { Alice(s)->set_explore_scale(kNaN); }, kIA,
       "algorithms[0].alice.explore_scale"},
      {"DeadbandUnknown",
       [](auto* s) {
         Alice(s)->set_deadband_action(static_cast<v1::AliceParams::DeadbandAction>(4));
       },
       kIA, "algorithms[0].alice.deadband_action"},
      {"LambdaNormUnknown",
       [](auto* s) { Alice(s)->set_lambda_norm(static_cast<v1::AliceParams::LambdaNorm>(4)); },
       kIA, "algorithms[0].alice.lambda_norm"},
      {"WarmupShapeDefaultTw",
       [](auto* s) { *Alice(s)->mutable_warmup_actions() = M(2, 2, {1, 0, 0, 1}); }, kIA,
       "algorithms[0].alice.warmup_actions"},
      {"WarmupShapeWrongM",
       [](auto* s) {
         Alice(s)->set_t_w(2);
         *Alice(s)->mutable_warmup_actions() = M(2, 3, {1, 0, 0, 0, 1, 0});
       },
       kIA, "algorithms[0].alice.warmup_actions"},
      {"WarmupNotFinite",
       [](auto* s) { *Alice(s)->mutable_warmup_actions() = M(1, 2, {1, kNaN}); }, kIA,
       "algorithms[0].alice.warmup_actions"},
      {"AliceEtaZero", [](auto* s) { Alice(s)->set_eta(0); }, kIA, "algorithms[0].alice.eta"},
      {"AliceBetaNotFinite", [](auto* s) { Alice(s)->set_beta(kInf); }, kIA,
       "algorithms[0].alice.beta"},
      {"AliceEtaRequiredForGeneralQ",
       [](auto* s) {
         s->mutable_cost()->clear_eta();
         *s->mutable_cost()->mutable_q() = Diag({1, 2, 3});
       },
       kIA, "algorithms[0].alice.eta"},
      {"AliceEtaRequiredForZeroQ",
       [](auto* s) {
         s->mutable_cost()->clear_eta();
         *s->mutable_cost()->mutable_q() = Diag({0, 0, 0});
       },
       kIA, "algorithms[0].alice.eta"},
      {"AliceBetaRequiredForGeneralR",
       [](auto* s) {
         s->mutable_cost()->clear_beta();
         *s->mutable_cost()->mutable_r() = Diag({1, 2});
       },
       kIA, "algorithms[0].alice.beta"},
  };
  return *cases;
}

INSTANTIATE_TEST_SUITE_P(Rules, RuleTest, ::testing::ValuesIn(Cases()),
                         [](const auto& p) { return p.param.name; });

// Valid variants at the edges of the rules: each must pass.
struct Variant {
  std::string name;
  Mutation mutate;
};

std::ostream& operator<<(std::ostream& os, const Variant& v) { return os << v.name; }

class ValidVariantTest : public ::testing::TestWithParam<Variant> {};

TEST_P(ValidVariantTest, Passes) {
  v1::ExperimentSpec spec = Base();
  GetParam().mutate(&spec);
  const absl::Status s = ValidateSpec(spec);
  EXPECT_TRUE(s.ok()) << s;
}

const std::vector<Variant>& Variants() {
  static const auto* variants = new std::vector<Variant>{
      {"TrialStepsExactlyAtCap",
       [](auto* s) {
         s->set_trials(kMaxTrials);
         s->set_horizon(kMaxTrialSteps / kMaxTrials / 2);
       }},
      {"MaxDimension",
       [](auto* s) {
         const int n = kMaxDimension;
         *s->mutable_system()->mutable_a() = Diag(std::vector<double>(n, 0.5));
         *s->mutable_system()->mutable_b() = Diag(std::vector<double>(n, 1.0));
         s->mutable_x0()->clear_value();
         s->mutable_disturbance()->clear_sigma();
         for (int i = 0; i < n; ++i) s->mutable_disturbance()->add_sigma(1);
       }},
      {"ExplicitConstant", [](auto* s) { Sched(s)->set_kind(v1::Schedule::CONSTANT); }},
      {"SwitchAtZeroAndAtHorizon",
       [](auto* s) {
         Sched(s)->set_kind(v1::Schedule::SWITCH);
         Sched(s)->set_switch_time(s->horizon());
         *Sched(s)->mutable_a_switch() = Diag({4.01, 1, 1});
         v1::System* own = Alg(s, 1)->mutable_system();
         *own->mutable_a() = DeanA();
         own->mutable_schedule()->set_kind(v1::Schedule::SWITCH);
         *own->mutable_schedule()->mutable_a_switch() = DeanA();
       }},
      {"Drift",
       [](auto* s) {
         Sched(s)->set_kind(v1::Schedule::DRIFT);
         *Sched(s)->mutable_d() = Diag({0.1, 0, 0});
       }},
      {"PiecewiseWithA", [](auto* s) { Piecewise(s); }},
      {"PiecewiseWithoutA",
       [](auto* s) {
         Piecewise(s);
         s->mutable_system()->clear_a();
         *Sched(s)->mutable_segments(1)->mutable_d() = Diag({0.01, 0, 0});
       }},
      {"OwnSystemWithEqualB",
       [](auto* s) {
         v1::System* own = Alg(s, 1)->mutable_system();
         *own->mutable_a() = Diag({0.5, 0.5, 0.5});
         *own->mutable_b() = s->system().b();
       }},
      {"OwnPiecewiseSystem",
       [](auto* s) {
         v1::Schedule* sc = Alg(s, 0)->mutable_system()->mutable_schedule();
         sc->set_kind(v1::Schedule::PIECEWISE);
         *sc->add_segments()->mutable_a() = DeanA();
       }},
      {"X0Empty", [](auto* s) { s->mutable_x0()->clear_value(); }},
      {"X0Gaussian",
       [](auto* s) {
         v1::InitialState* x0 = s->mutable_x0();
         x0->Clear();
         x0->set_kind(v1::InitialState::GAUSSIAN);
         for (int i = 0; i < 3; ++i) x0->add_mean(5);
         *x0->mutable_cov() = M(3, 3, {1, 1, 1, 1, 1, 1, 1, 1, 1});  // singular PSD
       }},
      {"X0GaussianNegativeWithinTolerance",
       [](auto* s) {
         v1::InitialState* x0 = s->mutable_x0();
         x0->Clear();
         x0->set_kind(v1::InitialState::GAUSSIAN);
         for (int i = 0; i < 3; ++i) x0->add_mean(0);
         *x0->mutable_cov() = Diag({1, 1, -1e-12});  // round-off, within kPsdRelTol = 1e-9
       }},
      {"ZeroNoiseWithoutSigma",
       [](auto* s) {
         s->mutable_disturbance()->set_kind(v1::Disturbance::ZERO);
         s->mutable_disturbance()->clear_sigma();
       }},
      {"SigmaZero",
       [](auto* s) {
         for (int i = 0; i < 3; ++i) s->mutable_disturbance()->set_sigma(i, 0.0);
       }},
      {"StudentT",
       [](auto* s) {
         s->mutable_disturbance()->set_kind(v1::Disturbance::STUDENT_T);
         s->mutable_disturbance()->set_dof(2.5);
       }},
      {"ExplicitLongerThanHorizon",
       [](auto* s) {
         s->mutable_disturbance()->set_kind(v1::Disturbance::EXPLICIT);
         *s->mutable_disturbance()->mutable_sequence() = M(60, 3, std::vector<double>(180, 0.1));
       }},
      {"MatrixCosts",
       [](auto* s) {
         s->mutable_cost()->clear_eta();
         s->mutable_cost()->clear_beta();
         *s->mutable_cost()->mutable_q() = M(3, 3, {2, 1, 0, 1, 2, 0, 0, 0, 0});  // PSD, singular
         *s->mutable_cost()->mutable_r() = M(2, 2, {2, 1, 1, 2});
         Alice(s)->set_eta(1);
         Alice(s)->set_beta(1);
       }},
      {"AliceConventionWithIdentityMultiples",
       [](auto* s) {
         s->mutable_cost()->set_convention(v1::Cost::ALICE);
         s->mutable_cost()->clear_eta();
         s->mutable_cost()->clear_beta();
         *s->mutable_cost()->mutable_q() = Diag({10, 10, 10});
         *s->mutable_cost()->mutable_r() = Diag({1, 1});
       }},
      {"AliceParamsAtBoundaries",
       [](auto* s) {
         v1::AliceParams* a = Alice(s);
         a->set_gamma(1.5);
         a->set_alpha(0.7);  // > 1/1.5: valid only because gamma was raised
         a->set_lambda(0);
         a->set_explore_scale(0);
         a->set_t_w(2);
         a->set_t_c(1000);  // beyond T: the constraint never acts
         *a->mutable_warmup_actions() = M(2, 2, {1, 0, 0, -1});
         a->set_deadband_action(v1::AliceParams::HOLD);
         a->set_lambda_norm(v1::AliceParams::SPECTRAL);
       }},
      {"Checkpoints",
       [](auto* s) {
         for (int64_t k : {1, 2, 10, 50}) s->mutable_checkpoints()->add_steps(k);
       }},
      {"CheckpointGrid",
       [](auto* s) {
         s->mutable_checkpoints()->set_dense_until(0);
         s->mutable_checkpoints()->set_log_points(0);
         s->set_divergence_cap(1e-3);
       }},
      {"LabelCharacters", [](auto* s) { Alg(s, 1)->set_label("Opt_1.2-b"); }},
      {"LabelMaxLength", [](auto* s) { Alg(s, 1)->set_label(std::string(128, 'a')); }},
      {"TwEqualsHorizon", [](auto* s) { Alice(s)->set_t_w(s->horizon()); }},
      {"GridAtTheCap",
       [](auto* s) {
         s->set_horizon(10 * kMaxCheckpoints);
         s->set_trials(1);
         s->mutable_checkpoints()->set_dense_until(kMaxCheckpoints / 2);
         s->mutable_checkpoints()->set_log_points(kMaxCheckpoints / 2);
       }},
  };
  return *variants;
}

INSTANTIATE_TEST_SUITE_P(Variants, ValidVariantTest, ::testing::ValuesIn(Variants()),
                         [](const auto& p) { return p.param.name; });

// The messages say what is wrong, with the numbers involved.
TEST(ValidateMessageTest, ShapesAndLimitsAreNamed) {
  v1::ExperimentSpec s = Base();
  *Alg(&s, 1)->mutable_system()->mutable_a() = M(3, 2, {1, 0, 0, 1, 0, 0});
  EXPECT_EQ(std::string(ValidateSpec(s).message()),
            "algorithms[1].system.A: expected 3x3, got 3x2");

  s = Base();
  s.set_horizon(kMaxHorizon + 1);
  EXPECT_THAT(std::string(ValidateSpec(s).message()), HasSubstr("10000000"));

  s = Base();
  s.set_trials(kMaxTrials);
  s.set_horizon(kMaxHorizon);
  EXPECT_THAT(std::string(ValidateSpec(s).message()), HasSubstr("kMaxTrialSteps = 2000000000"));

  s = Base();
  Alice(&s)->set_alpha(0.5);
  EXPECT_THAT(std::string(ValidateSpec(s).message()), HasSubstr("(1/gamma, 1)"));
}

}  // namespace
}  // namespace alicebench
