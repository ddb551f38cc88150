#include "worker/runner.h"

#include <algorithm>
#include <chrono>
#include <cstring>
#include <limits>
#include <mutex>

#include <tbb/blocked_range.h>
#include <tbb/info.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "worker/controller.h"
#include "worker/dean_protocol.h"

namespace alicebench {
namespace {

// The hot loop works on n, m of a few: coefficient-wise products (lazyProduct) there avoid the
// call overhead of Eigen's general matrix-vector kernel, which dominated a profile of alice_exp1.
constexpr double kInf = std::numeric_limits<double>::infinity();

// The convention's cost of step t (SPEC section 2), given x_t, u_t and x_{t+1}:
//   DEAN:  c_t     = x_t'Q x_t + u_t'R u_t                        (t = 0..T-1)
//   ALICE: f_{t+1} = 1/2 x_{t+1}'Q x_{t+1} + 1/2 u_t'R u_t        (Eq. (3) [ft], t+1 = 1..T)
// so the cumulative cost after k steps sums c_0..c_{k-1}, or f_1..f_k.
class StepCost {
 public:
  explicit StepCost(const Experiment& e)
      : Q_(e.Q()), R_(e.R()), alice_(e.convention() == Convention::kAlice),
        qx_(e.n()), ru_(e.m()) {}
  double operator()(const Vec& x, const Vec& u, const Vec& x_next) {
    const Vec& xs = alice_ ? x_next : x;
    qx_.noalias() = Q_.lazyProduct(xs);
    ru_.noalias() = R_.lazyProduct(u);
    const double c = xs.dot(qx_) + u.dot(ru_);
    return alice_ ? 0.5 * c : c;
  }

 private:
  const Mat& Q_;
  const Mat& R_;
  bool alice_;
  Vec qx_, ru_;
};

// What every algorithm of one trial shares (common random numbers, SPEC section 1): x_0 and the
// disturbances w_1..w_T of the environment's stream, drawn once for all of them, and the
// comparator's cumulative cost at the checkpoints, computed once per (dynamics, start state).
// The values are the same doubles Simulate would draw and compute itself, so sharing changes
// no bit of any result (tested against RunTrial); it saves, per trial and per algorithm after
// the first, the draws (a third of alice_exp1's CPU: Philox, log, sincos) and the comparator.
struct SharedTrial {
  int64_t trial = -1;
  Vec x0;
  Mat W;  // column t: w_{t+1}
  struct Comparator {
    const Dynamics* dynamics = nullptr;
    Vec start;                // its x_0 (after a prime that continues)
    std::vector<double> cum;  // at every checkpoint
  };
  std::vector<Comparator> comparators;
};

// Sharing holds T x n doubles per trial thread; past this (32 MiB) each algorithm draws its own.
constexpr int64_t kMaxSharedNoiseDoubles = int64_t{1} << 22;

bool SameBits(const Vec& a, const Vec& b) {
  return a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), static_cast<size_t>(a.size()) * sizeof(double)) == 0;
}

TrialResult Simulate(const Experiment& e, int algorithm, int64_t trial, Controller& ctrl,
                     std::vector<StepRecord>* record, SharedTrial* shared = nullptr) {
  const AlgorithmSlot& slot = e.algorithms()[algorithm];
  const Dynamics& dyn = e.dynamics_of(algorithm);
  const int n = e.n(), m = e.m();
  const int64_t T = e.horizon();
  const std::vector<int64_t>& checkpoints = e.checkpoints();
  const Mat& B = e.B();
  const double cap = e.divergence_cap();

  TrialResult r;
  r.algorithm = algorithm;
  r.trial = trial;
  const size_t nc = checkpoints.size();
  r.cum_cost.reserve(nc);
  r.cum_comparator_cost.reserve(nc);
  r.x_norm2.reserve(nc);
  r.x_norminf.reserve(nc);
  r.u_norm2.reserve(nc);
  r.counters.reserve(nc);

  // Common random numbers (SPEC section 1): x_0 and w from the environment's stream of this
  // trial, the same for every algorithm and for the comparator; the algorithm's own stream.
  const RandomStream env(e.seed(), static_cast<uint64_t>(trial), kEnvironmentStream);
  const RandomStream own(e.seed(), static_cast<uint64_t>(trial), slot.stream_id);
  Vec x(n), x_next(n), u = Vec::Zero(m), w(n);
  Vec xc(n), xc_next(n), uc(m);
  if (shared != nullptr) {
    x = shared->x0;
  } else {
    e.DrawInitialState(env, &x);
  }
  xc = x;
  ctrl.Reset(own);
  // The Dean protocol's prime rollout (SPEC section 4): before t = 0, counted in no cost; its
  // data go to the controller; the trial then starts from x_0 (or the prime's last state).
  if (const PrimePlan* prime = e.prime(); prime != nullptr) {
    PriorData prior;
    prime->Run(slot.dynamics, trial, &prior);
    ctrl.Prime(prior);
    if (prime->continues() && prior.length() > 0) {
      x = prior.X_next.row(prior.length() - 1).transpose();
      xc = x;
    }
  }
  StepCost cost(e), comparator_cost(e);
  // The comparator of this dynamics and start state, if another algorithm of the trial ran it.
  const std::vector<double>* comparator_cum = nullptr;
  if (shared != nullptr) {
    for (const SharedTrial::Comparator& c : shared->comparators) {
      if (c.dynamics == &dyn && SameBits(c.start, xc)) comparator_cum = &c.cum;
    }
  }
  const Vec xc_start = xc;

  bool alive = true;
  double cum = 0.0, cum_c = 0.0;
  size_t ci = 0;
  for (int64_t t = 0; t < T; ++t) {
    const Mat& A = dyn.A(t);
    if (shared != nullptr) {
      w = shared->W.col(t);
    } else {
      e.DrawDisturbance(env, t + 1, &w);
    }
    double c = 0.0;
    if (alive) {
      ctrl.Act(t, x, &u);
      if (ctrl.failed()) {
        alive = false;
        r.outcome = Outcome::kAlgorithmFailed;
        r.failure_step = t + 1;
      } else {
        // Eq. (1) [x]: x_{t+1} = A_t x_t + B u_t + w_{t+1}
        x_next.noalias() = A.lazyProduct(x);
        x_next.noalias() += B.lazyProduct(u);
        x_next += w;
        c = cost(x, u, x_next);
        cum += c;
        if (!x_next.allFinite() || !std::isfinite(c) || x_next.norm() > cap) {
          alive = false;
          r.outcome = Outcome::kDiverged;
          r.failure_step = t + 1;
        } else {
          ctrl.Observe(t, x_next);
        }
      }
    }
    // The comparator: K* (or K*(A_t)) on the same x_0 and w (pathwise regret, SPEC section 2).
    double cc = 0.0;
    if (comparator_cum == nullptr) {
      uc.noalias() = dyn.ComparatorGain(t).lazyProduct(xc);
      xc_next.noalias() = A.lazyProduct(xc);
      xc_next.noalias() += B.lazyProduct(uc);
      xc_next += w;
      cc = comparator_cost(xc, uc, xc_next);
      cum_c += cc;
    }

    if (record != nullptr) {
      StepRecord s;
      s.t = t;
      s.x.assign(x.data(), x.data() + n);
      s.u.assign(u.data(), u.data() + m);
      s.w.assign(w.data(), w.data() + n);
      s.cost = alive ? c : kInf;
      s.comparator_cost = cc;
      record->push_back(std::move(s));
    }
    if (alive) x.swap(x_next);
    if (comparator_cum == nullptr) xc.swap(xc_next);

    if (ci < nc && checkpoints[ci] == t + 1) {
      r.cum_comparator_cost.push_back(comparator_cum != nullptr ? (*comparator_cum)[ci] : cum_c);
      if (alive) {
        r.cum_cost.push_back(cum);
        r.x_norm2.push_back(x.norm());
        r.x_norminf.push_back(x.lpNorm<Eigen::Infinity>());
        r.u_norm2.push_back(u.norm());
      } else {
        // Failed trials rank worst from their failure step on (SPEC section 2).
        r.cum_cost.push_back(kInf);
        r.x_norm2.push_back(kInf);
        r.x_norminf.push_back(kInf);
        r.u_norm2.push_back(kInf);
      }
      r.counters.push_back(ctrl.counters());
      ++ci;
    }
  }
  if (shared != nullptr && comparator_cum == nullptr) {
    shared->comparators.push_back({&dyn, xc_start, r.cum_comparator_cost});
  }
  r.digest = ComputeDigest(r);
  return r;
}

// Draws what every algorithm of `trial` shares; false when it is too large to hold.
bool DrawShared(const Experiment& e, int64_t trial, SharedTrial* shared) {
  const int64_t T = e.horizon();
  if (T * e.n() > kMaxSharedNoiseDoubles) return false;
  const RandomStream env(e.seed(), static_cast<uint64_t>(trial), kEnvironmentStream);
  shared->trial = trial;
  shared->x0.resize(e.n());
  e.DrawInitialState(env, &shared->x0);
  shared->W.resize(e.n(), T);
  Vec w(e.n());
  for (int64_t t = 0; t < T; ++t) {
    e.DrawDisturbance(env, t + 1, &w);
    shared->W.col(t) = w;
  }
  shared->comparators.clear();
  return true;
}

}  // namespace

TrialResult RunTrial(const Experiment& e, int algorithm, int64_t trial,
                     std::vector<StepRecord>* record, Controller::DesignLog* designs) {
  std::unique_ptr<Controller> ctrl = *MakeController(e, algorithm);  // checked by Create
  TrialResult r = Simulate(e, algorithm, trial, *ctrl, record);
  if (designs != nullptr) *designs = ctrl->design_log();
  return r;
}

std::vector<TrialResult> RunBlock(const Experiment& e, int algorithm, int64_t first,
                                  int64_t count, const std::atomic<bool>* cancel) {
  return RunBlock(e, std::vector<int>{algorithm}, first, count, cancel);
}

std::vector<TrialResult> RunBlock(const Experiment& e, const std::vector<int>& algorithms,
                                  int64_t first, int64_t count, const std::atomic<bool>* cancel) {
  std::vector<TrialResult> out;
  out.reserve(static_cast<size_t>(count) * algorithms.size());
  std::vector<std::unique_ptr<Controller>> ctrls;  // set up once per task
  for (int a : algorithms) ctrls.push_back(*MakeController(e, a));  // checked by Create
  SharedTrial shared;
  for (int64_t i = first; i < first + count; ++i) {
    if (cancel != nullptr && cancel->load(std::memory_order_relaxed)) break;
    SharedTrial* s = DrawShared(e, i, &shared) ? &shared : nullptr;
    for (size_t k = 0; k < algorithms.size(); ++k)
      out.push_back(Simulate(e, algorithms[k], i, *ctrls[k], nullptr, s));
  }
  return out;
}

std::vector<TrialResult> RunExperiment(const Experiment& e, const RunOptions& opts) {
  const int algorithms = static_cast<int>(e.algorithms().size());
  const int64_t trials = e.trials();
  const int64_t block = std::max<int64_t>(1, opts.block_size);
  // A task is a block of trials for every algorithm: each trial's draws and comparator are
  // shared by its algorithms (SharedTrial).
  struct Task {
    int64_t first, count;
  };
  std::vector<Task> tasks;
  for (int64_t f = 0; f < trials; f += block) tasks.push_back({f, std::min(block, trials - f)});
  std::vector<int> all(static_cast<size_t>(algorithms));
  for (int a = 0; a < algorithms; ++a) all[static_cast<size_t>(a)] = a;

  std::vector<TrialResult> results(static_cast<size_t>(algorithms * trials));
  std::vector<char> present(results.size(), 0);
  std::mutex progress_mu;
  Progress progress;
  progress.total = algorithms * trials;
  progress.done_per_algorithm.assign(algorithms, 0);

  const int threads = opts.threads > 0 ? opts.threads : tbb::info::default_concurrency();
  tbb::task_arena arena(threads);
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<size_t>(0, tasks.size(), 1),
                      [&](const tbb::blocked_range<size_t>& range) {
                        for (size_t k = range.begin(); k != range.end(); ++k) {
                          const Task& task = tasks[k];
                          std::vector<TrialResult> block_results =
                              RunBlock(e, all, task.first, task.count, opts.cancel);
                          std::vector<int64_t> done(static_cast<size_t>(algorithms), 0);
                          for (TrialResult& r : block_results) {
                            const size_t slot = static_cast<size_t>(r.algorithm * trials + r.trial);
                            present[slot] = 1;
                            ++done[static_cast<size_t>(r.algorithm)];
                            results[slot] = std::move(r);
                          }
                          if (opts.progress) {
                            std::lock_guard<std::mutex> lock(progress_mu);
                            for (int a = 0; a < algorithms; ++a) {
                              progress.done += done[static_cast<size_t>(a)];
                              progress.done_per_algorithm[static_cast<size_t>(a)] +=
                                  done[static_cast<size_t>(a)];
                            }
                            opts.progress(progress);
                          }
                        }
                      });
  });
  // A cancelled run returns only the trials it finished, still in (algorithm, trial) order.
  std::vector<TrialResult> out;
  out.reserve(results.size());
  for (size_t i = 0; i < results.size(); ++i)
    if (present[i]) out.push_back(std::move(results[i]));
  return out;
}

}  // namespace alicebench
