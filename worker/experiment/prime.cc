#include "worker/experiment/prime.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"
#include "worker/model/numpy_random.h"
#include "worker/model/proto_eigen.h"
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
    return FieldError(absl::StatusCode::kInvalidArgument, field,
                      absl::StrCat("expected ", rows, "x", cols, ", got ", M.rows(), "x", M.cols(),
                                   " with ", M.data_size(), " entries"));
  }
  for (double v : M.data())
    if (!std::isfinite(v))
      return FieldError(absl::StatusCode::kInvalidArgument, field, "non-finite entry");
  return absl::OkStatus();
}

// Q_init symmetric PSD (pd = false) or R_init symmetric PD (pd = true), named in the error.
absl::Status CheckWeight(const Mat& M, bool pd, const std::string& field) {
  const double scale = std::max(1.0, M.norm());
  const bool symmetric = (M - M.transpose()).norm() <= kWeightSymmetryTol * scale;
  const double min_eig = symmetric ? Eigen::SelfAdjointEigenSolver<Mat>(0.5 * (M + M.transpose()),
                                                                        Eigen::EigenvaluesOnly)
                                         .eigenvalues()
                                         .minCoeff()
                                   : 0.0;
  if (!symmetric || (pd ? !(min_eig > 0.0) : min_eig < -kWeightSymmetryTol * scale)) {
    return FieldError(
        absl::StatusCode::kInvalidArgument, field,
        absl::StrCat("must be symmetric positive ", pd ? "definite" : "semidefinite"));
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
    return FieldError(absl::StatusCode::kInvalidArgument, "protocol.prime.length",
                      absl::StrCat("must be in [0, ", kMaxPrimeLength, "], got ", plan->length_));
  }
  plan->excitation_ = pr.has_excitation() ? pr.excitation() : kDefaultExcitation;
  if (!std::isfinite(plan->excitation_) || plan->excitation_ < 0.0) {
    return FieldError(absl::StatusCode::kInvalidArgument, "protocol.prime.excitation",
                      absl::StrCat("must be finite and >= 0, got ", plan->excitation_));
  }
  plan->shared_ = pr.seeding() != v1::PrimeRollout::PER_TRIAL;
  plan->continue_ = pr.after() == v1::PrimeRollout::CONTINUE;
  plan->seed_ = pr.has_seed() ? pr.seed() : spec.seed();
  plan->B_ = e.B();
  plan->sigma_ = e.sigma();
  if (pr.has_excitation_draws() != pr.has_noise_draws()) {
    return FieldError(absl::StatusCode::kInvalidArgument, "protocol.prime",
                      "excitation_draws and noise_draws go together");
  }
  if (pr.has_excitation_draws()) {
    if (!plan->shared_) {
      return FieldError(absl::StatusCode::kInvalidArgument, "protocol.prime.excitation_draws",
                        "explicit draws need seeding SHARED");
    }
    const int L = static_cast<int>(plan->length_);
    AB_RETURN_IF_ERROR(CheckMatrix(pr.excitation_draws(), L, m, "protocol.prime.excitation_draws"));
    AB_RETURN_IF_ERROR(CheckMatrix(pr.noise_draws(), L, n, "protocol.prime.noise_draws"));
    plan->excitation_draws_ = FromProto(pr.excitation_draws());
    plan->noise_draws_ = FromProto(pr.noise_draws());
  }
  if (!v1::PrimeRollout::Generator_IsValid(pr.generator())) {
    return FieldError(absl::StatusCode::kInvalidArgument, "protocol.prime.generator",
                      absl::StrCat("unknown value ", static_cast<int>(pr.generator())));
  }
  if (pr.generator() == v1::PrimeRollout::NUMPY_LEGACY) {
    if (pr.has_excitation_draws()) {
      return FieldError(
          absl::StatusCode::kInvalidArgument, "protocol.prime.generator",
          "NUMPY_LEGACY draws g_s and h_s itself; give it or explicit draws, not both");
    }
    if (!plan->shared_) {
      return FieldError(absl::StatusCode::kInvalidArgument, "protocol.prime.generator",
                        "NUMPY_LEGACY replays one shared prime; it needs seeding SHARED");
    }
    if (!pr.has_seed() || pr.seed() > 0xffffffffULL) {
      return FieldError(absl::StatusCode::kInvalidArgument, "protocol.prime.seed",
                        "NUMPY_LEGACY needs a seed in [0, 2^32) (numpy's RandomState)");
    }
    const int64_t draws = plan->length_ * (n + m);
    if (draws > kMaxNumpyPrimeDraws) {
      return FieldError(absl::StatusCode::kResourceExhausted, "protocol.prime.length",
                        absl::StrCat("NUMPY_LEGACY makes length x (n + m) = ", draws,
                                     " draws while the spec is validated; the limit is ",
                                     kMaxNumpyPrimeDraws, " (kMaxNumpyPrimeDraws)"));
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
    return FieldError(absl::StatusCode::kInvalidArgument, "protocol.K_init",
                      "give either K_init or the design weights Q_init/R_init, not both");
  }
  Mat K_explicit, Q_init, R_init;
  if (explicit_gain) {
    AB_RETURN_IF_ERROR(CheckMatrix(p.k_init(), m, n, "protocol.K_init"));
    K_explicit = FromProto(p.k_init());
  } else {
    Q_init = kDefaultQInitScale * Mat::Identity(n, n);
    R_init = Mat::Identity(m, m);
    if (p.has_q_init()) {
      AB_RETURN_IF_ERROR(CheckMatrix(p.q_init(), n, n, "protocol.Q_init"));
      Q_init = FromProto(p.q_init());
      AB_RETURN_IF_ERROR(CheckWeight(Q_init, false, "protocol.Q_init"));
    }
    if (p.has_r_init()) {
      AB_RETURN_IF_ERROR(CheckMatrix(p.r_init(), m, m, "protocol.R_init"));
      R_init = FromProto(p.r_init());
      AB_RETURN_IF_ERROR(CheckWeight(R_init, true, "protocol.R_init"));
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
        return FieldError(absl::StatusCode::kInvalidArgument, "protocol",
                          absl::StrCat("no K_init design (LQR of A_0, B, Q_init, R_init",
                                       d > 0 ? absl::StrCat(" on schedule ", d) : "",
                                       "): ", dare.status().message()));
      }
      K = dare->K;
    }
    // Their notebook: assert spectral_radius(A_star + B_star K_init) < 1.
    const double rho = SpectralRadius(A0 + e.B() * K);
    if (!(rho < 1.0)) {
      return FieldError(absl::StatusCode::kInvalidArgument,
                        explicit_gain ? "protocol.K_init" : "protocol",
                        absl::StrCat("K_init does not stabilise A_0",
                                     d > 0 ? absl::StrCat(" of schedule ", d) : "",
                                     " (spectral radius ", rho, ")"));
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
  out->stream =
      RandomStream(seed_, shared_ ? kSharedPrimeTrial : static_cast<uint64_t>(trial), kPrimeStream);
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

}  // namespace alicebench
