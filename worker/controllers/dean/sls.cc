#include "worker/controllers/dean/sls.h"

#include <string>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

// Longest FIR accepted: the equality-form SDP has ~ (n F)^2 / 2 Gram entries; beyond 64 taps a
// design would take seconds and their code never goes past 15.
constexpr int64_t kMaxFirLength = 64;
// Loosest SDP tolerance accepted: beyond 1e-2 "optimal" means little.
constexpr double kMaxSdpTolerance = 1e-2;
constexpr int64_t kMaxSdpIterations = 1000;

absl::StatusOr<NominalConfig> ScheduleConfig(double reg, bool has_reg, double sigma, bool has_sigma,
                                             int64_t multiplier, bool has_multiplier,
                                             v1::NominalParams::EpochSchedule schedule,
                                             const std::string& field) {
  v1::NominalParams np;
  if (has_reg) np.set_reg(reg);
  if (has_sigma) np.set_sigma_explore(sigma);
  if (has_multiplier) np.set_epoch_multiplier(multiplier);
  np.set_epoch_schedule(schedule);
  return MakeNominalConfig(np, field);
}

absl::StatusOr<SdpOptions> MakeSdpOptions(const v1::SdpSettings& p, const std::string& field) {
  SdpOptions o;
  o.library = p.library() == v1::SdpSettings::SDPA ? SdpLibrary::kSdpa : SdpLibrary::kCsdp;
  if (p.has_tolerance()) {
    if (!(p.tolerance() > 0.0 && p.tolerance() <= kMaxSdpTolerance)) {
      return FieldError(
          absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".tolerance"),
          absl::StrCat("must be in (0, ", kMaxSdpTolerance, "], got ", p.tolerance()));
    }
    o.tolerance = p.tolerance();
  }
  if (p.has_max_iterations()) {
    if (p.max_iterations() < 1 || p.max_iterations() > kMaxSdpIterations) {
      return FieldError(
          absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".max_iterations"),
          absl::StrCat("must be in [1, ", kMaxSdpIterations, "], got ", p.max_iterations()));
    }
    o.max_iterations = static_cast<int>(p.max_iterations());
  }
  return o;
}

absl::Status OpenUnit(double v, const std::string& name) {
  if (!(v > 0.0 && v < 1.0)) {
    return FieldError(absl::StatusCode::kInvalidArgument, name,
                      absl::StrCat("must be in (0, 1), got ", v));
  }
  return absl::OkStatus();
}

absl::Status NotUsable(const char* name, const DesignOutcome& o) {
  return absl::FailedPreconditionError(
      absl::StrCat(name, ": design ended ", SdpStatusName(o.status), " (", o.library_status, ")"));
}

}  // namespace

Controller::DesignLog DesignLogOf(const std::vector<DesignRecord>& records) {
  Controller::DesignLog log;
  log.columns = {"step", "epoch",  "eps_A",      "eps_B",   "status",        "library_status",
                 "path", "usable", "iterations", "seconds", "num_variables", "error"};
  for (const DesignRecord& r : records) {
    const DesignOutcome& o = r.outcome;
    log.rows.push_back(
        {absl::StrCat(r.step), absl::StrCat(r.epoch), absl::StrFormat("%.17g", r.eps_A),
         absl::StrFormat("%.17g", r.eps_B), r.call_failed ? "CALL_FAILED" : SdpStatusName(o.status),
         r.call_failed ? "" : o.library_status, r.call_failed ? "" : o.path,
         (!r.call_failed && o.usable) ? "1" : "0", absl::StrCat(r.call_failed ? 0 : o.iterations),
         absl::StrFormat("%.6g", r.call_failed ? 0.0 : o.seconds),
         absl::StrCat(r.call_failed ? 0 : o.num_variables), r.error});
  }
  return log;
}

absl::StatusOr<SlsFirConfig> MakeSlsFirConfig(const v1::SlsFirParams& p, const std::string& field) {
  SlsFirConfig c;
  AB_ASSIGN_OR_RETURN(
      c.schedule,
      ScheduleConfig(p.reg(), p.has_reg(), p.sigma_explore(), p.has_sigma_explore(),
                     p.epoch_multiplier(), p.has_epoch_multiplier(), p.epoch_schedule(), field));
  if (p.has_fir_length()) {
    if (p.fir_length() < 2 || p.fir_length() > kMaxFirLength) {
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".fir_length"),
                        absl::StrCat("must be in [2, ", kMaxFirLength, "], got ", p.fir_length()));
    }
    c.synthesis.fir_length = static_cast<int>(p.fir_length());
  }
  if (p.has_gamma()) {
    AB_RETURN_IF_ERROR(OpenUnit(p.gamma(), field + ".gamma"));
    c.synthesis.gamma = p.gamma();
  }
  if (p.has_alpha()) {
    AB_RETURN_IF_ERROR(OpenUnit(p.alpha(), field + ".alpha"));
    c.synthesis.alpha = p.alpha();
  }
  if (p.has_screen_inactive_hinf()) c.synthesis.screen_inactive_hinf = p.screen_inactive_hinf();
  AB_ASSIGN_OR_RETURN(c.synthesis.sdp, MakeSdpOptions(p.sdp(), field + ".sdp"));
  return c;
}

absl::StatusOr<SlsClConfig> MakeSlsClConfig(const v1::SlsClParams& p, const std::string& field) {
  SlsClConfig c;
  AB_ASSIGN_OR_RETURN(
      c.schedule,
      ScheduleConfig(p.reg(), p.has_reg(), p.sigma_explore(), p.has_sigma_explore(),
                     p.epoch_multiplier(), p.has_epoch_multiplier(), p.epoch_schedule(), field));
  if (p.has_tau()) {
    if (!(p.tau() > 0.0 && p.tau() <= 1.0)) {
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(field, ".tau"),
                        absl::StrCat("must be in (0, 1], got ", p.tau()));
    }
    c.synthesis.tau = p.tau();
  }
  AB_ASSIGN_OR_RETURN(c.synthesis.sdp, MakeSdpOptions(p.sdp(), field + ".sdp"));
  return c;
}

SlsController::SlsController(const NominalConfig& schedule, ErrorBoundSource bounds, int n, int m,
                             Mat Q, Mat R)
    : DeanBoundedController(n, m, schedule.reg, std::move(bounds), std::move(Q), std::move(R)),
      schedule_(schedule),
      noise_(m) {}

void SlsController::Reset(const RandomStream& own) {
  DeanAdaptiveController::Reset(own);
  designs_.clear();
}

absl::StatusOr<Mat> SlsController::Design(const RandomStream& rs, uint64_t step) {
  const int64_t at = has_K_ || epoch_ > 0 || within_ > 0 ? static_cast<int64_t>(step) : -1;
  absl::StatusOr<BoundedEstimate> be = EstimateWithBounds(rs, step, /*spectral=*/true);
  if (!be.ok()) {
    Record(be.status(), at, {});
    return be.status();
  }
  const ErrorBounds& eb = be->bounds;
  const RobustSynthesisProblem problem{
      be->estimate.A_hat, be->estimate.B_hat, Q_, R_, eb.eps_A, eb.eps_B};
  return Synthesize(problem, at, eb);
}

void SlsController::Record(const absl::StatusOr<DesignOutcome>& outcome, int64_t at,
                           const ErrorBounds& eb) {
  DesignRecord r;
  r.step = at;
  r.epoch = at < 0 ? 0 : epoch_ + 1;  // an epoch-end design starts the next epoch
  r.eps_A = eb.eps_A;
  r.eps_B = eb.eps_B;
  if (!outcome.ok()) {
    r.call_failed = true;
    r.error = std::string(outcome.status().message());
  } else {
    r.outcome = *outcome;
    if (r.outcome.status == SdpStatus::kInfeasible) ++counters_.infeasible_steps;
    if (r.outcome.status == SdpStatus::kIterationLimit) ++counters_.max_iter_steps;
  }
  designs_.push_back(std::move(r));
}

bool SlsController::EpochEnds() const { return within_ >= NominalEpochLength(schedule_, epoch_); }

void SlsController::Explore(int64_t t, Vec* u_t) {
  const double s = NominalExploreStddev(schedule_, epoch_);
  if (s == 0.0) return;
  own_.Normals(static_cast<uint64_t>(t), &noise_, kExploreSlot);
  *u_t += s * noise_;
}

SlsFirController::SlsFirController(const SlsFirConfig& config, ErrorBoundSource bounds, int n,
                                   int m, Mat Q, Mat R)
    : SlsController(config.schedule, std::move(bounds), n, m, std::move(Q), std::move(R)),
      synthesis_(config.synthesis) {}

void SlsFirController::Reset(const RandomStream& own) {
  SlsController::Reset(own);
  controller_ = DynamicController{};
  psi_.setZero(0);
}

absl::StatusOr<Mat> SlsFirController::Synthesize(const RobustSynthesisProblem& problem, int64_t at,
                                                 const ErrorBounds& eb) {
  absl::StatusOr<SlsFirDesign> d = SynthesizeSlsFir(problem, synthesis_);
  Record(d.ok() ? absl::StatusOr<DesignOutcome>(d->outcome) : d.status(), at, eb);
  AB_RETURN_IF_ERROR(d.status());
  if (!d->outcome.usable) return NotUsable("sls_fir", d->outcome);
  controller_ = RealizeFirController(d->Phi_x, d->Phi_u);
  if (psi_.size() != controller_.states()) psi_ = Vec::Zero(controller_.states());
  psi_next_.resize(controller_.states());
  return controller_.D_k;
}

void SlsFirController::Feedback(int64_t, const Vec& x_t, Vec* u_t) {
  if (controller_.D_k.size() == 0) {  // no design yet (failed(): the runner ends the trial)
    u_t->setZero(m_);
    return;
  }
  u_t->noalias() = controller_.C_k * psi_;
  u_t->noalias() += controller_.D_k * x_t;
  psi_next_.noalias() = controller_.A_k * psi_;
  psi_next_.noalias() += controller_.B_k * x_t;
  psi_.swap(psi_next_);
}

SlsClController::SlsClController(const SlsClConfig& config, ErrorBoundSource bounds, int n, int m,
                                 Mat Q, Mat R)
    : SlsController(config.schedule, std::move(bounds), n, m, std::move(Q), std::move(R)),
      synthesis_(config.synthesis) {}

absl::StatusOr<Mat> SlsClController::Synthesize(const RobustSynthesisProblem& problem, int64_t at,
                                                const ErrorBounds& eb) {
  absl::StatusOr<SlsClDesign> d = SynthesizeSlsCommonLyapunov(problem, synthesis_);
  Record(d.ok() ? absl::StatusOr<DesignOutcome>(d->outcome) : d.status(), at, eb);
  AB_RETURN_IF_ERROR(d.status());
  if (!d->outcome.usable) return NotUsable("sls_cl", d->outcome);
  return std::move(d->K);  // u = K x, their sign (see the file comment of sls_synthesis.h)
}

}  // namespace alicebench
