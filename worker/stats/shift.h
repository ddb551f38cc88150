// The Hodges-Lehmann estimate of the shift between two samples, with its distribution-free
// confidence interval (Lehmann 1963; Hollander and Wolfe, Nonparametric Statistical Methods,
// section 4.3). Golden values come from numpy/scipy and an independent python count of the
// Mann-Whitney distribution (tests/golden/make_shift_golden.py). The p-value that goes with it is
// MannWhitneyU (stats.h).
//
// For samples a (size m) and b (size n), with D_(1) <= ... <= D_(mn) the sorted pairwise
// differences b_j - a_i:
//   estimate  = median of the D (the mean of the two middle ones when mn is even);
//   interval  = [D_(k), D_(mn + 1 - k)].
// The interval is the closure of the set of shifts s at which the two-sided Mann-Whitney
// p-value of (a + s, b) exceeds 1 - level, the test chosen by
// scipy.stats.mannwhitneyu(method="auto") (scipy 1.10, _mwu_choose_method) on those shifted
// samples, for s between the grid points D (where no value of a + s equals one of b; a tie between
// the samples holds at one shift only):
//   - exact, when min(m, n) <= 8 and neither a nor b has tied values: k is the largest rank with
//     1 - 2 P(U <= k - 1) >= level under the exact null distribution of U, and `level` in the
//     result is that coverage (>= the level asked for);
//   - normal otherwise: k = floor(mn/2 + 1/2 - z sd), z the (1 + level)/2 normal quantile and
//     sd = sqrt(mn/12 ((N + 1) - sum(t^3 - t) / (N (N - 1)))), N = m + n, t the sizes of the
//     tie groups within a and within b (scipy's tie-corrected variance, continuity-corrected
//     test). This is Hollander and Wolfe's "integer nearest to mn/2 - z sd"; the coverage
//     reported is the normal approximation 1 - 2 Phi((k - 1/2 - mn/2) / sd).
// Either way 1 <= k <= (mn + 1) / 2: when even [D_(1), D_(mn)] cannot reach `level` (tiny
// samples), that widest interval is returned with its smaller coverage. The same rule run on
// a and b themselves is how MannWhitneyU picks its p-value, so the two agree unless a value of
// a equals one of b.
#ifndef ALICEBENCH_WORKER_STATS_SHIFT_H_
#define ALICEBENCH_WORKER_STATS_SHIFT_H_

#include <cstdint>
#include <span>

#include "absl/status/statusor.h"

namespace alicebench::stats {

// The pairwise differences are sorted in memory (8 bytes each): 4e6 of them (32 MB) is 2000
// blocks against 2000, far beyond any suite's block count; larger inputs are refused.
inline constexpr int64_t kMaxShiftPairs = 4'000'000;

struct ShiftEstimate {
  double shift = 0.0;   // Hodges-Lehmann: median of b_j - a_i
  double lo = 0.0;      // D_(lo_rank)
  double hi = 0.0;      // D_(hi_rank)
  double level = 0.0;   // the coverage attained (exact) or its normal approximation
  int64_t lo_rank = 1;  // 1-based ranks into the sorted pairwise differences: k, mn + 1 - k
  int64_t hi_rank = 1;
  bool exact = false;  // the exact U distribution chose k (else the normal approximation)
};

// The shift of `b` relative to `a` (positive when b is larger) and its confidence interval at
// `level` (0 < level < 1). Errors (InvalidArgument, naming the field): an empty sample, a value
// that is not finite ("a[3]"), a level outside (0, 1), more than kMaxShiftPairs pairs.
absl::StatusOr<ShiftEstimate> HodgesLehmannShift(std::span<const double> a,
                                                 std::span<const double> b, double level);

}  // namespace alicebench::stats

#endif  // ALICEBENCH_WORKER_STATS_SHIFT_H_
