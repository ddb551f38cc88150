#include "worker/controllers/dean/dean_protocol.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "worker/model/numpy_random.h"
#include "worker/solvers/riccati.h"

namespace alicebench {
namespace {

// Their notebook's protocol (SPEC section 4).
constexpr double kDefaultQInitScale = 1e-3;  // K_init = dlqr(A, B, 1e-3 I, I)
constexpr int64_t kDefaultPrimeLength = 100;
constexpr double kDefaultExcitation = 1.0;
// Weights come from spec files with ~16 significant digits (as riccati.cc's prechecks).
constexpr double kWeightSymmetryTol = 1e-10;
// A prime is precomputed per trial (L x (2n + m) doubles): cap what one trial may allocate.
constexpr int64_t kMaxPrimeLength = 1'000'000;
// NUMPY_LEGACY draws are made while the spec is validated (the draws replace explicit ones): a
// replay of a published prime (their notebook's is 100 x 6 draws), so a few milliseconds at most.
constexpr int64_t kMaxNumpyPrimeDraws = 1'000'000;

absl::Status CheckMatrix(const v1::Matrix& M, int rows, int cols, const std::string& field) {
  if (static_cast<int>(M.rows()) != rows || static_cast<int>(M.cols()) != cols ||
      M.data_size() != static_cast<int>(M.rows() * M.cols())) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": expected ", rows, "x", cols,
                                                   ", got ", M.rows(), "x", M.cols(), " with ",
                                                   M.data_size(), " entries"));
  }
  for (double v : M.data())
    if (!std::isfinite(v))
      return absl::InvalidArgumentError(absl::StrCat(field, ": non-finite entry"));
  return absl::OkStatus();
}

// Q_init symmetric PSD (pd = false) or R_init symmetric PD (pd = true), named in the error.
absl::Status CheckWeight(const Mat& M, bool pd, const std::string& field) {
  const double scale = std::max(1.0, M.norm());
  const bool symmetric = (M - M.transpose()).norm() <= kWeightSymmetryTol * scale;
  const double min_eig = symmetric ? Eigen::SelfAdjointEigenSolver<Mat>(
                                         0.5 * (M + M.transpose()), Eigen::EigenvaluesOnly)
                                         .eigenvalues()
                                         .minCoeff()
                                   : 0.0;
  if (!symmetric || (pd ? !(min_eig > 0.0) : min_eig < -kWeightSymmetryTol * scale)) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": must be symmetric positive ", pd ? "definite" : "semidefinite"));
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<std::shared_ptr<const PrimePlan>> PrimePlan::Create(const Experiment& e) {
  const v1::ExperimentSpec& spec = e.spec();
  if (!spec.has_protocol()) return std::shared_ptr<const PrimePlan>();
  const v1::DeanProtocol& p = spec.protocol();
  const int n = e.n(), m = e.m();
  std::shared_ptr<PrimePlan> plan(new PrimePlan());

  const v1::PrimeRollout& pr = p.prime();
  plan->length_ = pr.has_length() ? pr.length() : kDefaultPrimeLength;
  if (plan->length_ < 0 || plan->length_ > kMaxPrimeLength) {
    return absl::InvalidArgumentError(absl::StrCat(
        "protocol.prime.length: must be in [0, ", kMaxPrimeLength, "], got ", plan->length_));
  }
  plan->excitation_ = pr.has_excitation() ? pr.excitation() : kDefaultExcitation;
  if (!std::isfinite(plan->excitation_) || plan->excitation_ < 0.0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "protocol.prime.excitation: must be finite and >= 0, got ", plan->excitation_));
  }
  plan->shared_ = pr.seeding() != v1::PrimeRollout::PER_TRIAL;
  plan->continue_ = pr.after() == v1::PrimeRollout::CONTINUE;
  plan->seed_ = pr.has_seed() ? pr.seed() : spec.seed();
  plan->B_ = e.B();
  plan->sigma_ = e.sigma();
  if (pr.has_excitation_draws() != pr.has_noise_draws()) {
    return absl::InvalidArgumentError(
        "protocol.prime: excitation_draws and noise_draws go together");
  }
  if (pr.has_excitation_draws()) {
    if (!plan->shared_) {
      return absl::InvalidArgumentError(
          "protocol.prime.excitation_draws: explicit draws need seeding SHARED");
    }
    const int L = static_cast<int>(plan->length_);
    if (absl::Status st =
            CheckMatrix(pr.excitation_draws(), L, m, "protocol.prime.excitation_draws");
        !st.ok())
      return st;
    if (absl::Status st = CheckMatrix(pr.noise_draws(), L, n, "protocol.prime.noise_draws");
        !st.ok())
      return st;
    plan->excitation_draws_ = FromProto(pr.excitation_draws());
    plan->noise_draws_ = FromProto(pr.noise_draws());
  }
  if (!v1::PrimeRollout::Generator_IsValid(pr.generator())) {
    return absl::InvalidArgumentError(absl::StrCat("protocol.prime.generator: unknown value ",
                                                   static_cast<int>(pr.generator())));
  }
  if (pr.generator() == v1::PrimeRollout::NUMPY_LEGACY) {
    if (pr.has_excitation_draws()) {
      return absl::InvalidArgumentError(
          "protocol.prime.generator: NUMPY_LEGACY draws g_s and h_s itself; give it or "
          "explicit draws, not both");
    }
    if (!plan->shared_) {
      return absl::InvalidArgumentError(
          "protocol.prime.generator: NUMPY_LEGACY replays one shared prime; it needs seeding "
          "SHARED");
    }
    if (!pr.has_seed() || pr.seed() > 0xffffffffULL) {
      return absl::InvalidArgumentError(
          "protocol.prime.seed: NUMPY_LEGACY needs a seed in [0, 2^32) (numpy's RandomState)");
    }
    const int64_t draws = plan->length_ * (n + m);
    if (draws > kMaxNumpyPrimeDraws) {
      return absl::ResourceExhaustedError(absl::StrCat(
          "protocol.prime.length: NUMPY_LEGACY makes length x (n + m) = ", draws,
          " draws while the spec is validated; the limit is ", kMaxNumpyPrimeDraws,
          " (kMaxNumpyPrimeDraws)"));
    }
    // Their AdaptiveMethod.prime(): per step, rng.normal(size=(m,)) for the excitation, then
    // rng.normal(size=(n,)) for the process noise (normal(0, 1) is standard_normal() exactly).
    NumpyRandomState rng(static_cast<uint32_t>(pr.seed()));
    const int L = static_cast<int>(plan->length_);
    plan->excitation_draws_.resize(L, m);
    plan->noise_draws_.resize(L, n);
    for (int s = 0; s < L; ++s) {
      for (int j = 0; j < m; ++j) plan->excitation_draws_(s, j) = rng.StandardNormal();
      for (int i = 0; i < n; ++i) plan->noise_draws_(s, i) = rng.StandardNormal();
    }
  }

  // K_init: explicit, or the LQR design on the true A_0 of each schedule (their set_up_example).
  const bool explicit_gain = p.has_k_init();
  if (explicit_gain && (p.has_q_init() || p.has_r_init())) {
    return absl::InvalidArgumentError(
        "protocol.K_init: give either K_init or the design weights Q_init/R_init, not both");
  }
  Mat K_explicit, Q_init, R_init;
  if (explicit_gain) {
    if (absl::Status st = CheckMatrix(p.k_init(), m, n, "protocol.K_init"); !st.ok()) return st;
    K_explicit = FromProto(p.k_init());
  } else {
    Q_init = kDefaultQInitScale * Mat::Identity(n, n);
    R_init = Mat::Identity(m, m);
    if (p.has_q_init()) {
      if (absl::Status st = CheckMatrix(p.q_init(), n, n, "protocol.Q_init"); !st.ok()) return st;
      Q_init = FromProto(p.q_init());
      if (absl::Status st = CheckWeight(Q_init, false, "protocol.Q_init"); !st.ok()) return st;
    }
    if (p.has_r_init()) {
      if (absl::Status st = CheckMatrix(p.r_init(), m, m, "protocol.R_init"); !st.ok()) return st;
      R_init = FromProto(p.r_init());
      if (absl::Status st = CheckWeight(R_init, true, "protocol.R_init"); !st.ok()) return st;
    }
  }
  for (int d = 0; d < e.dynamics_count(); ++d) {
    const Mat& A0 = e.dynamics(d).A_initial();
    Mat K;
    if (explicit_gain) {
      K = K_explicit;
    } else {
      absl::StatusOr<DareSolution> dare = SolveDare(A0, e.B(), Q_init, R_init);
      if (!dare.ok()) {
        return absl::InvalidArgumentError(absl::StrCat(
            "protocol: no K_init design (LQR of A_0, B, Q_init, R_init",
            d > 0 ? absl::StrCat(" on schedule ", d) : "", "): ", dare.status().message()));
      }
      K = dare->K;
    }
    // Their notebook: assert spectral_radius(A_star + B_star K_init) < 1.
    const double rho = SpectralRadius(A0 + e.B() * K);
    if (!(rho < 1.0)) {
      return absl::InvalidArgumentError(absl::StrCat(
          explicit_gain ? "protocol.K_init" : "protocol", ": K_init does not stabilise A_0",
          d > 0 ? absl::StrCat(" of schedule ", d) : "", " (spectral radius ", rho, ")"));
    }
    plan->A0_.push_back(A0);
    plan->K_init_.push_back(std::move(K));
  }
  if (plan->length_ == 0) return std::shared_ptr<const PrimePlan>();
  return std::shared_ptr<const PrimePlan>(std::move(plan));
}

void PrimePlan::Run(int dynamics, int64_t trial, PriorData* out) const {
  const int n = static_cast<int>(B_.rows()), m = static_cast<int>(B_.cols());
  const Mat& A0 = A0_[dynamics];
  const Mat& K = K_init_[dynamics];
  out->stream = RandomStream(seed_, shared_ ? kSharedPrimeTrial : static_cast<uint64_t>(trial),
                             kPrimeStream);
  out->design_step = static_cast<uint64_t>(length_);
  out->X.resize(length_, n);
  out->U.resize(length_, m);
  out->X_next.resize(length_, n);
  Vec x = Vec::Zero(n), x_next(n), u(m), g(m), h(n);
  for (int64_t s = 0; s < length_; ++s) {
    const uint64_t step = static_cast<uint64_t>(s);
    if (excitation_draws_.size() > 0) {
      g = excitation_draws_.row(s).transpose();
      h = noise_draws_.row(s).transpose();
    } else {
      out->stream.Normals(step, &g, kPrimeExcitationSlot);
      out->stream.Normals(step, &h, kPrimeNoiseSlot);
    }
    // Their prime: inp = K_init x + excitation N(0, I); x_next = A x + B inp + sigma_w N(0, I).
    u.noalias() = K * x;
    u += excitation_ * g;
    x_next.noalias() = A0 * x;
    x_next.noalias() += B_ * u;
    x_next += (sigma_.array() * h.array()).matrix();
    out->X.row(s) = x.transpose();
    out->U.row(s) = u.transpose();
    out->X_next.row(s) = x_next.transpose();
    x.swap(x_next);
  }
}

absl::Status RequirePrime(const Experiment& e, const std::string& field) {
  if (e.prime() == nullptr) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": a Dean baseline needs the Dean protocol with a prime rollout "
               "(protocol.prime.length >= 1)"));
  }
  return absl::OkStatus();
}

absl::StatusOr<ErrorOracle> MakeErrorOracle(const Experiment& e, int algorithm,
                                            const std::string& field) {
  const Dynamics& d = e.dynamics_of(algorithm);
  if (d.time_varying()) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ".error_bound: ORACLE needs a constant A (the true error is not defined when "
               "A_t varies); use BOOTSTRAP"));
  }
  return ErrorOracle(d.A(0), e.B());
}

absl::StatusOr<ErrorBoundSource> MakeErrorBoundSource(const Experiment& e, int algorithm,
                                                      const v1::ErrorBoundParams& p,
                                                      const std::string& field) {
  std::optional<ErrorOracle> oracle;
  if (IsOracle(p)) {
    absl::StatusOr<ErrorOracle> o = MakeErrorOracle(e, algorithm, field);
    if (!o.ok()) return o.status();
    oracle = *std::move(o);
  }
  return ErrorBoundSource::Create(p, absl::StrCat(field, ".error_bound"), std::move(oracle));
}

v1::InformationContract DeanContract(bool oracle_error) {
  v1::InformationContract c;
  c.set_knows_cost(true);
  c.set_knows_k_init(true);
  c.set_knows_true_error(oracle_error);
  return c;
}

DeanAdaptiveController::DeanAdaptiveController(int n, int m, double reg, Mat Q, Mat R)
    : n_(n), m_(m), Q_(std::move(Q)), R_(std::move(R)), data_(n, m, reg), x_t_(n), u_t_(m) {}

void DeanAdaptiveController::Reset(const RandomStream& own) {
  own_ = own;
  data_.Clear();
  has_K_ = false;
  K_ = Mat::Zero(m_, n_);
  epoch_ = 0;
  within_ = 0;
  counters_ = Counters{};
}

void DeanAdaptiveController::Prime(const PriorData& prior) {
  Vec x(n_), u(m_), x_next(n_);
  for (int64_t s = 0; s < prior.length(); ++s) {
    x = prior.X.row(s).transpose();
    u = prior.U.row(s).transpose();
    x_next = prior.X_next.row(s).transpose();
    data_.Add(x, u, x_next);
  }
  // Their prime(): the design on the prime's data (epoch 0 starts; _epoch_idx stays 0).
  OnEpochEnd();
  Redesign(prior.stream, prior.design_step);
}

void DeanAdaptiveController::Act(int64_t t, const Vec& x_t, Vec* u_t) {
  Feedback(t, x_t, u_t);
  Explore(t, u_t);
  x_t_ = x_t;
  u_t_ = *u_t;
}

void DeanAdaptiveController::Observe(int64_t t, const Vec& x_next) {
  // Their step(): record the transition, count it, then test the epoch's end.
  data_.Add(x_t_, u_t_, x_next);
  ++within_;
  if (EpochEnds()) {
    OnEpochEnd();
    Redesign(own_, static_cast<uint64_t>(t));
    ++epoch_;
    within_ = 0;
    ++counters_.epochs;
  }
}

void DeanAdaptiveController::Redesign(const RandomStream& rs, uint64_t step) {
  ++counters_.solver_calls;
  absl::StatusOr<Mat> K = Design(rs, step);
  if (K.ok()) {
    K_ = *std::move(K);
    has_K_ = true;
  } else {
    // Their code raises (and the notebook drops the trial); we keep the current controller and
    // count it. Without any controller the trial ends ALGORITHM_FAILED (failed()).
    ++counters_.fallbacks;
  }
}

}  // namespace alicebench
