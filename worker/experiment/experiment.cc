#include "worker/experiment/experiment.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"
#include "worker/experiment/algorithms.h"
#include "worker/experiment/prime.h"
#include "worker/model/proto_eigen.h"
#include "worker/model/validate.h"
#include "worker/solvers/riccati.h"

namespace alicebench {
namespace {

constexpr double kDefaultDivergenceCap = 1e12;  // SPEC section 2
// A drifting A_t is solved per step (Dynamics, in the job, by Prepare()). Bounds checked at
// validation, before anything is paid (RESOURCE_EXHAUSTED naming the limit):
// - work: drifting steps x n^3 (one DARE per step; at n = 32 one DARE took 28 ms, 0.85 us per
//   n^3 unit, so this cap is about 15 minutes of one core in the worst case);
// - memory: drifting steps x (n^2 + n m) doubles for A_t and K*(A_t).
constexpr int64_t kMaxDriftWork = 1'000'000'000;
constexpr int64_t kMaxDriftBytes = int64_t{1} << 30;

using Piece = Dynamics::Segment;

std::vector<Piece> Pieces(const v1::System& sys, const Mat& A0, int64_t T,
                          const std::string& field) {
  std::vector<Piece> pieces;
  const v1::Schedule& s = sys.schedule();
  const std::string sched = absl::StrCat(field, ".schedule");
  switch (s.kind()) {
    case v1::Schedule::SWITCH:
      pieces.push_back({0, A0, Mat(), absl::StrCat(field, ".A")});
      if (s.switch_time() < T) {
        pieces.push_back(
            {s.switch_time(), FromProto(s.a_switch()), Mat(), absl::StrCat(sched, ".A_switch")});
      }
      if (s.switch_time() == 0) pieces.erase(pieces.begin());
      break;
    case v1::Schedule::DRIFT:
      pieces.push_back({0, A0, FromProto(s.d()), absl::StrCat(sched, ".D")});
      break;
    case v1::Schedule::PIECEWISE:
      for (int i = 0; i < s.segments_size(); ++i) {
        const v1::Segment& seg = s.segments(i);
        const std::string f = absl::StrCat(sched, ".segments[", i, "]");
        pieces.push_back({seg.start(), FromProto(seg.a()), seg.has_d() ? FromProto(seg.d()) : Mat(),
                          absl::StrCat(f, seg.has_d() ? ".D" : ".A")});
      }
      break;
    default:
      pieces.push_back({0, A0, Mat(), absl::StrCat(field, ".A")});
  }
  // A drift that is exactly zero is no drift.
  for (Piece& p : pieces) {
    if (p.D.size() > 0 && p.D.isZero(0.0)) {
      p.D.resize(0, 0);
      p.field = p.field == absl::StrCat(sched, ".D")
                    ? absl::StrCat(field, ".A")
                    : absl::StrCat(p.field.substr(0, p.field.size() - 1), "A");
    }
  }
  return pieces;
}

int64_t PieceEnd(const std::vector<Piece>& pieces, size_t p, int64_t T) {
  return p + 1 < pieces.size() ? pieces[p + 1].start : T;
}

// Schedule: A_t = A_i + (t - start_i) D_i (Exp. 3: A + t D).
Mat PieceA(const Piece& p, int64_t t) {
  if (p.D.size() == 0) return p.A;
  return p.A + static_cast<double>(t - p.start) * p.D;
}

}  // namespace

absl::StatusOr<std::shared_ptr<const Experiment>> Experiment::Create(const v1::ExperimentSpec& spec,
                                                                     bool prepare) {
  AB_RETURN_IF_ERROR(ValidateSpec(spec));
  std::shared_ptr<Experiment> e(new Experiment());
  e->spec_ = spec;
  const Mat A0 = FromProto(spec.system().a());
  e->B_ = FromProto(spec.system().b());
  e->n_ = static_cast<int>(A0.rows());
  e->m_ = static_cast<int>(e->B_.cols());
  e->horizon_ = spec.horizon();
  e->trials_ = spec.trials();
  const int n = e->n_, m = e->m_;
  const int64_t T = e->horizon_;

  const v1::Cost& cost = spec.cost();
  e->convention_ = cost.convention() == v1::Cost::ALICE ? Convention::kAlice : Convention::kDean;
  e->Q_ = cost.has_q() ? FromProto(cost.q()) : Mat(cost.eta() * Mat::Identity(n, n));
  e->R_ = cost.has_r() ? FromProto(cost.r()) : Mat(cost.beta() * Mat::Identity(m, m));

  const v1::Disturbance& dist = spec.disturbance();
  e->noise_kind_ = dist.kind() == v1::Disturbance::KIND_UNSPECIFIED ? v1::Disturbance::GAUSSIAN
                                                                    : dist.kind();
  e->sigma_ = dist.sigma_size() > 0 ? FromProto(dist.sigma()) : Vec(Vec::Zero(n));
  if (e->noise_kind_ == v1::Disturbance::STUDENT_T) {
    e->dof_ = dist.dof();
    e->student_scale_ = std::sqrt((e->dof_ - 2.0) / e->dof_);
  }
  if (e->noise_kind_ == v1::Disturbance::EXPLICIT) e->explicit_w_ = FromProto(dist.sequence());
  const Mat W = e->sigma_.array().square().matrix().asDiagonal();

  const v1::InitialState& x0 = spec.x0();
  if (x0.kind() == v1::InitialState::GAUSSIAN) {
    e->x0_random_ = true;
    e->x0_mean_ = FromProto(x0.mean());
    // P0 = V D V' (PSD) -> L = V sqrt(D): works for singular P0 where Cholesky does not.
    Eigen::SelfAdjointEigenSolver<Mat> es(FromProto(x0.cov()));
    e->x0_factor_ =
        es.eigenvectors() * es.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
  } else {
    e->x0_mean_ = x0.value_size() > 0 ? FromProto(x0.value()) : Vec(Vec::Zero(n));
  }
  e->divergence_cap_ = spec.has_divergence_cap() ? spec.divergence_cap() : kDefaultDivergenceCap;

  // Dynamics: the experiment's, then one per algorithm that brings its own schedule. Only what
  // the spec holds is solved here; the per-step part of a drift waits for Prepare().
  auto make_dynamics = [&](const v1::System& sys, const std::string& field)
      -> absl::StatusOr<Dynamics> {
    Dynamics d;
    d.field_ = field;
    const Mat A_first = sys.has_a() ? FromProto(sys.a()) : A0;
    d.segments_ = Pieces(sys, A_first, T, field);
    const std::vector<Piece>& pieces = d.segments_;
    d.A_initial_ = PieceA(pieces[0], 0);
    int64_t drift_steps = 0;
    for (size_t p = 0; p < pieces.size(); ++p) {
      if (pieces[p].D.size() > 0) drift_steps += PieceEnd(pieces, p, T) - pieces[p].start;
    }
    d.time_varying_ = pieces.size() > 1 || drift_steps > 0;
    const double n3 = static_cast<double>(n) * n * n;
    if (static_cast<double>(drift_steps) * n3 > static_cast<double>(kMaxDriftWork)) {
      return FieldError(absl::StatusCode::kResourceExhausted, absl::StrCat(field, ".schedule"),
                        absl::StrCat("a drifting A_t needs one DARE per step: ", drift_steps,
                                     " steps x n^3 = ", static_cast<double>(drift_steps) * n3,
                                     "; the limit is ", kMaxDriftWork, " (kMaxDriftWork)"));
    }
    const double bytes = static_cast<double>(drift_steps) * (n * n + n * m) * sizeof(double);
    if (bytes > static_cast<double>(kMaxDriftBytes)) {
      return FieldError(absl::StatusCode::kResourceExhausted, absl::StrCat(field, ".schedule"),
                        absl::StrCat("a drifting A_t keeps A_t and K*(A_t) for every step: ",
                                     drift_steps, " steps x (n^2 + n m) doubles = ", bytes,
                                     " bytes; the limit is ", kMaxDriftBytes, " (kMaxDriftBytes)"));
    }
    // The DAREs the spec names: every constant segment, the first and last step of a drifting
    // one (the steps between are solved by Prepare()).
    for (size_t p = 0; p < pieces.size(); ++p) {
      std::vector<int64_t> steps = {pieces[p].start};
      const int64_t last = PieceEnd(pieces, p, T) - 1;
      if (pieces[p].D.size() > 0 && last > pieces[p].start) steps.push_back(last);
      for (const int64_t t : steps) {
        absl::StatusOr<DareSolution> dare = SolveDare(PieceA(pieces[p], t), e->B_, e->Q_, e->R_);
        if (!dare.ok()) {
          return FieldError(
              absl::StatusCode::kInvalidArgument, d.time_varying_ ? pieces[p].field : field,
              absl::StrCat(d.time_varying_ ? absl::StrCat("A_t at t = ", t, ": ") : "",
                           "no LQR comparator: ", dare.status().message()));
        }
        if (p == 0 && t == 0) {
          d.P_star_ = dare->P;
          d.K_star_ = dare->K;
        }
        if (!d.time_varying_) {
          d.A_.push_back(pieces[p].A);
          d.gain_.push_back(dare->K);
        }
      }
    }
    // J* = tr(P W) (DEAN) or tr(P W)/2 (ALICE): the optimal average cost (SPEC section 2).
    d.J_star_ = d.time_varying_ ? std::numeric_limits<double>::quiet_NaN()
                                : (d.P_star_ * W).trace() *
                                      (e->convention_ == Convention::kAlice ? 0.5 : 1.0);
    return d;
  };
  {
    AB_ASSIGN_OR_RETURN(Dynamics d, make_dynamics(spec.system(), "system"));
    e->dynamics_.push_back(std::move(d));
  }

  // Checkpoints (SPEC section 2): every step up to dense_until, then a geometric grid to T.
  const v1::CheckpointGrid& grid = spec.checkpoints();
  if (grid.steps_size() > 0) {
    e->checkpoints_.assign(grid.steps().begin(), grid.steps().end());
  } else {
    const int64_t dense =
        std::min(T, grid.has_dense_until() ? grid.dense_until() : kDefaultDenseCheckpoints);
    const int64_t log_points = grid.has_log_points() ? grid.log_points() : kDefaultLogCheckpoints;
    for (int64_t k = 1; k <= dense; ++k) e->checkpoints_.push_back(k);
    if (dense < T && log_points > 0) {
      const double lo = std::log(static_cast<double>(std::max<int64_t>(dense, 1)));
      const double hi = std::log(static_cast<double>(T));
      for (int64_t j = 1; j <= log_points; ++j) {
        const auto k = static_cast<int64_t>(
            std::llround(std::exp(lo + (hi - lo) * static_cast<double>(j) / log_points)));
        if (k > dense && (e->checkpoints_.empty() || k > e->checkpoints_.back()) && k <= T)
          e->checkpoints_.push_back(k);
      }
    }
  }
  if (e->checkpoints_.empty() || e->checkpoints_.back() != T) e->checkpoints_.push_back(T);

  for (int i = 0; i < spec.algorithms_size(); ++i) {
    const v1::AlgorithmSpec& a = spec.algorithms(i);
    AlgorithmSlot slot;
    slot.label = a.label();
    slot.spec = a;
    slot.contract = ContractFor(a);
    // An entry's own draws come from its label's stream, or from `stream_label`'s when set
    // (common random numbers across variants; docs/engine.md).
    slot.stream_id = StreamIdForLabel(a.stream_label().empty() ? a.label() : a.stream_label());
    if (a.has_system()) {
      v1::System sys = a.system();
      if (!sys.has_b()) *sys.mutable_b() = spec.system().b();
      AB_ASSIGN_OR_RETURN(Dynamics d,
                          make_dynamics(sys, absl::StrCat("algorithms[", i, "].system")));
      e->dynamics_.push_back(std::move(d));
      slot.dynamics = static_cast<int>(e->dynamics_.size() - 1);
    }
    e->algorithms_.push_back(std::move(slot));
  }
  // The Dean protocol (SPEC section 4): validated, K_init designed per schedule.
  AB_ASSIGN_OR_RETURN(e->prime_, PrimePlan::Create(*e));
  // Every algorithm's parameters are checked once, by its factory (worker/experiment/algorithms.h).
  for (int i = 0; i < static_cast<int>(e->algorithms_.size()); ++i) {
    AB_ASSIGN_OR_RETURN(e->algorithms_[i].make_controller, MakeControllerFactory(*e, i));
  }
  if (prepare) AB_RETURN_IF_ERROR(e->Prepare());
  return std::shared_ptr<const Experiment>(std::move(e));
}

absl::Status Experiment::Prepare() const {
  std::call_once(*prepared_, [this] {
    const int64_t T = horizon_;
    for (Dynamics& d : dynamics_) {
      if (!d.time_varying_) continue;
      std::vector<Mat> A, gain;
      std::vector<int32_t> index(static_cast<size_t>(T));
      const std::vector<Piece>& pieces = d.segments_;
      for (size_t p = 0; p < pieces.size(); ++p) {
        const int64_t begin = pieces[p].start, end = PieceEnd(pieces, p, T);
        const bool drifting = pieces[p].D.size() > 0;
        for (int64_t t = begin; t < (drifting ? end : begin + 1); ++t) {
          A.push_back(PieceA(pieces[p], t));
          absl::StatusOr<DareSolution> dare = SolveDare(A.back(), B_, Q_, R_);
          if (!dare.ok()) {
            prepare_status_ = FieldError(
                absl::StatusCode::kInvalidArgument, pieces[p].field,
                absl::StrCat("A_t at t = ", t, ": no LQR comparator: ", dare.status().message()));
            return;
          }
          gain.push_back(dare->K);
          if (drifting) index[static_cast<size_t>(t)] = static_cast<int32_t>(A.size() - 1);
        }
        if (!drifting) {
          std::fill(index.begin() + begin, index.begin() + end, static_cast<int32_t>(A.size() - 1));
        }
      }
      d.A_ = std::move(A);
      d.gain_ = std::move(gain);
      d.index_ = std::move(index);
    }
  });
  return prepare_status_;
}

int Experiment::FindAlgorithm(const std::string& label) const {
  for (size_t i = 0; i < algorithms_.size(); ++i)
    if (algorithms_[i].label == label) return static_cast<int>(i);
  return -1;
}

void Experiment::DrawInitialState(const RandomStream& env, Vec* x) const {
  if (!x0_random_) {
    *x = x0_mean_;
    return;
  }
  env.Normals(0, x);
  *x = x0_mean_ + x0_factor_ * *x;
}

void Experiment::DrawDisturbance(const RandomStream& env, int64_t t, Vec* w) const {
  switch (noise_kind_) {
    case v1::Disturbance::ZERO:
      w->setZero();
      return;
    case v1::Disturbance::EXPLICIT:
      *w = explicit_w_.row(t - 1).transpose();
      return;
    case v1::Disturbance::STUDENT_T:
      env.StudentT(static_cast<uint64_t>(t), dof_, w);
      *w = (w->array() * sigma_.array() * student_scale_).matrix();
      return;
    default:
      env.Normals(static_cast<uint64_t>(t), w);
      *w = (w->array() * sigma_.array()).matrix();
  }
}

}  // namespace alicebench
