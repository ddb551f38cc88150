// Statistics across trials (SPEC section 6). Golden values come from scipy (tests/golden).
#ifndef ALICEBENCH_WORKER_STATS_STATS_H_
#define ALICEBENCH_WORKER_STATS_STATS_H_

#include <cstdint>
#include <span>
#include <vector>

namespace alicebench::stats {

// Type-7 quantile (linear interpolation between order statistics, numpy's default) of
// ascending `sorted` values. +inf entries are allowed and rank last: a quantile that
// interpolates into them is +inf. REQUIRES: !sorted.empty(), 0 <= p <= 1, no NaN.
double QuantileSorted(std::span<const double> sorted, double p);

struct Interval {
  double lo = 0.0;
  double hi = 0.0;
  double level = 0.0;  // the coverage actually attained (binomial) or requested (bootstrap)
};

// Distribution-free confidence interval for the median from two order statistics, chosen by
// the Binomial(n, 1/2) distribution so that coverage >= level. REQUIRES: sorted ascending.
Interval MedianCiBinomial(std::span<const double> sorted, double level);

// The 1-based ranks [lo_rank, hi_rank] = [j, n + 1 - j] MedianCiBinomial takes for n values,
// and their coverage. A function of (n, level) alone: callers with many columns of the same
// size compute it once. REQUIRES: n >= 1.
struct MedianCiRanks {
  int64_t lo_rank = 1;
  int64_t hi_rank = 1;
  double level = 0.0;
};
MedianCiRanks MedianCiBinomialRanks(int64_t n, double level);

// Percentile bootstrap CI for the median (type-7 median of each resample), with a recorded seed
// (Philox; identical on every machine).
Interval BootstrapMedianCi(std::span<const double> values, double level, int resamples,
                           uint64_t seed);

struct TestResult {
  double statistic = 0.0;
  double p_value = 1.0;
  int64_t n = 0;  // observations used (Wilcoxon: non-zero differences)
};

// Two-sided Wilcoxon signed-rank test of paired differences, matching
// scipy.stats.wilcoxon(d) with its defaults (zero_method="wilcox", correction=False,
// method="auto").
TestResult WilcoxonSignedRank(std::span<const double> differences);

// Two-sided Mann-Whitney U test, matching scipy.stats.mannwhitneyu(a, b) with its defaults
// (use_continuity=True, method="auto"); statistic is U of `a`.
TestResult MannWhitneyU(std::span<const double> a, std::span<const double> b);
// P(U <= k) under the null of no difference, sample sizes (n1, n2), no ties (exact counts).
double MannWhitneyExactCdf(int64_t n1, int64_t n2, int64_t k);

// Benjamini-Hochberg adjusted p-values (q-values), in input order.
std::vector<double> BenjaminiHochberg(std::span<const double> p_values);

}  // namespace alicebench::stats

#endif  // ALICEBENCH_WORKER_STATS_STATS_H_
