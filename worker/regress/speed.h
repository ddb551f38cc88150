// The speed tier of one cell's verdict (issue 13, tier 3): did the algorithm get faster or
// slower between a baseline run and a candidate run?
//
// Input, per run: for every block (task: a trial range, the same ranges in both runs) the CPU
// seconds the engine spent in the cell's algorithm and in the reference arm of the same block.
// Per block the ratio r = cpu_algorithm / cpu_reference; a machine that is uniformly faster or
// slower (another host, a loaded neighbour during that block) scales both and cancels. Then, on
// the log scale (a slowdown by a factor f is the shift log f wherever the run was measured):
//   p      = two-sided Mann-Whitney p-value of the candidate's log r against the baseline's
//            (stats::MannWhitneyU, scipy's defaults);
//   shift  = Hodges-Lehmann shift, candidate minus baseline (stats::HodgesLehmannShift), with
//            its confidence interval [lo, hi] at level 1 - alpha;
//   t      = log(1 + threshold).
// The verdict:
//   SLOWER  if p < alpha and lo > t   (significant, and the whole interval is a slowdown by more
//                                      than the threshold);
//   FASTER  if p < alpha and hi < -t  (significant, and the whole interval is a speed-up by more
//                                      than the threshold: a ratio below 1 / (1 + threshold));
//   SAME    otherwise (no significant change, or one the interval cannot place beyond the
//           threshold).
#ifndef ALICEBENCH_WORKER_REGRESS_SPEED_H_
#define ALICEBENCH_WORKER_REGRESS_SPEED_H_

#include <cstdint>
#include <span>
#include <string>
#include <string_view>

#include "absl/status/statusor.h"

namespace alicebench::regress {

// Relative change in the time ratio below which a speed change is not flagged: the ratio to
// the reference cancels the machine's speed, but not what differs between two arms of one block
// (cache and frequency effects, a neighbour's load landing on one arm), which moves block
// ratios by a few percent on a shared machine; 10% is beyond that noise and still a change a
// reviewer wants to see. A cell's own threshold (its delta) replaces it.
inline constexpr double kDefaultSpeedThreshold = 0.10;

// Significance level of the Mann-Whitney test, and 1 - the interval's level: the conventional
// 5%. A suite that adjusts across cells (Benjamini-Hochberg) passes its own.
inline constexpr double kDefaultSpeedAlpha = 0.05;

// Per block CPU seconds of one run: element b of both spans is block b.
struct BlockTimes {
  std::span<const double> algorithm_cpu_s;
  std::span<const double> reference_cpu_s;
};

struct SpeedOptions {
  double threshold = kDefaultSpeedThreshold;  // relative, > 0
  double alpha = kDefaultSpeedAlpha;          // in (0, 1)
};

enum class SpeedVerdict { kSame, kFaster, kSlower };

// "SAME", "FASTER", "SLOWER".
std::string_view SpeedVerdictName(SpeedVerdict v);

struct SpeedComparison {
  SpeedVerdict verdict = SpeedVerdict::kSame;
  // On the log scale, candidate minus baseline: the Hodges-Lehmann shift and its interval.
  double log_shift = 0.0;
  double log_lo = 0.0;
  double log_hi = 0.0;
  double ci_level = 0.0;  // the interval's coverage (stats::ShiftEstimate::level)
  bool ci_exact = false;  // the exact Mann-Whitney distribution chose the interval's ranks
  // The same as factors on the candidate's time ratio: exp(log_shift) etc. (1.5: 50% slower).
  double factor = 1.0;
  double factor_lo = 1.0;
  double factor_hi = 1.0;
  double p_value = 1.0;  // two-sided Mann-Whitney
  double threshold = kDefaultSpeedThreshold;
  double alpha = kDefaultSpeedAlpha;
  int64_t baseline_blocks = 0;
  int64_t candidate_blocks = 0;
  // One line for a report: the verdict, the factor with its interval, p and the rule's outcome.
  std::string reason;
};

// The verdict above. Errors (InvalidArgument, naming the field): a run without blocks, the two
// spans of a run of different lengths, a time that is zero, negative or not finite
// ("candidate.algorithm_cpu_s[3]"), a threshold that is not > 0, an alpha outside (0, 1).
absl::StatusOr<SpeedComparison> CompareSpeed(const BlockTimes& baseline,
                                             const BlockTimes& candidate,
                                             const SpeedOptions& options = {});

}  // namespace alicebench::regress

#endif  // ALICEBENCH_WORKER_REGRESS_SPEED_H_
