// The Dean baselines' epoch schedules and exploration (SPEC section 4): nominal's epochs
// 10(i+1) with sigma_i = 0.1 (i+1)^(-1/3) (and the doubling option), exactly; ofu's and ts's
// det-doubling rules step by step against an independent recomputation; nominal's gain at an
// epoch end against numpy + scipy.
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "tests/worker/controllers/dean/dean_test_util.h"
#include "worker/controllers/dean/dean_protocol.h"
#include "worker/controllers/dean/nominal.h"
#include "worker/controllers/dean/ofu.h"
#include "worker/solvers/riccati.h"
#include "worker/controllers/dean/ts.h"

namespace alicebench {
namespace {

using dean_test::FromJson;
using dean_test::ToJson;

TEST(NominalScheduleTest, LinearLengthsAndStddevs) {
  const NominalConfig c;  // the notebook's: M = 10, sigma_explore = 0.1, LINEAR
  for (int64_t i : {0, 1, 2, 5, 19}) EXPECT_EQ(NominalEpochLength(c, i), 10 * (i + 1));
  EXPECT_EQ(NominalExploreStddev(c, 0), 0.1);
  // To 2 ulps (the formula is one pow and one division): 0.1 / 2^(1/3) = 0.0793700525984099737...
  EXPECT_NEAR(NominalExploreStddev(c, 1), 0.07937005259840997, 3e-17);
  EXPECT_NEAR(NominalExploreStddev(c, 7), 0.05, 3e-17);  // 0.1 / 8^(1/3)
  EXPECT_NEAR(NominalExploreStddev(c, 26), 0.1 / 3.0, 3e-17);  // 0.1 / 27^(1/3)
}

TEST(NominalScheduleTest, ExponentialLengthsAndStddevs) {
  NominalConfig c;
  c.exponential = true;
  c.epoch_multiplier = 7;
  c.sigma_explore = 0.3;
  EXPECT_EQ(NominalEpochLength(c, 0), 7);
  EXPECT_EQ(NominalEpochLength(c, 1), 14);
  EXPECT_EQ(NominalEpochLength(c, 5), 224);
  EXPECT_EQ(NominalExploreStddev(c, 0), 0.3);
  EXPECT_NEAR(NominalExploreStddev(c, 6), 0.15, 1e-16);   // 0.3 / 2^(6/6)
  EXPECT_NEAR(NominalExploreStddev(c, 12), 0.075, 1e-16);  // 0.3 / 2^2
  EXPECT_NEAR(NominalExploreStddev(c, 3), 0.3 / std::sqrt(2.0), 1e-16);
}

TEST(NominalConfigTest, ValidatesNamingTheField) {
  v1::NominalParams p;
  p.set_sigma_explore(-0.1);
  absl::StatusOr<NominalConfig> c = MakeNominalConfig(p, "algorithms[1].nominal");
  ASSERT_FALSE(c.ok());
  EXPECT_NE(c.status().message().find("algorithms[1].nominal.sigma_explore"), std::string::npos);
  p.Clear();
  p.set_epoch_multiplier(0);
  EXPECT_NE(MakeNominalConfig(p, "x").status().message().find("x.epoch_multiplier"),
            std::string::npos);
  p.Clear();
  p.set_reg(0.0);
  EXPECT_NE(MakeNominalConfig(p, "x").status().message().find("x.reg"), std::string::npos);
  p.Clear();
  p.set_epoch_schedule(v1::NominalParams::EXPONENTIAL);
  c = MakeNominalConfig(p, "x");
  ASSERT_TRUE(c.ok());
  EXPECT_TRUE(c->exponential);
  EXPECT_EQ(c->reg, 1e-5);
}

// The Dean system, a prime of 100 steps and a closed loop driven by the controller under test.
class LoopFixture {
 public:
  LoopFixture() : A_(dean_test::DeanA()), B_(Mat::Identity(3, 3)), env_(5, 1, 0) {
    K_init_ = SolveDare(A_, B_, 1e-3 * Mat::Identity(3, 3), Mat::Identity(3, 3))->K;
    const RandomStream rs(5, 1, 77);
    prior_.stream = rs;
    prior_.design_step = 100;
    prior_.X.resize(100, 3);
    prior_.U.resize(100, 3);
    prior_.X_next.resize(100, 3);
    Vec x = Vec::Zero(3), g(3), h(3);
    for (int s = 0; s < 100; ++s) {
      rs.Normals(s, &g, 0);
      rs.Normals(s, &h, 1);
      const Vec u = K_init_ * x + g;
      const Vec xn = A_ * x + B_ * u + h;
      prior_.X.row(s) = x.transpose();
      prior_.U.row(s) = u.transpose();
      prior_.X_next.row(s) = xn.transpose();
      x = xn;
    }
  }
  const Mat& A() const { return A_; }
  const Mat& B() const { return B_; }
  const PriorData& prior() const { return prior_; }
  // x_{t+1} = A x_t + B u_t + w_{t+1}.
  Vec Step(int64_t t, const Vec& x, const Vec& u) const {
    Vec w(3);
    env_.Normals(t + 1, &w);
    return A_ * x + B_ * u + w;
  }

 private:
  Mat A_, B_, K_init_;
  RandomStream env_;
  PriorData prior_;
};

TEST(NominalControllerTest, EpochsExplorationAndGainExactly) {
  const LoopFixture f;
  const Mat Q = 10 * Mat::Identity(3, 3), R = Mat::Identity(3, 3);
  const NominalConfig c;
  NominalController ctrl(c, 3, 3, Q, R);
  const RandomStream own(5, 1, 1234);
  ctrl.Reset(own);
  ctrl.Prime(f.prior());
  ASSERT_FALSE(ctrl.failed());

  // All data, for the independent re-fit at the first epoch end.
  Mat X = f.prior().X, U = f.prior().U, Xn = f.prior().X_next;
  auto append = [](Mat* M, const Vec& v) {
    M->conservativeResize(M->rows() + 1, Eigen::NoChange);
    M->row(M->rows() - 1) = v.transpose();
  };
  // Epoch i ends after 10(i+1) more steps: at t + 1 = 10, 30, 60, 100, 150.
  const std::vector<int64_t> ends = {10, 30, 60, 100, 150};
  size_t next_end = 0;
  Vec x = Vec::Zero(3), u(3), g(3);
  Mat K_first_epoch_end;
  nlohmann::json ridge_problem;
  for (int64_t t = 0; t < 150; ++t) {
    const Mat K_before = ctrl.K();
    const int64_t epoch = ctrl.epoch();
    ctrl.Act(t, x, &u);
    // u_t = K x_t + sigma_i g_t with g_t the algorithm stream's normals at (t, slot 0).
    own.Normals(t, &g, kExploreSlot);
    const double sigma_i = 0.1 / std::cbrt(static_cast<double>(epoch + 1));
    EXPECT_LT((u - K_before * x - sigma_i * g).norm(), 1e-13) << "t = " << t;
    const Vec xn = f.Step(t, x, u);
    append(&X, x);
    append(&U, u);
    append(&Xn, xn);
    ctrl.Observe(t, xn);
    if (next_end < ends.size() && t + 1 == ends[next_end]) {
      EXPECT_EQ(ctrl.epoch(), epoch + 1) << "t + 1 = " << t + 1;
      if (next_end == 0) {
        K_first_epoch_end = ctrl.K();
        ridge_problem = {{"kind", "ridge"}, {"X", ToJson(X)}, {"U", ToJson(U)},
                         {"Xn", ToJson(Xn)}, {"reg", 1e-5}};
      }
      ++next_end;
    } else {
      EXPECT_EQ(ctrl.epoch(), epoch) << "t + 1 = " << t + 1;
      EXPECT_EQ(ctrl.K(), K_before) << "the gain changes only at an epoch end";
    }
    x = xn;
  }
  EXPECT_EQ(next_end, ends.size());
  EXPECT_EQ(ctrl.counters().epochs, 5);
  EXPECT_EQ(ctrl.counters().solver_calls, 6);  // the prime's design + 5 epoch ends
  EXPECT_EQ(ctrl.counters().fallbacks, 0);

  // K at the first epoch end = the LQR gain (scipy) of the ridge estimate (numpy) of all data.
  const nlohmann::json fit = dean_test::Reference(nlohmann::json::array({ridge_problem}));
  const Mat theta = FromJson(fit[0]["theta"]);
  const nlohmann::json lqr = dean_test::Reference(nlohmann::json::array(
      {{{"kind", "dare"}, {"A", ToJson(theta.leftCols(3))}, {"B", ToJson(theta.rightCols(3))},
        {"Q", ToJson(Q)}, {"R", ToJson(R)}}}));
  EXPECT_LT((K_first_epoch_end - FromJson(lqr[0]["K"])).norm(), 1e-8);
}

// ofu's and ts's epoch ends against a direct recomputation: V = Z'Z + reg I over all data (its
// determinant by LU, not the controllers' Cholesky log-determinant), V_last at the last end.
template <typename Controller, typename Rule>
void CheckDetDoubling(Controller& ctrl, int64_t steps, Rule rule, int* det_ends, int* tau_ends) {
  const LoopFixture f;
  ctrl.Reset(RandomStream(5, 1, 99));
  ctrl.Prime(f.prior());
  ASSERT_FALSE(ctrl.failed());
  Mat V = 1e-5 * Mat::Identity(6, 6);
  auto add = [&V](const Vec& x, const Vec& u) {
    Vec z(6);
    z << x, u;
    V += z * z.transpose();
  };
  for (int s = 0; s < f.prior().length(); ++s)
    add(f.prior().X.row(s).transpose(), f.prior().U.row(s).transpose());
  double det_last = V.determinant();
  int64_t within = 0;
  Vec x = Vec::Zero(3), u(3);
  for (int64_t t = 0; t < steps; ++t) {
    const int64_t epoch = ctrl.epoch();
    ctrl.Act(t, x, &u);
    EXPECT_LT((u - ctrl.K() * x).norm(), 1e-14);  // no exploration
    const Vec xn = f.Step(t, x, u);
    add(x, u);
    ++within;
    ctrl.Observe(t, xn);
    const double det = V.determinant();
    const int reason = rule(within, det, det_last);  // 0: go on, 1: det doubled, 2: tau
    EXPECT_EQ(ctrl.epoch(), epoch + (reason > 0)) << "t = " << t << " within " << within;
    if (reason > 0) {
      (reason == 1 ? *det_ends : *tau_ends) += 1;
      det_last = det;
      within = 0;
    }
    x = xn;
  }
}

TEST(OfuControllerTest, DetDoublingEpochs) {
  const OfuConfig c;
  OfuController ctrl(c, *ErrorBoundSource::Create({}, "f", ErrorOracle(dean_test::DeanA(), Mat::Identity(3, 3))),
                     3, 3, 10 * Mat::Identity(3, 3), Mat::Identity(3, 3));
  int det_ends = 0, tau_ends = 0;
  // Their rule: >= 10 steps and det V > 2 det V_last.
  CheckDetDoubling(ctrl, 400,
                   [](int64_t within, double det, double last) {
                     return within >= 10 && det > 2 * last ? 1 : 0;
                   },
                   &det_ends, &tau_ends);
  EXPECT_GE(det_ends, 3);  // the rule fired: the test checked real epoch ends
  EXPECT_EQ(ctrl.counters().epochs, det_ends);
}

TEST(TsControllerTest, DetDoublingOrTauEpochs) {
  TsConfig c;
  c.tau = 25;  // short enough that both reasons occur within the run
  TsController ctrl(c, *ErrorBoundSource::Create({}, "f", ErrorOracle(dean_test::DeanA(), Mat::Identity(3, 3))),
                    3, 3, 10 * Mat::Identity(3, 3), Mat::Identity(3, 3));
  int det_ends = 0, tau_ends = 0;
  // Their rule: more than 10 steps, then det V > 2 det V_last or tau steps.
  CheckDetDoubling(ctrl, 400,
                   [](int64_t within, double det, double last) {
                     if (within <= 10) return 0;
                     if (det > 2 * last) return 1;
                     return within >= 25 ? 2 : 0;
                   },
                   &det_ends, &tau_ends);
  EXPECT_GE(det_ends, 1);
  EXPECT_GE(tau_ends, 1);
  EXPECT_EQ(ctrl.counters().epochs, det_ends + tau_ends);
}

}  // namespace
}  // namespace alicebench
