#include "worker/experiment.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "worker/controller.h"
#include "worker/dean_protocol.h"
#include "worker/riccati.h"
#include "worker/spec_io.h"

namespace alicebench {
namespace {

constexpr double kDefaultDivergenceCap = 1e12;  // SPEC section 2
constexpr int64_t kDefaultDenseCheckpoints = 2000;
constexpr int64_t kDefaultLogCheckpoints = 200;
// A drifting A_t is precomputed per step (A_t and its DARE gain): cap the memory that takes.
constexpr int64_t kMaxDriftSteps = 1'000'000;

// The piecewise-affine form of a schedule: A_t = A_i + (t - start_i) D_i on segment i.
struct Piece {
  int64_t start;
  Mat A;
  Mat D;  // empty: no drift
};

std::vector<Piece> Pieces(const v1::System& sys, const Mat& A0, int64_t T) {
  std::vector<Piece> pieces;
  const v1::Schedule& s = sys.schedule();
  switch (s.kind()) {
    case v1::Schedule::SWITCH:
      pieces.push_back({0, A0, Mat()});
      if (s.switch_time() < T) pieces.push_back({s.switch_time(), FromProto(s.a_switch()), Mat()});
      if (s.switch_time() == 0) pieces.erase(pieces.begin());
      break;
    case v1::Schedule::DRIFT:
      pieces.push_back({0, A0, FromProto(s.d())});
      break;
    case v1::Schedule::PIECEWISE:
      for (const v1::Segment& seg : s.segments()) {
        pieces.push_back({seg.start(), FromProto(seg.a()),
                          seg.has_d() ? FromProto(seg.d()) : Mat()});
      }
      break;
    default:
      pieces.push_back({0, A0, Mat()});
  }
  // A drift that is exactly zero is no drift.
  for (Piece& p : pieces)
    if (p.D.size() > 0 && p.D.isZero(0.0)) p.D.resize(0, 0);
  return pieces;
}

}  // namespace

absl::StatusOr<std::shared_ptr<const Experiment>> Experiment::Create(
    const v1::ExperimentSpec& spec) {
  if (absl::Status st = ValidateSpec(spec); !st.ok()) return st;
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

  // Dynamics: the experiment's, then one per algorithm that brings its own schedule.
  auto make_dynamics = [&](const v1::System& sys, const std::string& field)
      -> absl::StatusOr<Dynamics> {
    Dynamics d;
    const Mat A_first = sys.has_a() ? FromProto(sys.a()) : A0;
    std::vector<Piece> pieces = Pieces(sys, A_first, T);
    const bool drifting = std::any_of(pieces.begin(), pieces.end(),
                                      [](const Piece& p) { return p.D.size() > 0; });
    d.time_varying_ = pieces.size() > 1 || drifting;
    if (drifting && T > kMaxDriftSteps) {
      return absl::ResourceExhaustedError(absl::StrCat(
          field, ".schedule: a drifting A_t is precomputed per step; horizon above ",
          kMaxDriftSteps, " is refused"));
    }
    auto add = [&](const Mat& A, int64_t t) -> absl::Status {
      absl::StatusOr<DareSolution> dare = SolveDare(A, e->B_, e->Q_, e->R_);
      if (!dare.ok()) {
        return absl::InvalidArgumentError(absl::StrCat(
            field, d.time_varying_ ? absl::StrCat(" (A_t at t = ", t, ")") : "",
            ": no LQR comparator: ", dare.status().message()));
      }
      if (d.A_.empty()) {
        d.P_star_ = dare->P;
        d.K_star_ = dare->K;
      }
      d.A_.push_back(A);
      d.gain_.push_back(dare->K);
      return absl::OkStatus();
    };
    if (!d.time_varying_) {
      if (absl::Status st = add(pieces[0].A, 0); !st.ok()) return st;
    } else {
      d.index_.resize(T);
      for (size_t p = 0; p < pieces.size(); ++p) {
        const int64_t begin = pieces[p].start;
        const int64_t end = p + 1 < pieces.size() ? pieces[p + 1].start : T;
        if (pieces[p].D.size() == 0) {
          if (absl::Status st = add(pieces[p].A, begin); !st.ok()) return st;
          std::fill(d.index_.begin() + begin, d.index_.begin() + end,
                    static_cast<int32_t>(d.A_.size() - 1));
        } else {
          for (int64_t t = begin; t < end; ++t) {
            // Schedule: A_t = A_i + (t - start_i) D_i (Exp. 3: A + t D).
            const Mat A_t = pieces[p].A + static_cast<double>(t - begin) * pieces[p].D;
            if (absl::Status st = add(A_t, t); !st.ok()) return st;
            d.index_[t] = static_cast<int32_t>(d.A_.size() - 1);
          }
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
    absl::StatusOr<Dynamics> d = make_dynamics(spec.system(), "system");
    if (!d.ok()) return d.status();
    e->dynamics_.push_back(*std::move(d));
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
    slot.stream_id = StreamIdForLabel(a.label());
    if (a.has_system()) {
      v1::System sys = a.system();
      if (!sys.has_b()) *sys.mutable_b() = spec.system().b();
      absl::StatusOr<Dynamics> d = make_dynamics(sys, absl::StrCat("algorithms[", i, "].system"));
      if (!d.ok()) return d.status();
      e->dynamics_.push_back(*std::move(d));
      slot.dynamics = static_cast<int>(e->dynamics_.size() - 1);
    }
    e->algorithms_.push_back(std::move(slot));
  }
  // The Dean protocol (SPEC section 4): validated, K_init designed per schedule.
  if (absl::StatusOr<std::shared_ptr<const PrimePlan>> prime = PrimePlan::Create(*e); prime.ok())
    e->prime_ = *std::move(prime);
  else
    return prime.status();
  // Every algorithm's parameters are checked by building its controller once.
  for (int i = 0; i < static_cast<int>(e->algorithms_.size()); ++i) {
    absl::StatusOr<std::unique_ptr<Controller>> c = MakeController(*e, i);
    if (!c.ok()) return c.status();
  }
  return std::shared_ptr<const Experiment>(std::move(e));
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
