// worker/solvers/sls_synthesis.h and worker/controllers/dean/sls.h: the FIR SLS synthesis and the
// common-Lyapunov relaxation of Dean et al. 2018, their own checks (eps -> 0 gives the nominal LQR:
// h^2 -> tr P, Phi_x[k] -> (A + BK)^{k-1}, K_cl -> K_nom), the realised controller's impulse
// response, agreement of the formulations and libraries on an instance where the H-infinity bound
// is active, and the fallbacks.
#include "worker/controllers/dean/sls.h"

#include <algorithm>
#include <fstream>
#include <set>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "worker/model/spec_io.h"
#include "worker/runner/runner.h"
#include "worker/solvers/riccati.h"
#include "worker/solvers/sls_synthesis.h"

namespace alicebench {
namespace {

using ::testing::HasSubstr;

// Dean's A (SPEC section 4) and B = I.
Mat DeanA() {
  Mat A(3, 3);
  A << 1.01, 0.01, 0, 0.01, 1.01, 0.01, 0, 0.01, 1.01;
  return A;
}

RobustSynthesisProblem DeanProblem(double eps, double q) {
  return {DeanA(), Mat::Identity(3, 3), q * Mat::Identity(3, 3), Mat::Identity(3, 3), eps, eps};
}

// The H-infinity bound is active for eps in about (0.461, 0.49) on Dean's system with Q = 10 I
// (the H2 optimum's norm is 2.12 eps; beyond ~0.49 nothing is feasible).
constexpr double kActiveEps = 0.47;

// Closed-loop simulation of (A, B) with the realised controller from x_0 = 0, psi_0 = 0 and an
// impulse w_0 = e_a: x_{t+1} = A x_t + B u_t + w_t. Returns x_1..x_T and u_1..u_T.
void Impulse(const Mat& A, const Mat& B, const DynamicController& K, int a, int T,
             std::vector<Vec>* xs, std::vector<Vec>* us) {
  const int n = static_cast<int>(A.rows());
  Vec x = Vec::Unit(n, a), psi = Vec::Zero(K.states());
  // t = 0: x_0 = 0 gives u_0 = 0 and psi_1 = 0, so x_1 = w_0.
  for (int t = 1; t <= T; ++t) {
    const Vec u = K.C_k * psi + K.D_k * x;
    xs->push_back(x);
    us->push_back(u);
    psi = K.A_k * psi + K.B_k * x;
    x = A * x + B * u;
  }
}

class SlsFirFormulationTest
    : public ::testing::TestWithParam<std::tuple<SlsFirFormulation, SdpLibrary>> {
 protected:
  SlsFirOptions Options() const {
    SlsFirOptions o;
    o.formulation = std::get<0>(GetParam());
    o.sdp.library = std::get<1>(GetParam());
    o.screen_inactive_hinf = false;  // exercise the SDP
    return o;
  }
};

// Their test_sls_synth: with eps -> 0 the FIR design is the nominal LQR truncated to F taps.
TEST_P(SlsFirFormulationTest, TinyErrorGivesTheNominalLqr) {
  const RobustSynthesisProblem p = DeanProblem(1e-4, 1.0);
  absl::StatusOr<DareSolution> dare = SolveDare(p.A_hat, p.B_hat, p.Q, p.R);
  ASSERT_TRUE(dare.ok()) << dare.status();
  SlsFirOptions o = Options();
  o.fir_length = 15;  // their test's length
  absl::StatusOr<SlsFirDesign> d = SynthesizeSlsFir(p, o);
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_TRUE(d->outcome.usable) << SdpStatusName(d->outcome.status) << " "
                                 << d->outcome.library_status;
  EXPECT_GT(d->outcome.num_variables, 0);
  // h^2 -> tr P: the FIR truncation costs ~||L^F||^2 = 1e-12 here, the solver ~1e-7 relative.
  EXPECT_NEAR(d->h2_squared, dare->P.trace(), 1e-6 * dare->P.trace());
  const Mat L = p.A_hat + p.B_hat * dare->K;
  Mat Lk = Mat::Identity(3, 3);
  for (int k = 0; k < o.fir_length; ++k) {
    EXPECT_LT((d->Phi_x[k] - Lk).cwiseAbs().maxCoeff(), 1e-5) << "k = " << k + 1;
    EXPECT_LT((d->Phi_u[k] - dare->K * Lk).cwiseAbs().maxCoeff(), 1e-5) << "k = " << k + 1;
    Lk = L * Lk;
  }
}

// At an instance with the H-infinity bound active, every formulation and library finds the same
// optimum, which meets the bound and costs more than the unconstrained (H2) optimum.
TEST_P(SlsFirFormulationTest, ActiveBoundAgreesAcrossFormulations) {
  const RobustSynthesisProblem p = DeanProblem(kActiveEps, 10.0);
  SlsFirOptions reference_options;
  reference_options.formulation = SlsFirFormulation::kLmi;
  reference_options.sdp.library = SdpLibrary::kSdpa;
  reference_options.screen_inactive_hinf = false;
  absl::StatusOr<SlsFirDesign> ref = SynthesizeSlsFir(p, reference_options);
  absl::StatusOr<SlsFirDesign> d = SynthesizeSlsFir(p, Options());
  ASSERT_TRUE(ref.ok() && d.ok());
  ASSERT_TRUE(ref->outcome.usable && d->outcome.usable) << d->outcome.library_status;
  EXPECT_NEAR(d->h2_squared, ref->h2_squared, 1e-6 * ref->h2_squared);
  // Their bound with gamma = 0.98; the grid bound adds a Lipschitz margin of ~2e-3.
  EXPECT_LT(d->hinf_bound, 0.98 + 3e-3);
  absl::StatusOr<DareSolution> dare = SolveDare(p.A_hat, p.B_hat, p.Q, p.R);
  EXPECT_GT(d->h2_squared, dare->P.trace() + 1e-4);  // the bound costs something
}

std::string ParamName(
    const ::testing::TestParamInfo<std::tuple<SlsFirFormulation, SdpLibrary>>& p) {
  return std::string(std::get<0>(p.param) == SlsFirFormulation::kLmi ? "Lmi" : "Equality") + "_" +
         SdpLibraryName(std::get<1>(p.param));
}

INSTANTIATE_TEST_SUITE_P(
    All, SlsFirFormulationTest,
    ::testing::Combine(::testing::Values(SlsFirFormulation::kLmi, SlsFirFormulation::kEquality),
                       ::testing::Values(SdpLibrary::kCsdp, SdpLibrary::kSdpa)),
    ParamName);

// Against a direct transcription of their program (full-size Gram matrix with the zero tap,
// equalities kept, Frobenius norm as a second-order cone) solved by cvxopt:
// tests/reference/sls_fir_cvxopt.py made tests/reference/sls_fir_cvxopt.json from
// tests/reference/sls_fir_cvxopt_in.json. Active, inactive and infeasible instances, Dean's
// system and a perturbed one with diagonal Q, R and eps_A != eps_B.
TEST(SlsFir, MatchesCvxoptOnTheirFormulation) {
  const std::string dir = std::string(ALICEBENCH_SOURCE_DIR) + "/tests/reference/";
  std::ifstream in_file(dir + "sls_fir_cvxopt_in.json"), out_file(dir + "sls_fir_cvxopt.json");
  ASSERT_TRUE(in_file && out_file);
  const nlohmann::json in = nlohmann::json::parse(in_file), out = nlohmann::json::parse(out_file);
  auto matrix = [](const nlohmann::json& rows) {
    Mat M(rows.size(), rows[0].size());
    for (size_t i = 0; i < rows.size(); ++i)
      for (size_t j = 0; j < rows[i].size(); ++j) M(i, j) = rows[i][j].get<double>();
    return M;
  };
  ASSERT_EQ(in["instances"].size(), out["results"].size());
  for (size_t c = 0; c < in["instances"].size(); ++c) {
    const nlohmann::json& inst = in["instances"][c];
    const nlohmann::json& ref = out["results"][c];
    const RobustSynthesisProblem p{matrix(inst["A"]),           matrix(inst["B"]),
                                   matrix(inst["Q"]),           matrix(inst["R"]),
                                   inst["eps_A"].get<double>(), inst["eps_B"].get<double>()};
    SlsFirOptions o;
    o.fir_length = inst["F"].get<int>();
    o.gamma = inst["gamma"].get<double>();
    o.alpha = inst["alpha"].get<double>();
    for (SlsFirFormulation f : {SlsFirFormulation::kLmi, SlsFirFormulation::kEquality}) {
      o.formulation = f;
      absl::StatusOr<SlsFirDesign> d = SynthesizeSlsFir(p, o);
      ASSERT_TRUE(d.ok()) << d.status();
      const std::string id = inst["id"].get<std::string>() + " " + d->outcome.path;
      if (ref["status"] == "primal infeasible") {
        EXPECT_EQ(d->outcome.status, SdpStatus::kInfeasible) << id;
        continue;
      }
      ASSERT_EQ(ref["status"], "optimal") << id;
      ASSERT_TRUE(d->outcome.usable) << id << " " << d->outcome.library_status;
      // Both sides stop at relative gaps of ~1e-8 (cvxopt) and 1e-7 (ours): 1e-6 relative.
      const double h2 = ref["h2"].get<double>();
      EXPECT_NEAR(d->h2_squared, h2, 1e-6 * h2) << id;
    }
  }
}

// The realised controller (n (F - 1) states) reproduces Phi on the closed-loop impulse response
// of (A_hat, B_hat), and the response ends after F steps (FIR), at an active instance.
TEST(SlsFir, RealisedControllerReproducesPhi) {
  const RobustSynthesisProblem p = DeanProblem(kActiveEps, 10.0);
  SlsFirOptions o;
  o.screen_inactive_hinf = false;
  absl::StatusOr<SlsFirDesign> d = SynthesizeSlsFir(p, o);
  ASSERT_TRUE(d.ok() && d->outcome.usable);
  const DynamicController K = RealizeFirController(d->Phi_x, d->Phi_u);
  EXPECT_EQ(K.states(), 3 * (12 - 1));
  for (int a = 0; a < 3; ++a) {
    std::vector<Vec> xs, us;
    Impulse(p.A_hat, p.B_hat, K, a, 20, &xs, &us);
    for (int k = 1; k <= 20; ++k) {
      const Vec x_expected = k <= 12 ? Vec(d->Phi_x[k - 1].col(a)) : Vec::Zero(3);
      const Vec u_expected = k <= 12 ? Vec(d->Phi_u[k - 1].col(a)) : Vec::Zero(3);
      EXPECT_LT((xs[k - 1] - x_expected).norm(), 1e-9) << "a = " << a << ", k = " << k;
      EXPECT_LT((us[k - 1] - u_expected).norm(), 1e-9) << "a = " << a << ", k = " << k;
    }
  }
  // The closed loop's average cost on (A_hat, B_hat) with unit noise is then h^2 itself.
  absl::StatusOr<double> J = ClosedLoopCost(p.A_hat, p.B_hat, K, p.Q, p.R, 1.0);
  ASSERT_TRUE(J.ok()) << J.status();
  EXPECT_NEAR(*J, d->h2_squared, 1e-8 * d->h2_squared);
}

// The screen: when the H2 optimum meets the bound, no SDP runs, and the answer is the SDP's.
TEST(SlsFir, ScreenReturnsTheSdpOptimumWithoutSolving) {
  const RobustSynthesisProblem p = DeanProblem(0.2, 10.0);
  absl::StatusOr<SlsFirDesign> screened = SynthesizeSlsFir(p, SlsFirOptions{});
  SlsFirOptions full;
  full.screen_inactive_hinf = false;
  absl::StatusOr<SlsFirDesign> solved = SynthesizeSlsFir(p, full);
  ASSERT_TRUE(screened.ok() && solved.ok());
  EXPECT_EQ(screened->outcome.path, "closed_form");
  EXPECT_EQ(screened->outcome.num_variables, 0);
  EXPECT_EQ(solved->outcome.path, "sdp_equality");
  ASSERT_TRUE(screened->outcome.usable && solved->outcome.usable);
  EXPECT_LT(screened->hinf_bound, 0.98);
  EXPECT_NEAR(screened->h2_squared, solved->h2_squared, 1e-6 * solved->h2_squared);
  // The screened response is the least-squares optimum, so (Pythagoras) the SDP's response lies
  // at weighted squared distance exactly h2(solved) - h2(screened) from it.
  const double gap = solved->h2_squared - screened->h2_squared;
  EXPECT_GT(gap, -1e-9 * solved->h2_squared);
  double distance_sq = 0.0;
  for (int k = 0; k < 12; ++k) {
    distance_sq += (std::sqrt(p.Q(0, 0)) * (screened->Phi_x[k] - solved->Phi_x[k])).squaredNorm() +
                   (screened->Phi_u[k] - solved->Phi_u[k]).squaredNorm();  // Q = 10 I, R = I
  }
  EXPECT_NEAR(distance_sq, gap, 1e-9 * solved->h2_squared);
  // At the active instance the screen is inconclusive and the SDP runs.
  absl::StatusOr<SlsFirDesign> active = SynthesizeSlsFir(DeanProblem(kActiveEps, 10.0), {});
  ASSERT_TRUE(active.ok());
  EXPECT_EQ(active->outcome.path, "sdp_equality");
}

// Huge errors: no FIR response meets the H-infinity bound (||H||_inf >= eps_A / sqrt(alpha)
// from the tap Phi_x[1] = I alone); both formulations say INFEASIBLE.
TEST(SlsFir, HugeErrorIsInfeasible) {
  for (SlsFirFormulation f : {SlsFirFormulation::kLmi, SlsFirFormulation::kEquality}) {
    SlsFirOptions o;
    o.formulation = f;
    absl::StatusOr<SlsFirDesign> d = SynthesizeSlsFir(DeanProblem(2.0, 10.0), o);
    ASSERT_TRUE(d.ok()) << d.status();
    EXPECT_EQ(d->outcome.status, SdpStatus::kInfeasible) << d->outcome.library_status;
    EXPECT_FALSE(d->outcome.usable);
    EXPECT_TRUE(d->Phi_x.empty());
  }
}

// B_hat = 0: no FIR response is achievable at all; no SDP is solved.
TEST(SlsFir, UnreachableSubspaceIsInfeasibleWithoutSdp) {
  RobustSynthesisProblem p = DeanProblem(0.01, 1.0);
  p.B_hat = Mat::Zero(3, 3);
  absl::StatusOr<SlsFirDesign> d = SynthesizeSlsFir(p, SlsFirOptions{});
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->outcome.status, SdpStatus::kInfeasible);
  EXPECT_EQ(d->outcome.path, "subspace");
  EXPECT_EQ(d->outcome.num_variables, 0);
}

TEST(SlsFir, BadInputNamesTheField) {
  RobustSynthesisProblem p = DeanProblem(0.1, 1.0);
  p.eps_A = -1.0;
  EXPECT_THAT(SynthesizeSlsFir(p, {}).status().message(), HasSubstr("eps_A"));
  p = DeanProblem(0.1, 1.0);
  SlsFirOptions o;
  o.gamma = 1.0;
  EXPECT_THAT(SynthesizeSlsFir(p, o).status().message(), HasSubstr("gamma"));
  o = SlsFirOptions{};
  o.fir_length = 1;
  EXPECT_THAT(SynthesizeSlsFir(p, o).status().message(), HasSubstr("fir_length"));
  p.B_hat = Mat::Identity(2, 3);
  EXPECT_THAT(SynthesizeSlsFir(p, {}).status().message(), HasSubstr("B_hat"));
  p = DeanProblem(0.1, 0.0);  // Q = 0 is allowed, but not in the equality form
  o = SlsFirOptions{};
  o.formulation = SlsFirFormulation::kEquality;
  EXPECT_THAT(SynthesizeSlsFir(p, o).status().message(), HasSubstr("positive definite"));
}

// The H-infinity bound of the screen against exact norms: h(z) = z^-1 + z^-2 has
// max |1 + e^-jw| = 2 (w = 0); a one-tap FIR's norm is the tap's largest singular value.
TEST(SlsFir, HinfUpperBoundBracketsExactNorms) {
  const std::vector<Mat> scalar = {Mat::Ones(1, 1), Mat::Ones(1, 1)};
  const double b = FirHinfUpperBound(scalar, 1024);
  EXPECT_GE(b, 2.0);
  EXPECT_LT(b, 2.0 + 0.5 * M_PI / 1023 * 3 + 1e-12);
  Mat H(2, 2);
  H << 3, 1, 0, 2;
  const double sigma = Eigen::JacobiSVD<Mat>(H).singularValues()(0);
  const double b1 = FirHinfUpperBound({H}, 64);
  EXPECT_GE(b1, sigma - 1e-12);
  EXPECT_LT(b1, sigma + 0.5 * M_PI / 63 * sigma + 1e-12);
}

// Their test_sls_common_lyapunov: with eps -> 0 the common-Lyapunov gain is the nominal LQR.
TEST(SlsCl, TinyErrorGivesTheNominalLqr) {
  for (SdpLibrary lib : {SdpLibrary::kCsdp, SdpLibrary::kSdpa}) {
    const RobustSynthesisProblem p = DeanProblem(1e-4, 1.0);
    SlsClOptions o;
    o.sdp.library = lib;
    absl::StatusOr<SlsClDesign> d = SynthesizeSlsCommonLyapunov(p, o);
    ASSERT_TRUE(d.ok()) << d.status();
    ASSERT_TRUE(d->outcome.usable) << d->outcome.library_status;
    absl::StatusOr<DareSolution> dare = SolveDare(p.A_hat, p.B_hat, p.Q, p.R);
    // Their tolerance (np.allclose(K, K_nom, atol=1e-6)).
    EXPECT_LT((d->K - dare->K).cwiseAbs().maxCoeff(), 1e-6) << SdpLibraryName(lib);
    // u = K x stabilises: their sign is ours.
    EXPECT_LT(SpectralRadius(p.A_hat + p.B_hat * d->K), 1.0);
  }
}

TEST(SlsCl, HugeErrorIsInfeasible) {
  absl::StatusOr<SlsClDesign> d = SynthesizeSlsCommonLyapunov(DeanProblem(2.0, 10.0), {});
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->outcome.status, SdpStatus::kInfeasible) << d->outcome.library_status;
  EXPECT_FALSE(d->outcome.usable);
}

// Controllers on hand-fed data: the prime on the true system, then transitions of a very
// different system so that the oracle's error bound becomes huge at the first epoch end.
PriorData MakePrime(int length) {
  const Mat A = DeanA();
  PriorData prior;
  prior.X = Mat(length, 3);
  prior.U = Mat(length, 3);
  prior.X_next = Mat(length, 3);
  RandomStream rs(7, 0, kPrimeStream);
  Vec x = Vec::Zero(3), g(3), h(3);
  for (int s = 0; s < length; ++s) {
    rs.Normals(s, &g, kPrimeExcitationSlot);
    rs.Normals(s, &h, kPrimeNoiseSlot);
    const Vec u = -0.5 * x + g;
    const Vec x_next = A * x + u + h;
    prior.X.row(s) = x.transpose();
    prior.U.row(s) = u.transpose();
    prior.X_next.row(s) = x_next.transpose();
    x = x_next;
  }
  prior.design_step = length;
  return prior;
}

template <typename ControllerT, typename ConfigT>
void CheckFallback(const ConfigT& config) {
  absl::StatusOr<ErrorBoundSource> bounds = ErrorBoundSource::Create(
      v1::ErrorBoundParams{}, "error_bound", ErrorOracle(DeanA(), Mat::Identity(3, 3)));
  ASSERT_TRUE(bounds.ok()) << bounds.status();
  ControllerT c(config, *bounds, 3, 3, 10.0 * Mat::Identity(3, 3), Mat::Identity(3, 3));
  c.Reset(RandomStream(1, 0, 99));
  c.Prime(MakePrime(100));
  ASSERT_FALSE(c.failed());
  ASSERT_EQ(c.designs().size(), 1u);
  EXPECT_TRUE(c.designs()[0].outcome.usable);
  EXPECT_EQ(c.designs()[0].step, -1);
  const Mat K_before = c.K();
  // Epoch 0 lasts 10 steps. Feed x_{t+1} = 3 x_t + u_t with large states: the ridge estimate
  // moves to A_hat ~ 3 I, eps_A ~ 2, and the design is infeasible.
  Vec x = 100.0 * Vec::Ones(3), u(3);
  for (int t = 0; t < 10; ++t) {
    c.Act(t, x, &u);
    const Vec x_next = 3.0 * x + u + Vec::Unit(3, t % 3) * 50.0;
    c.Observe(t, x_next);
    x = x_next / x_next.norm() * 100.0;  // keep the magnitudes fixed
  }
  ASSERT_EQ(c.designs().size(), 2u);
  const DesignRecord& r = c.designs()[1];
  EXPECT_EQ(r.step, 9);
  EXPECT_EQ(r.epoch, 1);
  EXPECT_GT(r.eps_A, 0.5);  // beyond ~0.49 no FIR design exists on this system
  EXPECT_EQ(r.outcome.status, SdpStatus::kInfeasible) << r.outcome.library_status;
  EXPECT_FALSE(c.failed());
  EXPECT_EQ(c.K(), K_before);  // the current controller is kept
  EXPECT_EQ(c.counters().fallbacks, 1);
  EXPECT_EQ(c.counters().infeasible_steps, 1);
  EXPECT_EQ(c.counters().solver_calls, 2);
  EXPECT_EQ(c.counters().epochs, 1);
}

TEST(SlsControllers, InfeasibleDesignKeepsTheCurrentController) {
  SlsFirConfig fir;
  fir.schedule.sigma_explore = 0.0;
  CheckFallback<SlsFirController>(fir);
  SlsClConfig cl;
  cl.schedule.sigma_explore = 0.0;
  CheckFallback<SlsClController>(cl);
}

// The prime's design already infeasible (error bounds inflated 100x): no controller at all, the
// trial ends ALGORITHM_FAILED.
TEST(SlsControllers, InfeasiblePrimeDesignFailsTheTrial) {
  v1::ErrorBoundParams p;
  p.set_multiplier(1e3);
  absl::StatusOr<ErrorBoundSource> bounds =
      ErrorBoundSource::Create(p, "error_bound", ErrorOracle(DeanA(), Mat::Identity(3, 3)));
  ASSERT_TRUE(bounds.ok()) << bounds.status();
  SlsFirController c(SlsFirConfig{}, *bounds, 3, 3, 10.0 * Mat::Identity(3, 3),
                     Mat::Identity(3, 3));
  c.Reset(RandomStream(1, 0, 99));
  c.Prime(MakePrime(100));
  EXPECT_TRUE(c.failed());
  ASSERT_EQ(c.designs().size(), 1u);
  EXPECT_EQ(c.designs()[0].outcome.status, SdpStatus::kInfeasible);
  EXPECT_EQ(c.counters().fallbacks, 1);
  // The runner still calls Act once before it reads failed(): a well-formed action, no crash.
  Vec u(3);
  c.Act(0, Vec::Ones(3), &u);
  EXPECT_EQ(u.size(), 3);
  EXPECT_TRUE(u.allFinite());
}

// The FIR controller plays its dynamic realisation: with exploration off, u_t equals the
// closed-form output of (A_k, B_k, C_k, D_k) run on the same states.
TEST(SlsControllers, FirControllerPlaysTheDynamicRealisation) {
  absl::StatusOr<ErrorBoundSource> bounds = ErrorBoundSource::Create(
      v1::ErrorBoundParams{}, "error_bound", ErrorOracle(DeanA(), Mat::Identity(3, 3)));
  ASSERT_TRUE(bounds.ok());
  SlsFirConfig config;
  config.schedule.sigma_explore = 0.0;
  SlsFirController c(config, *bounds, 3, 3, 10.0 * Mat::Identity(3, 3), Mat::Identity(3, 3));
  c.Reset(RandomStream(1, 0, 99));
  c.Prime(MakePrime(100));
  ASSERT_FALSE(c.failed());
  const DynamicController K = c.controller();
  Vec psi = Vec::Zero(K.states()), x(3), u(3);
  for (int t = 0; t < 5; ++t) {  // within epoch 0: no redesign
    x << std::sin(t), std::cos(2.0 * t), 0.5 * t;
    c.Act(t, x, &u);
    const Vec expected = K.C_k * psi + K.D_k * x;
    EXPECT_LT((u - expected).norm(), 1e-12) << t;
    psi = K.A_k * psi + K.B_k * x;
    c.Observe(t, DeanA() * x + u);
  }
}

TEST(SlsControllers, ConfigErrorsNameTheField) {
  v1::SlsFirParams p;
  p.set_fir_length(1);
  EXPECT_THAT(MakeSlsFirConfig(p, "algorithms[3].sls_fir").status().message(),
              HasSubstr("algorithms[3].sls_fir.fir_length"));
  p = v1::SlsFirParams{};
  p.set_gamma(1.5);
  EXPECT_THAT(MakeSlsFirConfig(p, "f").status().message(), HasSubstr("f.gamma"));
  p = v1::SlsFirParams{};
  p.mutable_sdp()->set_tolerance(0.5);
  EXPECT_THAT(MakeSlsFirConfig(p, "f").status().message(), HasSubstr("f.sdp.tolerance"));
  v1::SlsClParams q;
  q.set_tau(0.0);
  EXPECT_THAT(MakeSlsClConfig(q, "g").status().message(), HasSubstr("g.tau"));
  q = v1::SlsClParams{};
  q.set_epoch_multiplier(0);
  EXPECT_THAT(MakeSlsClConfig(q, "g").status().message(), HasSubstr("g.epoch_multiplier"));
  // Defaults are their notebook's.
  absl::StatusOr<SlsFirConfig> d = MakeSlsFirConfig(v1::SlsFirParams{}, "f");
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->synthesis.fir_length, 12);
  EXPECT_EQ(d->synthesis.gamma, 0.98);
  EXPECT_EQ(d->synthesis.alpha, 0.5);
  EXPECT_EQ(d->schedule.epoch_multiplier, 10);
  EXPECT_EQ(d->schedule.sigma_explore, 0.1);
  EXPECT_EQ(d->schedule.reg, 1e-5);
  absl::StatusOr<SlsClConfig> dc = MakeSlsClConfig(v1::SlsClParams{}, "g");
  ASSERT_TRUE(dc.ok());
  EXPECT_EQ(dc->synthesis.tau, 0.999);
}

// experiments/dean2018.toml (its protocol and prime) without its algorithms, at a reduced size
// and the default checkpoints; an empty spec (horizon 0) after a failure reported here.
v1::ExperimentSpec ReducedDean(int64_t trials, int64_t horizon) {
  absl::StatusOr<v1::ExperimentSpec> spec =
      ParseSpecFile(std::string(ALICEBENCH_SOURCE_DIR) + "/experiments/dean2018.toml");
  EXPECT_TRUE(spec.ok()) << spec.status();
  if (!spec.ok()) return {};
  spec->clear_algorithms();
  spec->set_trials(trials);
  spec->set_horizon(horizon);
  spec->clear_checkpoints();
  return *spec;
}

// dean2018 at reduced size with sls_fir (screen on and off, so that SDPs run inside trials),
// sls_fir with bootstrap error bounds, and sls_cl, through the engine's registry: every trial
// bit-identical for 1 and 2 threads, contracts declared, no trial failed.
TEST(SlsSuite, DeterministicAcrossThreadsWithContracts) {
  // Epochs end at 10 and 30: two redesigns after the prime's.
  v1::ExperimentSpec s = ReducedDean(/*trials=*/2, /*horizon=*/40);
  ASSERT_GT(s.horizon(), 0);
  v1::AlgorithmSpec a;
  a.set_label("sls_fir");
  a.mutable_sls_fir();
  *s.add_algorithms() = a;
  a.set_label("sls_fir_sdp");
  a.mutable_sls_fir()->set_screen_inactive_hinf(false);
  *s.add_algorithms() = a;
  a.set_label("sls_fir_bootstrap");
  a.mutable_sls_fir()->mutable_error_bound()->set_mode(v1::ErrorBoundParams::BOOTSTRAP);
  a.mutable_sls_fir()->mutable_error_bound()->set_bootstrap_samples(20);
  *s.add_algorithms() = a;
  a.Clear();
  a.set_label("sls_cl");
  a.mutable_sls_cl();
  *s.add_algorithms() = a;
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(s);
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_TRUE((*e)->algorithms()[0].contract.knows_true_error());
  EXPECT_FALSE((*e)->algorithms()[2].contract.knows_true_error());
  EXPECT_FALSE((*e)->algorithms()[0].contract.knows_a());
  EXPECT_TRUE((*e)->algorithms()[3].contract.knows_true_error());
  RunOptions one, two;
  one.threads = 1;
  two.threads = 2;
  two.block_size = 1;
  const std::vector<TrialResult> r1 = RunExperiment(**e, one), r2 = RunExperiment(**e, two);
  ASSERT_EQ(r1.size(), r2.size());
  std::set<uint64_t> distinct;
  for (size_t i = 0; i < r1.size(); ++i) {
    EXPECT_EQ(r1[i].digest, r2[i].digest) << i;
    EXPECT_EQ(r1[i].outcome, Outcome::kOk) << i;
    EXPECT_EQ(r1[i].counters.back().solver_calls, 3) << i;  // prime + 2 epoch ends
    distinct.insert(r1[i].digest);
  }
  // The screened and the SDP design are the same optimum, but not bit for bit.
  EXPECT_EQ(distinct.size(), r1.size());

  // The status of every solve reaches the design log (--dump-trial's *_designs.csv): one row
  // per solver call, in order (the prime's design at step -1, then the epoch ends), the SDP
  // path where the screen is off and a status the counters agree with.
  for (int alg = 0; alg < 4; ++alg) {
    Controller::DesignLog log;
    const TrialResult r = RunTrial(**e, alg, 1, nullptr, &log);
    EXPECT_EQ(r.digest, r1[static_cast<size_t>(alg) * 2 + 1].digest) << alg;
    ASSERT_FALSE(log.columns.empty()) << alg;
    ASSERT_EQ(static_cast<int64_t>(log.rows.size()), r.counters.back().solver_calls) << alg;
    const auto col = [&](const std::string& name) {
      return std::find(log.columns.begin(), log.columns.end(), name) - log.columns.begin();
    };
    const size_t step = col("step"), status = col("status"), path = col("path");
    ASSERT_LT(path, log.columns.size());
    EXPECT_EQ(log.rows[0][step], "-1") << alg;
    int64_t infeasible = 0;
    for (const auto& row : log.rows) {
      ASSERT_EQ(row.size(), log.columns.size());
      EXPECT_NE(row[status], "CALL_FAILED") << alg;
      if (row[status] == "INFEASIBLE") ++infeasible;
      if (alg == 1) {
        EXPECT_TRUE(absl::StartsWith(row[path], "sdp_")) << row[path];
      }
    }
    EXPECT_EQ(infeasible, r.counters.back().infeasible_steps) << alg;
  }
  // Algorithms without designs keep no log.
  Controller::DesignLog none;
  v1::ExperimentSpec s2 = s;
  s2.clear_algorithms();
  s2.add_algorithms()->set_label("optimal");
  s2.mutable_algorithms(0)->mutable_optimal();
  absl::StatusOr<std::shared_ptr<const Experiment>> e2 = Experiment::Create(s2);
  ASSERT_TRUE(e2.ok()) << e2.status();
  RunTrial(**e2, 0, 0, nullptr, &none);
  EXPECT_TRUE(none.columns.empty());
  EXPECT_TRUE(none.rows.empty());
}

// Through the runner: when the prime's design is infeasible, every trial ends
// ALGORITHM_FAILED at its first step (and counts as worst-ranked from there).
TEST(SlsSuite, InfeasiblePrimeEndsTheTrialAlgorithmFailed) {
  v1::ExperimentSpec s = ReducedDean(/*trials=*/2, /*horizon=*/20);
  ASSERT_GT(s.horizon(), 0);
  v1::AlgorithmSpec a;
  a.set_label("sls_fir_hopeless");
  a.mutable_sls_fir()->mutable_error_bound()->set_multiplier(1e3);
  *s.add_algorithms() = a;
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(s);
  ASSERT_TRUE(e.ok()) << e.status();
  for (const TrialResult& r : RunExperiment(**e)) {
    EXPECT_EQ(r.outcome, Outcome::kAlgorithmFailed);
    EXPECT_EQ(r.failure_step, 1);
  }
}

}  // namespace
}  // namespace alicebench
