// Running trials: one at a time, a block for a task, or a whole experiment on a TBB pool.
// Results are bit-identical for any thread count and any split into blocks.
#ifndef ALICEBENCH_WORKER_RUNNER_H_
#define ALICEBENCH_WORKER_RUNNER_H_

#include <atomic>
#include <cstdint>
#include <functional>
#include <vector>

#include "worker/controller.h"
#include "worker/experiment.h"
#include "worker/trial.h"

namespace alicebench {

// One trial of one algorithm (with its comparator run on the same x_0 and w). When `record` is
// given, every step is appended to it (alicebench run --dump-trial).
// REQUIRES: 0 <= algorithm < e.algorithms().size(), 0 <= trial < e.trials().
// When `designs` is given, it receives the controller's design log of the trial
// (Controller::design_log: empty for algorithms without one).
TrialResult RunTrial(const Experiment& e, int algorithm, int64_t trial,
                     std::vector<StepRecord>* record = nullptr,
                     Controller::DesignLog* designs = nullptr);

// Trials [first, first + count) of one algorithm, in order, with one controller reused. Stops
// between trials when *cancel becomes true (the trials done so far are returned).
std::vector<TrialResult> RunBlock(const Experiment& e, int algorithm, int64_t first,
                                  int64_t count, const std::atomic<bool>* cancel = nullptr);
// The same trials for several algorithms (indices, no repeats): trial by trial, each trial's
// x_0 and disturbances drawn once and its comparator run once per dynamics for all of them
// (common random numbers: the results are bit-identical to one RunBlock per algorithm, or to
// RunTrial). Ordered by trial, then as `algorithms`. A cancel stops between trials, so every
// algorithm has the same trials.
std::vector<TrialResult> RunBlock(const Experiment& e, const std::vector<int>& algorithms,
                                  int64_t first, int64_t count,
                                  const std::atomic<bool>* cancel = nullptr);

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

#endif  // ALICEBENCH_WORKER_RUNNER_H_
