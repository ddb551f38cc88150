// One trial of one algorithm: the result record every other part of alicebench consumes.
#ifndef ALICEBENCH_WORKER_MODEL_TRIAL_H_
#define ALICEBENCH_WORKER_MODEL_TRIAL_H_

#include <cstdint>
#include <string>
#include <vector>

namespace alicebench {

class Experiment;

// Trial outcomes are data, not errors (SPEC section 2).
enum class Outcome : int {
  kOk = 0,
  kDiverged = 1,         // non-finite state, or ||x||_2 above the divergence cap
  kAlgorithmFailed = 2,  // e.g. no feasible design and no fallback
};
const char* OutcomeName(Outcome o);

// Cumulative counters an algorithm reports; stored at every checkpoint.
struct Counters {
  int64_t solver_calls = 0;
  int64_t infeasible_steps = 0;  // Alice: no K met the constraint; closest-to-feasible taken
  int64_t max_iter_steps = 0;    // a solver hit its iteration cap
  int64_t deadband_steps = 0;    // Alice: ||x_t|| <= 3 gamma ||sigma||
  int64_t fallbacks = 0;         // a design failed and the previous controller was kept
  int64_t epochs = 0;
  bool operator==(const Counters&) const = default;
};

// Series at the experiment's checkpoints k (after k steps, 1 <= k <= T), all of equal length.
// From the failure step on (failure_step >= 0), cumulative costs and norms are +inf, so the trial
// ranks worst in every quantile (SPEC section 2).
struct TrialResult {
  int algorithm = 0;      // index into Experiment::algorithms()
  int64_t trial = 0;      // trial index 0..trials-1: the seed of its random streams
  Outcome outcome = Outcome::kOk;
  int64_t failure_step = -1;  // the step k at which the trial ended, or -1
  std::vector<double> cum_cost;             // sum of the convention's per-step costs
  std::vector<double> cum_comparator_cost;  // the same for K* (or the tracking oracle), same w
  std::vector<double> x_norm2;              // ||x_k||_2
  std::vector<double> x_norminf;            // ||x_k||_inf
  std::vector<double> u_norm2;              // ||u_{k-1}||_2
  std::vector<Counters> counters;           // cumulative, at each checkpoint
  uint64_t digest = 0;                      // ComputeDigest: over all of the above, bit-exact
};

// The full per-step record of one trial (alicebench run --dump-trial).
struct StepRecord {
  int64_t t = 0;
  std::vector<double> x;  // x_t
  std::vector<double> u;  // u_t
  std::vector<double> w;  // w_{t+1}
  double cost = 0.0;             // the convention's cost attributed to step t
  double comparator_cost = 0.0;  // the same for the comparator
};

// Digest over the series (bit patterns of every double, counters, outcome): FNV-1a over
// 64-bit words with a splitmix64 finaliser.
uint64_t ComputeDigest(const TrialResult& r);

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_MODEL_TRIAL_H_
