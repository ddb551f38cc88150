// Statistics of paired comparisons between two runs (issue 13, tier 2 of a cell's verdict):
// one-sided Wilcoxon signed-rank tests, the equivalence test TOST built on them, Fisher's exact
// test of a 2x2 table, and how many trials would resolve an inconclusive comparison. Golden
// values come from scipy 1.10 (tests/golden/make_paired_golden.py).
#ifndef ALICEBENCH_WORKER_STATS_PAIRED_H_
#define ALICEBENCH_WORKER_STATS_PAIRED_H_

#include <cstdint>
#include <span>

#include "worker/stats/stats.h"

namespace alicebench::stats {

// The alternative hypothesis about the differences d, as scipy's `alternative`: "less" (d is
// shifted below zero), "greater" (above), or either.
enum class Alternative { kTwoSided, kLess, kGreater };

// Wilcoxon signed-rank test of paired differences, matching
// scipy.stats.wilcoxon(d, alternative=...) with its other defaults (zero_method="wilcox",
// correction=False, method="auto"): the exact null distribution for len(d) <= 50 without zeros,
// else the normal approximation over the non-zero differences with the tie correction. The
// statistic is min(R+, R-) two-sided and R+ one-sided, as scipy's. kTwoSided is the two-sided
// WilcoxonSignedRank of stats.h (the same code, in stats.cc). As there, p = 1 when every
// difference is zero (scipy raises), NaN for no difference or a NaN one.
TestResult WilcoxonSignedRank(std::span<const double> differences, Alternative alternative);

// Two one-sided tests (Schuirmann 1987) of equivalence of paired differences within
// (-margin, +margin), on the signed-rank test: p = max(p of wilcoxon(d + margin, "greater"),
// p of wilcoxon(d - margin, "less")). A small p says |shift| < margin. Each side is computed on
// the shifted values exactly as scipy would (d[i] + margin in double). statistic is the larger
// side's R+, n the larger side's non-zero differences. NaN p for margin <= 0 or non-finite, or
// no difference.
struct TostResult {
  double p_value = 1.0;
  TestResult lower;  // wilcoxon(d + margin, "greater"): H1 shift > -margin
  TestResult upper;  // wilcoxon(d - margin, "less"):    H1 shift < +margin
};
TostResult PairedTost(std::span<const double> differences, double margin);

// Fisher's exact test of the 2x2 table [[a, b], [c, d]], two-sided, matching
// scipy.stats.fisher_exact(table): statistic is the sample odds ratio a d / (b c) (+inf when
// b c = 0, NaN when a row or column sums to zero, where p = 1), n = a + b + c + d.
// REQUIRES: every count >= 0.
TestResult FisherExact(int64_t a, int64_t b, int64_t c, int64_t d);

// Standard normal quantile Phi^-1(p) for 0 < p < 1 (-inf at 0, +inf at 1, NaN outside), to
// about 1e-15 relative: Acklam's rational approximation refined by one Halley step on erfc.
double NormalQuantile(double p);

// The number of trials at which a test would reach the one-sided p-value `target`, given that
// it gave the one-sided p-value `p` on `n` trials. It assumes the test's z statistic
// z = Phi^-1(1 - p) grows as sqrt(n): the same standardised effect per trial (the new trials
// behave like the observed ones, including the share of identical pairs), and the normal
// approximation of the test (used here even where the test itself was exact). So
// n* = n (Phi^-1(1 - target) / Phi^-1(1 - p))^2, as a real number (round it up). A two-sided
// p-value and level enter halved. Returns n when p <= target already, +inf when p >= 1/2 (the
// observed effect has no direction: no n reaches the target), NaN for NaN input.
// REQUIRES: n >= 1, 0 < target < 1/2.
double TrialsToReach(int64_t n, double p, double target);

}  // namespace alicebench::stats

#endif  // ALICEBENCH_WORKER_STATS_PAIRED_H_
