// Level changes in a cell's history: a time-ordered series of values (one per run, e.g. the
// speed ratios of one cell), split into segments of constant level. The idea is asv's step
// detection (an L1 step fit with a penalty per step); this is an exact optimal partition by
// dynamic programming.
//
// Among all partitions of x_0 .. x_{n-1} into consecutive segments of at least `min_segment`
// values, the one minimising
//     sum over segments S of ( sum_{i in S} |x_i - median(S)| ) + penalty * (number of segments)
// (the L1 cost: one outlier moves a segment's median, and so the fit, by at most one rank). The
// DP runs over every (start, end) pair with a running median (two heaps), O(n^2 log n) time and
// O(n) memory: kMaxChangePointSeries values take about a second. Among partitions of equal cost
// the one whose last segment starts earliest wins (then recursively), so a tie is never a change.
//
// Default penalty: kDefaultPenaltyPerNoise * noise * log(n), noise the robust standard deviation
// of the series, estimated from successive differences (NoiseFromSuccessiveDifferences) so that
// the level changes themselves barely move it. A segment's L1 cost is in units of the noise, and
// log(n) grows with the number of places a change could be (a BIC-like rate); the factor is set
// so that pure noise almost never splits (changepoint_test checks 400 flat series, Gaussian and
// Laplace).
#ifndef ALICEBENCH_WORKER_REGRESS_CHANGEPOINT_H_
#define ALICEBENCH_WORKER_REGRESS_CHANGEPOINT_H_

#include <cstdint>
#include <optional>
#include <span>
#include <vector>

#include "absl/status/statusor.h"

namespace alicebench::regress {

// The longest series DetectChangePoints accepts: 5000 runs is over 13 years of nightly runs,
// and the O(n^2 log n) fit of it takes about a second.
inline constexpr int64_t kMaxChangePointSeries = 5000;

// A segment has at least 3 runs, so a single slow run (a noisy neighbour on the machine) is
// never a level of its own: a segment's median moves only when two of its three values do.
inline constexpr int64_t kDefaultMinSegment = 3;

// penalty = kDefaultPenaltyPerNoise * noise * log(n) (see above). Set by simulation: flat series
// of 20 values (Gaussian, Student-t with 3 degrees of freedom, or quantised noise) split in at
// most 2 of 400, of 50, 200 and 1000 values in none; a step of two noise widths in the middle
// of 50 values is placed within two runs in 85 of 100 (2.0 gave 2.5% false splits at 20 values,
// 4.0 placed only 73 of those steps).
inline constexpr double kDefaultPenaltyPerNoise = 3.0;

struct ChangePointOptions {
  std::optional<double> penalty;             // per segment, >= 0; unset: the default above
  int64_t min_segment = kDefaultMinSegment;  // >= 1
};

struct Segment {
  int64_t begin = 0;   // first index
  int64_t end = 0;     // one past the last index
  double level = 0.0;  // the median of its values (mean of the two middle ones if even)
  double cost = 0.0;   // sum of |x_i - level| over the segment
};

struct ChangePoints {
  std::vector<int64_t> changes;   // where each segment after the first begins, ascending
  std::vector<Segment> segments;  // in order, covering [0, n)
  double noise = 0.0;             // NoiseFromSuccessiveDifferences of the series
  double penalty = 0.0;           // the penalty per segment used
  double objective = 0.0;         // sum of segment costs + penalty * segments.size()
};

// The optimal partition above. A series shorter than 2 min_segment is one segment. Errors
// (InvalidArgument, naming the field): an empty series, more than kMaxChangePointSeries values,
// a value that is not finite ("series[4]"), a negative or non-finite penalty, min_segment < 1.
absl::StatusOr<ChangePoints> DetectChangePoints(std::span<const double> series,
                                                const ChangePointOptions& options = {});

// The series' noise as a standard deviation, robust to level changes and outliers:
// 1.4826 MAD(d) / sqrt(2) of the successive differences d_i = x_{i+1} - x_i (each d is the
// difference of two noises, so its spread is sqrt(2) times theirs; 1.4826 MAD estimates a
// normal standard deviation). When the MAD is 0 (quantised values: most d equal their median),
// the mean absolute deviation instead: sqrt(pi) / 2 mean |d - median(d)|. 0 for fewer than two
// values or a constant series. REQUIRES: finite values.
double NoiseFromSuccessiveDifferences(std::span<const double> series);

}  // namespace alicebench::regress

#endif  // ALICEBENCH_WORKER_REGRESS_CHANGEPOINT_H_
