// Running trials: one at a time, a block for a task, or a whole experiment on a TBB pool.
// Results are bit-identical for any thread count and any split into blocks.
#ifndef ALICEBENCH_WORKER_RUNNER_RUNNER_H_
#define ALICEBENCH_WORKER_RUNNER_RUNNER_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <list>
#include <memory>
#include <mutex>
#include <vector>

#include "worker/controllers/controller.h"
#include "worker/experiment/experiment.h"
#include "worker/model/trial.h"

namespace alicebench {

// One trial of one algorithm (with its comparator run on the same x_0 and w). When `record` is
// given, every step is appended to it (alicebench run --dump-trial).
// REQUIRES: 0 <= algorithm < e.algorithms().size(), 0 <= trial < e.trials().
// When `designs` is given, it receives the controller's design log of the trial
// (Controller::design_log: empty for algorithms without one).
TrialResult RunTrial(const Experiment& e, int algorithm, int64_t trial,
                     std::vector<StepRecord>* record = nullptr,
                     Controller::DesignLog* designs = nullptr);

// The inputs the algorithms of a block of trials share under common random numbers (SPEC
// section 1): per trial, x_0 and w_1..w_T, and the comparator's cumulative costs at the
// checkpoints for every dynamics (when it starts from x_0: not after a Dean prime that
// continues). Drawn once for all algorithms instead of once each (docs/engine.md has the
// measurements).
class SharedBlock;

// The SharedBlocks of an experiment's recent blocks (thread-safe). Each trial of a block is drawn
// by the first task that reaches it (a task of the same block that reaches it meanwhile waits
// for it), and the `keep` most recent blocks stay cached; a task keeps its own reference.
class SharedBlocks {
 public:
  // Tasks are handed out block by block, so only the blocks the threads are on are in use: a
  // few suffice.
  explicit SharedBlocks(const Experiment& e, size_t keep = 4);
  ~SharedBlocks();
  SharedBlocks(const SharedBlocks&) = delete;
  SharedBlocks& operator=(const SharedBlocks&) = delete;
  // Null when the block would hold more than kMaxSharedBlockDoubles (each algorithm then draws
  // its own).
  std::shared_ptr<const SharedBlock> Get(int64_t first, int64_t count);

 private:
  struct Entry;
  const Experiment& e_;
  const size_t keep_;
  std::mutex mu_;
  std::list<std::pair<std::pair<int64_t, int64_t>, std::shared_ptr<Entry>>> lru_;
};
// 2 Mi doubles (16 MiB) per block, so a cache holds at most 64 MiB of draws: alice_exp1's
// blocks of 16 trials take 384 kB.
inline constexpr int64_t kMaxSharedBlockDoubles = int64_t{1} << 21;

// CPU nanoseconds (ThreadCpuNs, worker/common/clock.h) the calling thread has spent drawing
// SharedBlock trials, in all. Whichever task of a block reaches a trial first draws it for every
// algorithm, so a caller that times RunBlock subtracts the difference of this around it to
// charge an algorithm for its own work only.
int64_t SharedDrawCpuNs();

// Trials [first, first + count) of one algorithm, in order, with one controller reused. Stops
// between trials when *cancel becomes true (the trials done so far are returned). With
// `shared` (SharedBlocks::Get of the same or an enclosing block), x_0, w and the comparator
// come from it: the same doubles, so the results are bit-identical to RunTrial's.
std::vector<TrialResult> RunBlock(const Experiment& e, int algorithm, int64_t first,
                                  int64_t count, const std::atomic<bool>* cancel = nullptr,
                                  const SharedBlock* shared = nullptr);

struct Progress {
  int64_t done = 0;
  int64_t total = 0;
  std::vector<int64_t> done_per_algorithm;
};

struct RunOptions {
  int threads = 0;          // 0: every core
  int64_t block_size = 16;  // trials per task
  std::function<void(const Progress&)> progress;  // called from worker threads, serialised
  const std::atomic<bool>* cancel = nullptr;
};

// Every (algorithm, trial) of the experiment, ordered by algorithm then trial.
std::vector<TrialResult> RunExperiment(const Experiment& e, const RunOptions& opts = {});

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_RUNNER_RUNNER_H_
