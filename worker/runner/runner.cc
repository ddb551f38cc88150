#include "worker/runner/runner.h"

#include <tbb/blocked_range.h>
#include <tbb/info.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <limits>
#include <mutex>

#include "worker/common/clock.h"
#include "worker/controllers/controller.h"
#include "worker/controllers/dean/dean_protocol.h"
#include "worker/experiment/prime.h"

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

bool SameBits(const Vec& a, const Vec& b) {
  return a.size() == b.size() &&
         std::memcmp(a.data(), b.data(), static_cast<size_t>(a.size()) * sizeof(double)) == 0;
}

// One step of the comparator: K* (or K*(A_t)) on the same x_0 and w (pathwise regret, SPEC
// section 2). Returns its cost; *xc becomes x_{t+1}. The one place this arithmetic is written,
// so a shared comparator (SharedBlocks) has the bits of the one Simulate runs itself.
double ComparatorStep(const Dynamics& dyn, const Mat& B, int64_t t, const Vec& w, StepCost& cost,
                      Vec* xc, Vec* xc_next, Vec* uc) {
  uc->noalias() = dyn.ComparatorGain(t).lazyProduct(*xc);
  xc_next->noalias() = dyn.A(t).lazyProduct(*xc);
  xc_next->noalias() += B.lazyProduct(*uc);
  *xc_next += w;
  const double cc = cost(*xc, *uc, *xc_next);
  xc->swap(*xc_next);
  return cc;
}

}  // namespace

// What the algorithms of one trial share (common random numbers, SPEC section 1).
struct SharedTrial {
  Vec x0;
  Mat W;  // column t: w_{t+1}
  // Per dynamics index: the comparator's cumulative cost at every checkpoint, run from x0. Empty
  // when a Dean prime that continues moves the start (each algorithm then runs its own).
  std::vector<std::vector<double>> comparator_cum;
};

namespace {
void DrawShared(const Experiment& e, int64_t trial, SharedTrial* shared);

// SharedDrawCpuNs of this thread.
thread_local int64_t t_shared_draw_cpu_ns = 0;
}  // namespace

int64_t SharedDrawCpuNs() { return t_shared_draw_cpu_ns; }

// Each trial is drawn by its first user (std::call_once: a concurrent user of the same trial
// waits for it, ~60 us), so the algorithms of a block that run side by side leapfrog through its
// trials instead of one waiting for the whole block.
class SharedBlock {
 public:
  SharedBlock(const Experiment& e, int64_t first, int64_t count)
      : e_(e), first_(first), trials_(static_cast<size_t>(count)),
        drawn_(new std::once_flag[static_cast<size_t>(count)]) {}
  bool Holds(int64_t trial) const {
    return trial >= first_ && trial - first_ < static_cast<int64_t>(trials_.size());
  }
  // REQUIRES: Holds(trial).
  const SharedTrial& Trial(int64_t trial) const {
    const size_t i = static_cast<size_t>(trial - first_);
    std::call_once(drawn_[i], [&] {
      const int64_t start = ThreadCpuNs();
      DrawShared(e_, trial, &trials_[i]);
      t_shared_draw_cpu_ns += ThreadCpuNs() - start;
    });
    return trials_[i];
  }

 private:
  const Experiment& e_;
  const int64_t first_;
  mutable std::vector<SharedTrial> trials_;  // trial first_ + i, once drawn_[i] has run
  std::unique_ptr<std::once_flag[]> drawn_;
};

namespace {

// With `shared` (trial `trial`'s SharedTrial), x_0, w and the comparator come from there: the
// same doubles this function would draw and compute.
TrialResult Simulate(const Experiment& e, int algorithm, int64_t trial, Controller& ctrl,
                     std::vector<StepRecord>* record, const SharedTrial* shared = nullptr) {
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
  // The shared comparator, when it started where this one does.
  const std::vector<double>* comparator_cum =
      shared != nullptr && !shared->comparator_cum.empty() && SameBits(shared->x0, xc)
          ? &shared->comparator_cum[static_cast<size_t>(slot.dynamics)]
          : nullptr;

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
      cc = ComparatorStep(dyn, B, t, w, comparator_cost, &xc, &xc_next, &uc);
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
  r.digest = ComputeDigest(r);
  return r;
}

// Draws what the algorithms of `trial` share.
void DrawShared(const Experiment& e, int64_t trial, SharedTrial* shared) {
  const int n = e.n();
  const int64_t T = e.horizon();
  const RandomStream env(e.seed(), static_cast<uint64_t>(trial), kEnvironmentStream);
  shared->x0.resize(n);
  e.DrawInitialState(env, &shared->x0);
  shared->W.resize(n, T);
  Vec w(n);
  for (int64_t t = 0; t < T; ++t) {
    e.DrawDisturbance(env, t + 1, &w);
    shared->W.col(t) = w;
  }
  shared->comparator_cum.clear();
  if (e.prime() != nullptr && e.prime()->continues()) return;
  const std::vector<int64_t>& checkpoints = e.checkpoints();
  Vec xc(n), xc_next(n), uc(e.m());
  StepCost cost(e);
  for (int d = 0; d < e.dynamics_count(); ++d) {
    std::vector<double> cum;
    cum.reserve(checkpoints.size());
    xc = shared->x0;
    double c = 0.0;
    size_t ci = 0;
    for (int64_t t = 0; t < T; ++t) {
      w = shared->W.col(t);
      c += ComparatorStep(e.dynamics(d), e.B(), t, w, cost, &xc, &xc_next, &uc);
      if (ci < checkpoints.size() && checkpoints[ci] == t + 1) {
        cum.push_back(c);
        ++ci;
      }
    }
    shared->comparator_cum.push_back(std::move(cum));
  }
}

}  // namespace

TrialResult RunTrial(const Experiment& e, int algorithm, int64_t trial,
                     std::vector<StepRecord>* record, Controller::DesignLog* designs) {
  std::unique_ptr<Controller> ctrl = e.algorithms()[algorithm].make_controller();
  TrialResult r = Simulate(e, algorithm, trial, *ctrl, record);
  if (designs != nullptr) *designs = ctrl->design_log();
  return r;
}

std::vector<TrialResult> RunBlock(const Experiment& e, int algorithm, int64_t first,
                                  int64_t count, const std::atomic<bool>* cancel,
                                  const SharedBlock* shared) {
  std::vector<TrialResult> out;
  out.reserve(static_cast<size_t>(count));
  std::unique_ptr<Controller> ctrl =
      e.algorithms()[algorithm].make_controller();  // set up once per task
  for (int64_t i = first; i < first + count; ++i) {
    if (cancel != nullptr && cancel->load(std::memory_order_relaxed)) break;
    const SharedTrial* s =
        shared != nullptr && shared->Holds(i) ? &shared->Trial(i) : nullptr;
    out.push_back(Simulate(e, algorithm, i, *ctrl, nullptr, s));
  }
  return out;
}

struct SharedBlocks::Entry {
  Entry(const Experiment& e, int64_t first, int64_t count) : block(e, first, count) {}
  SharedBlock block;
};

SharedBlocks::SharedBlocks(const Experiment& e, size_t keep)
    : e_(e), keep_(std::max<size_t>(1, keep)) {}
SharedBlocks::~SharedBlocks() = default;

std::shared_ptr<const SharedBlock> SharedBlocks::Get(int64_t first, int64_t count) {
  if (count <= 0 || e_.horizon() * e_.n() * count > kMaxSharedBlockDoubles) return nullptr;
  std::shared_ptr<Entry> entry;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (auto it = lru_.begin(); it != lru_.end(); ++it) {
      if (it->first == std::make_pair(first, count)) {
        entry = it->second;
        lru_.splice(lru_.begin(), lru_, it);
        break;
      }
    }
    if (entry == nullptr) {
      entry = std::make_shared<Entry>(e_, first, count);
      lru_.emplace_front(std::make_pair(first, count), entry);
      if (lru_.size() > keep_) lru_.pop_back();  // its users hold their own reference
    }
  }
  return std::shared_ptr<const SharedBlock>(entry, &entry->block);
}

std::vector<TrialResult> RunExperiment(const Experiment& e, const RunOptions& opts) {
  const int algorithms = static_cast<int>(e.algorithms().size());
  const int64_t trials = e.trials();
  const int64_t block = std::max<int64_t>(1, opts.block_size);
  // Block b of every algorithm, then block b + 1, handed out in that order: the algorithms of a
  // block run side by side (on different threads, different algorithms: sls_cl's solves share
  // one lock) and share its draws and comparators (SharedBlocks).
  struct Task {
    int algorithm;
    int64_t first, count;
  };
  std::vector<Task> tasks;
  for (int64_t f = 0; f < trials; f += block)
    for (int a = 0; a < algorithms; ++a) tasks.push_back({a, f, std::min(block, trials - f)});
  SharedBlocks shared(e);

  std::vector<TrialResult> results(static_cast<size_t>(algorithms * trials));
  std::vector<char> present(results.size(), 0);
  std::mutex progress_mu;
  Progress progress;
  progress.total = algorithms * trials;
  progress.done_per_algorithm.assign(algorithms, 0);

  // The loops take their tasks and hand in their results under mu. TBB hands the loops to its
  // threads (spawn) and back to the caller (join) inside libtbb.so, which is not instrumented,
  // so ThreadSanitizer sees neither edge; mu carries both: the caller sets `next` under it after
  // the state above, a loop's last access to that state is under it, and the caller collects
  // the results under it after the join.
  std::mutex mu;
  size_t next;  // the next task to take (guarded by mu)
  {
    std::lock_guard<std::mutex> lock(mu);
    next = 0;
  }
  const int threads = opts.threads > 0 ? opts.threads : tbb::info::default_concurrency();
  tbb::task_arena arena(threads);
  arena.execute([&] {
    // One loop per thread, each taking the next task in order (a FIFO like the service's queue;
    // parallel_for's range splitting would send the threads to distant blocks). The range form
    // with grain 1 and simple_partitioner calls the body once per index, and each of TBB's
    // tasks holds a copy of the body (the index form would read this closure on the caller's
    // stack, before any edge of ours).
    const auto loop = [&](const tbb::blocked_range<int>&) {
      for (;;) {
        size_t k;
        {
          std::lock_guard<std::mutex> lock(mu);
          if (next == tasks.size()) break;
          k = next++;
        }
        const Task& task = tasks[k];
        const std::shared_ptr<const SharedBlock> sb = shared.Get(task.first, task.count);
        std::vector<TrialResult> block_results =
            RunBlock(e, task.algorithm, task.first, task.count, opts.cancel, sb.get());
        const size_t done = block_results.size();
        {
          std::lock_guard<std::mutex> lock(mu);
          for (TrialResult& r : block_results) {
            const size_t slot = static_cast<size_t>(r.algorithm * trials + r.trial);
            present[slot] = 1;
            results[slot] = std::move(r);
          }
        }
        if (opts.progress) {
          std::lock_guard<std::mutex> lock(progress_mu);
          progress.done += static_cast<int64_t>(done);
          progress.done_per_algorithm[task.algorithm] += static_cast<int64_t>(done);
          opts.progress(progress);
        }
      }
    };
    tbb::parallel_for(tbb::blocked_range<int>(0, threads, 1), loop, tbb::simple_partitioner());
  });
  // A cancelled run returns only the trials it finished, still in (algorithm, trial) order.
  std::lock_guard<std::mutex> lock(mu);
  std::vector<TrialResult> out;
  out.reserve(results.size());
  for (size_t i = 0; i < results.size(); ++i)
    if (present[i]) out.push_back(std::move(results[i]));
  return out;
}

}  // namespace alicebench
