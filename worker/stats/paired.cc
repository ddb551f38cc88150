// Statistics of paired comparisons (worker/stats/paired.h). The one-sided Wilcoxon test lives in
// stats.cc beside the two-sided one, whose ranks and null distribution it shares.
#include "worker/stats/paired.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <vector>

namespace alicebench::stats {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// scipy.stats.fisher_exact (scipy 1.10, scipy/stats/_stats_py.py) counts a table as "as
// extreme" as the observed one when its probability is at most pexact * (1 + 1e-14)
// (`epsilon = 1e-14; gamma = 1 + epsilon`), and returns p = 1 when the observed table's
// probability is within that relative distance of the mode's: the tolerance absorbs rounding in
// tables that are equally probable in exact arithmetic (e.g. mirror images when the rows have
// equal sums).
constexpr long double kFisherRelTol = 1e-14L;

}  // namespace

TostResult PairedTost(std::span<const double> differences, double margin) {
  TostResult res;
  if (!(margin > 0.0) || !std::isfinite(margin) || differences.empty()) {
    res.p_value = kNaN;
    return res;
  }
  std::vector<double> shifted(differences.size());
  for (size_t i = 0; i < differences.size(); ++i) shifted[i] = differences[i] + margin;
  res.lower = WilcoxonSignedRank(shifted, Alternative::kGreater);
  for (size_t i = 0; i < differences.size(); ++i) shifted[i] = differences[i] - margin;
  res.upper = WilcoxonSignedRank(shifted, Alternative::kLess);
  if (std::isnan(res.lower.p_value) || std::isnan(res.upper.p_value)) {
    res.p_value = kNaN;
    return res;
  }
  // Intersection-union: equivalence needs both one-sided rejections, so the larger p decides.
  res.p_value = std::max(res.lower.p_value, res.upper.p_value);
  return res;
}

TestResult FisherExact(int64_t a, int64_t b, int64_t c, int64_t d) {
  if (a < 0 || b < 0 || c < 0 || d < 0) return {kNaN, kNaN, 0};
  const int64_t total = a + b + c + d;
  TestResult res{kNaN, 1.0, total};
  // A row or column summing to zero leaves one possible table: p = 1, odds ratio NaN (scipy).
  if (a + b == 0 || c + d == 0 || a + c == 0 || b + d == 0) return res;
  // scipy: c00 c11 / (c10 c01) of int64 products, divided as doubles; +inf when c10 c01 = 0.
  res.statistic = (b > 0 && c > 0) ? static_cast<double>(a * d) / static_cast<double>(b * c) : kInf;

  // With the margins fixed, a ~ Hypergeometric: rows n1 = a + b, n2 = c + d, draws k = a + c.
  // P(x) is proportional to C(n1, x) C(n2, k - x) on max(0, k - n2) <= x <= min(n1, k).
  const int64_t n1 = a + b, n2 = c + d, k = a + c;
  const int64_t lo = std::max<int64_t>(0, k - n2), hi = std::min(n1, k);
  // scipy's mode: int((n + 1) * (n1 + 1) / (n1 + n2 + 2)) in floating point.
  const int64_t mode = std::clamp(static_cast<int64_t>(static_cast<double>((k + 1) * (n1 + 1)) /
                                                       static_cast<double>(n1 + n2 + 2)),
                                  lo, hi);
  // Probabilities relative to the mode's, walked out from the mode by the ratio
  // P(x+1)/P(x) = (n1 - x)(k - x) / ((x + 1)(n2 - k + x + 1)). Each ratio of exact integer
  // products rounds once in long double (64-bit significand), so after the at most a few
  // thousand steps of a comparison's table every weight is within ~1e-16 relative: equal
  // probabilities stay within kFisherRelTol of each other, and no weight of a table this size
  // underflows long double's range.
  std::vector<long double> w(static_cast<size_t>(hi - lo + 1), 0.0L);
  w[mode - lo] = 1.0L;
  for (int64_t x = mode; x < hi; ++x) {
    const long double num = static_cast<long double>(n1 - x) * static_cast<long double>(k - x);
    const long double den =
        static_cast<long double>(x + 1) * static_cast<long double>(n2 - k + x + 1);
    w[x + 1 - lo] = w[x - lo] * (num / den);
  }
  for (int64_t x = mode; x > lo; --x) {
    // P(x-1)/P(x) = x (n2 - k + x) / ((n1 - x + 1)(k - x + 1)).
    const long double num = static_cast<long double>(x) * static_cast<long double>(n2 - k + x);
    const long double den =
        static_cast<long double>(n1 - x + 1) * static_cast<long double>(k - x + 1);
    w[x - 1 - lo] = w[x - lo] * (num / den);
  }
  const long double observed = w[a - lo];
  // scipy: |pexact - pmode| / max(pexact, pmode) <= epsilon -> p = 1 (pmode = 1 here).
  if (std::fabs(observed - 1.0L) / std::max(observed, 1.0L) <= kFisherRelTol) return res;
  // Every table no more probable than the observed one, up to scipy's relative tolerance. By
  // unimodality this is scipy's set: the observed side's tail beyond a plus the tail of the
  // other side that its binary search finds.
  const long double cut = observed * (1.0L + kFisherRelTol);
  long double sum_all = 0.0L, sum_extreme = 0.0L;
  for (const long double v : w) {
    sum_all += v;
    if (v <= cut) sum_extreme += v;
  }
  res.p_value = std::min(static_cast<double>(sum_extreme / sum_all), 1.0);
  return res;
}

double NormalQuantile(double p) {
  if (std::isnan(p) || p < 0.0 || p > 1.0) return kNaN;
  if (p == 0.0) return -kInf;
  if (p == 1.0) return kInf;
  // Phi^-1(p) = -Phi^-1(1 - p), and 1 - p is exact for p >= 1/2 (Sterbenz): the upper half
  // from the lower one, where the refinement below keeps its relative accuracy.
  if (p > 0.5) return -NormalQuantile(1.0 - p);
  // Acklam's rational approximation (relative error below 1.15e-9): the lower region, then the
  // central one.
  static constexpr double a[] = {-3.969683028665376e+01, 2.209460984245205e+02,
                                 -2.759285104469687e+02, 1.383577518672690e+02,
                                 -3.066479806614716e+01, 2.506628277459239e+00};
  static constexpr double b[] = {-5.447609879822406e+01, 1.615858368580409e+02,
                                 -1.556989798598866e+02, 6.680131188771972e+01,
                                 -1.328068155288572e+01};
  static constexpr double c[] = {-7.784894002430293e-03, -3.223964580411365e-01,
                                 -2.400758277161838e+00, -2.549732539343734e+00,
                                 4.374664141464968e+00,  2.938163982698783e+00};
  static constexpr double d[] = {7.784695709041462e-03, 3.224671290700398e-01,
                                 2.445134137142996e+00, 3.754408661907416e+00};
  constexpr double kLowRegion = 0.02425;
  double x;
  if (p < kLowRegion) {
    const double q = std::sqrt(-2.0 * std::log(p));
    x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
  } else {
    const double q = p - 0.5, r = q * q;
    x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
        (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0);
  }
  // One Halley step on Phi(x) - p (Acklam's refinement), Phi through erfc so the lower tail keeps
  // its relative accuracy; it squares the error to full double precision.
  const double e = 0.5 * std::erfc(-x / std::sqrt(2.0)) - p;
  const double u = e * std::sqrt(2.0 * std::numbers::pi) * std::exp(0.5 * x * x);
  const double refined = x - u / (1.0 + 0.5 * x * u);
  return std::isfinite(refined) ? refined : x;  // exp overflows only below p ~ 1e-308
}

double TrialsToReach(int64_t n, double p, double target) {
  if (std::isnan(p) || std::isnan(target)) return kNaN;
  const double dn = static_cast<double>(n);
  if (p <= target) return dn;
  if (p >= 0.5) return kInf;
  // z = Phi^-1(1 - p) = -Phi^-1(p), from the lower tail where small p keep their precision.
  const double z = -NormalQuantile(p);
  const double z_target = -NormalQuantile(target);
  const double ratio = z_target / z;
  return dn * ratio * ratio;
}

}  // namespace alicebench::stats
