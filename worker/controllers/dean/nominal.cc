#include "worker/controllers/dean/nominal.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"
#include "worker/solvers/riccati.h"

namespace alicebench {
namespace {

// Longest epoch multiplier accepted: epochs beyond any horizon (kMaxHorizon = 1e7) are
// pointless, and M 2^i must not overflow for the epochs a horizon can reach.
constexpr int64_t kMaxEpochMultiplier = 10'000'000;

}  // namespace

absl::StatusOr<NominalConfig> MakeNominalConfig(const v1::NominalParams& p,
                                                const std::string& field) {
  NominalConfig c;
  if (p.has_reg()) {
    if (!std::isfinite(p.reg()) || p.reg() <= 0.0)
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".reg"),
                        absl::StrCat("must be finite and > 0, got ", p.reg()));
    c.reg = p.reg();
  }
  if (p.has_sigma_explore()) {
    if (!std::isfinite(p.sigma_explore()) || p.sigma_explore() < 0.0)
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".sigma_explore"),
                        absl::StrCat("must be finite and >= 0, got ", p.sigma_explore()));
    c.sigma_explore = p.sigma_explore();
  }
  if (p.has_epoch_multiplier()) {
    if (p.epoch_multiplier() < 1 || p.epoch_multiplier() > kMaxEpochMultiplier)
      return FieldError(
          absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".epoch_multiplier"),
          absl::StrCat("must be in [1, ", kMaxEpochMultiplier, "], got ", p.epoch_multiplier()));
    c.epoch_multiplier = p.epoch_multiplier();
  }
  c.exponential = p.epoch_schedule() == v1::NominalParams::EXPONENTIAL;
  return c;
}

int64_t NominalEpochLength(const NominalConfig& c, int64_t epoch) {
  if (!c.exponential) return c.epoch_multiplier * (epoch + 1);
  // M 2^i, saturated: once it exceeds any horizon the epoch never ends anyway.
  constexpr int kMaxShift = 40;
  return c.epoch_multiplier << std::min<int64_t>(epoch, kMaxShift);
}

double NominalExploreStddev(const NominalConfig& c, int64_t epoch) {
  const double i = static_cast<double>(epoch);
  // Their _explore_stddev: sigma_explore / (i+1)^(1/3) (linear), sigma_explore / 2^(i/6).
  return c.exponential ? c.sigma_explore / std::pow(2.0, i / 6.0)
                       : c.sigma_explore / std::pow(i + 1.0, 1.0 / 3.0);
}

NominalController::NominalController(const NominalConfig& c, int n, int m, Mat Q, Mat R)
    : DeanAdaptiveController(n, m, c.reg, std::move(Q), std::move(R)), config_(c), noise_(m) {}

absl::StatusOr<Mat> NominalController::Design(const RandomStream&, uint64_t) {
  AB_ASSIGN_OR_RETURN(const RidgeEstimate est, data_.Estimate());
  AB_ASSIGN_OR_RETURN(DareSolution dare, SolveDare(est.A_hat, est.B_hat, Q_, R_));
  return std::move(dare.K);
}

bool NominalController::EpochEnds() const {
  return within_ >= NominalEpochLength(config_, epoch_);
}

void NominalController::Explore(int64_t t, Vec* u_t) {
  const double s = NominalExploreStddev(config_, epoch_);
  if (s == 0.0) return;
  own_.Normals(static_cast<uint64_t>(t), &noise_, kExploreSlot);
  *u_t += s * noise_;
}

}  // namespace alicebench
