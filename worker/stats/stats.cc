// Statistics across trials (SPEC section 6). Each test reproduces scipy 1.10's defaults (the
// Debian 12 version that tests/golden/make_stats_golden.py runs), including how method="auto"
// chooses between the exact distribution and the normal approximation.
#include "worker/stats/stats.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numeric>
#include <vector>

#include "worker/model/rng.h"
#include "worker/stats/paired.h"

namespace alicebench::stats {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

// scipy.stats.wilcoxon(method="auto") uses the exact null distribution up to this many
// differences (counted before zeros are dropped), the normal approximation above it.
constexpr size_t kWilcoxonExactMaxN = 50;
// scipy.stats.mannwhitneyu(method="auto") uses the normal approximation once both samples
// exceed this size (and whenever there are ties).
constexpr size_t kMannWhitneyExactMaxMin = 8;

bool AnyNaN(std::span<const double> v) {
  return std::any_of(v.begin(), v.end(), [](double x) { return std::isnan(x); });
}

// Two-sided normal tail 2 P(Z > |z|), accurate far into the tail (erfc, no 1 - cdf).
double TwoSidedNormalP(double z) { return std::erfc(std::fabs(z) / std::sqrt(2.0)); }

// Average ranks (1-based, ties get the mean of their positions), as scipy.stats.rankdata's
// default. Also returns sum over tie groups of (t^3 - t) for the variance corrections.
std::vector<double> AverageRanks(std::span<const double> v, double* tie_term) {
  const size_t n = v.size();
  std::vector<size_t> order(n);
  std::iota(order.begin(), order.end(), size_t{0});
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return v[a] < v[b]; });
  std::vector<double> rank(n);
  double ties = 0.0;
  for (size_t i = 0; i < n;) {
    size_t j = i + 1;
    while (j < n && v[order[j]] == v[order[i]]) ++j;
    // Positions i+1 .. j (1-based) share the rank (i + 1 + j) / 2.
    const double r = 0.5 * static_cast<double>(i + 1 + j);
    for (size_t k = i; k < j; ++k) rank[order[k]] = r;
    const double t = static_cast<double>(j - i);
    ties += t * t * t - t;
    i = j;
  }
  if (tie_term != nullptr) *tie_term = ties;
  return rank;
}

// log Gamma(x) for x > 0 without std::lgamma, which writes the global `signgam` and so races
// when two server threads compute curves at once (found by TSan). lgamma_r returns the sign
// through its argument instead.
double LogGamma(double x) {
  int sign = 0;
  return lgamma_r(x, &sign);
}

// log C(n, k).
double LogBinomial(double n, double k) {
  return LogGamma(n + 1.0) - LogGamma(k + 1.0) - LogGamma(n - k + 1.0);
}

// Number of (a, b) interleavings with U = k for sample sizes m <= N: the coefficients of the
// Gaussian binomial [N + m choose m]_q = prod_{i=1..m} (1 - q^(N+i)) / (1 - q^i) (Mann and
// Whitney 1947; the same counts as scipy's recurrence f(m,n,k) = f(m-1,n,k-n) + f(m,n-1,k)).
// Every intermediate polynomial is a Gaussian binomial with nonnegative integer coefficients,
// so with T = __int128 the counts are exact while C(N + m, m) < 2^126.
template <typename T>
std::vector<T> MannWhitneyCounts(int64_t m, int64_t N) {
  std::vector<T> c(static_cast<size_t>(m * N + 1), T(0));
  c[0] = T(1);
  int64_t degree = 0;
  for (int64_t i = 1; i <= m; ++i) {
    // Multiply by (1 - q^(N+i)): degree + N + i.
    const int64_t shift = N + i;
    const int64_t grown = degree + shift;
    std::vector<T> tmp(static_cast<size_t>(grown + 1), T(0));
    for (int64_t k = 0; k <= degree; ++k) {
      tmp[k] += c[k];
      tmp[k + shift] -= c[k];
    }
    // Divide by (1 - q^i): a running sum with stride i; the result has degree grown - i.
    degree = grown - i;
    for (int64_t k = 0; k <= degree; ++k) {
      c[k] = tmp[k] + (k >= i ? c[k - i] : T(0));
    }
  }
  return c;
}

}  // namespace

// P(U <= k) under the null for sample sizes (n1, n2), no ties.
double MannWhitneyExactCdf(int64_t n1, int64_t n2, int64_t k) {
  const int64_t m = std::min(n1, n2), N = std::max(n1, n2);
  if (k < 0) return 0.0;
  if (k >= m * N) return 1.0;
  // __int128 holds C(N + m, m) exactly below 2^126 (one bit of headroom for the
  // intermediate subtraction); beyond, long double keeps ~19 digits of the total mass.
  constexpr double kInt128SafeLog2 = 126.0;
  const double log2_total = LogBinomial(static_cast<double>(N + m), static_cast<double>(m)) /
                            std::log(2.0);
  if (log2_total < kInt128SafeLog2) {
    const std::vector<__int128> c = MannWhitneyCounts<__int128>(m, N);
    __int128 below = 0, total = 0;
    for (size_t j = 0; j < c.size(); ++j) {
      total += c[j];
      if (static_cast<int64_t>(j) <= k) below += c[j];
    }
    return static_cast<double>(static_cast<long double>(below) /
                               static_cast<long double>(total));
  }
  const std::vector<long double> c = MannWhitneyCounts<long double>(m, N);
  long double below = 0, total = 0;
  for (size_t j = 0; j < c.size(); ++j) {
    total += c[j];
    if (static_cast<int64_t>(j) <= k) below += c[j];
  }
  return static_cast<double>(below / total);
}

double QuantileSorted(std::span<const double> sorted, double p) {
  const size_t n = sorted.size();
  if (n == 0 || std::isnan(p)) return kNaN;
  // Type 7 (Hyndman and Fan 1996), numpy's "linear": virtual index h = (n - 1) p, computed in
  // this order so the weights are bit-identical to numpy's.
  const double h = static_cast<double>(n - 1) * std::clamp(p, 0.0, 1.0);
  const double lo_f = std::floor(h);
  const size_t lo = std::min(static_cast<size_t>(lo_f), n - 1);
  const size_t hi = std::min(lo + 1, n - 1);
  const double g = h - lo_f;
  const double a = sorted[lo], b = sorted[hi];
  // +inf ranks last: no weight on it keeps the finite order statistic, any weight gives +inf
  // (numpy's arithmetic gives NaN there: inf * 0 and inf - inf).
  if (g == 0.0 || lo == hi) return a;
  if (a == -kInf) return b == kInf ? kNaN : -kInf;
  if (b == kInf) return kInf;
  // numpy's _lerp: a + (b - a) g below one half, b - (b - a)(1 - g) from one half on.
  const double diff = b - a;
  return g >= 0.5 ? b - diff * (1.0 - g) : a + diff * g;
}

MedianCiRanks MedianCiBinomialRanks(int64_t n, double level) {
  // The interval [x_(j), x_(n+1-j)] (1-based) covers the median with probability
  // P(j <= B <= n - j) = 1 - 2 P(B <= j - 1), B ~ Binomial(n, 1/2). Take the largest j that
  // still reaches `level`; when even j = 1 does not, the widest interval and its coverage.
  // P(B <= j - 1) is accumulated term by term (smallest first), each term
  // C(n, i) 2^-n = exp(log C(n, i) - n log 2) in log space so large n cannot overflow.
  const double dn = static_cast<double>(n);
  const double log_half_n = dn * std::log(0.5);
  auto pmf = [&](int64_t i) {
    return std::exp(LogBinomial(dn, static_cast<double>(i)) + log_half_n);
  };
  double cdf = pmf(0);  // P(B <= j - 1) for j = 1
  MedianCiRanks r{1, n, std::max(1.0 - 2.0 * cdf, 0.0)};
  for (int64_t j = 2; j <= (n + 1) / 2; ++j) {
    cdf += pmf(j - 1);
    const double coverage = 1.0 - 2.0 * cdf;
    if (coverage < level) break;
    r = {j, n + 1 - j, coverage};
  }
  return r;
}

Interval MedianCiBinomial(std::span<const double> sorted, double level) {
  const int64_t n = static_cast<int64_t>(sorted.size());
  if (n == 0) return {kNaN, kNaN, 0.0};
  const MedianCiRanks r = MedianCiBinomialRanks(n, level);
  return {sorted[r.lo_rank - 1], sorted[r.hi_rank - 1], r.level};
}

Interval BootstrapMedianCi(std::span<const double> values, double level, int resamples,
                           uint64_t seed) {
  const size_t n = values.size();
  if (n == 0 || resamples < 1) return {kNaN, kNaN, level};
  // Its own stream so a bootstrap never shares draws with a trial of the same seed.
  static const uint64_t kBootstrapStream = StreamIdForLabel("stats.bootstrap_median");
  const RandomStream rng(seed, 0, kBootstrapStream);
  std::vector<double> resample(n), medians(static_cast<size_t>(resamples));
  for (int b = 0; b < resamples; ++b) {
    for (size_t j = 0; j < n; ++j) {
      // Uniform is open on (0, 1), so the index is in [0, n - 1]; the clamp guards rounding.
      const double u = rng.Uniform(static_cast<uint64_t>(b), j);
      resample[j] = values[std::min(static_cast<size_t>(u * static_cast<double>(n)), n - 1)];
    }
    std::sort(resample.begin(), resample.end());
    medians[b] = QuantileSorted(resample, 0.5);
  }
  std::sort(medians.begin(), medians.end());
  // Percentile bootstrap: the (1 -/+ level)/2 quantiles of the resampled medians.
  return {QuantileSorted(medians, 0.5 * (1.0 - level)),
          QuantileSorted(medians, 0.5 * (1.0 + level)), level};
}

TestResult WilcoxonSignedRank(std::span<const double> differences) {
  return WilcoxonSignedRank(differences, Alternative::kTwoSided);
}

TestResult WilcoxonSignedRank(std::span<const double> differences, Alternative alternative) {
  TestResult res;
  const size_t total = differences.size();
  if (total == 0 || AnyNaN(differences)) return {kNaN, kNaN, 0};
  const size_t zeros = static_cast<size_t>(
      std::count(differences.begin(), differences.end(), 0.0));
  // scipy 1.10 "auto": exact when len(d) <= 50 (ties allowed: ranks are averaged and r_plus is
  // truncated to an integer), the normal approximation when there are zeros or more values.
  const bool exact = total <= kWilcoxonExactMaxN && zeros == 0;
  std::vector<double> d;
  d.reserve(total);
  for (double v : differences) {
    if (v != 0.0) d.push_back(v);  // zero_method="wilcox": drop zero differences
  }
  const size_t n = d.size();
  res.n = static_cast<int64_t>(n);
  if (n == 0) {
    // scipy raises here; no non-zero difference is no evidence of one.
    res.statistic = 0.0;
    res.p_value = 1.0;
    return res;
  }
  std::vector<double> abs_d(n);
  for (size_t i = 0; i < n; ++i) abs_d[i] = std::fabs(d[i]);
  double tie_term = 0.0;
  const std::vector<double> rank = AverageRanks(abs_d, &tie_term);
  double r_plus = 0.0, r_minus = 0.0;
  for (size_t i = 0; i < n; ++i) (d[i] > 0 ? r_plus : r_minus) += rank[i];
  // scipy: min(r_plus, r_minus) two-sided, r_plus one-sided.
  const bool two_sided = alternative == Alternative::kTwoSided;
  res.statistic = two_sided ? std::min(r_plus, r_minus) : r_plus;
  const double nd = static_cast<double>(n);

  if (exact) {
    // Null distribution of r_plus: the number of subsets of {1..n} with each rank sum, over
    // 2^n. For n <= 50 the counts are below 2^50, exact in uint64_t.
    const int64_t max_sum = static_cast<int64_t>(n * (n + 1) / 2);
    std::vector<uint64_t> count(static_cast<size_t>(max_sum + 1), 0);
    count[0] = 1;
    for (int64_t k = 1; k <= static_cast<int64_t>(n); ++k) {
      for (int64_t s = k * (k + 1) / 2; s >= k; --s) count[s] += count[s - k];
    }
    const int64_t r = static_cast<int64_t>(r_plus);  // scipy: int(r_plus)
    if (two_sided && r == max_sum / 2) {
      res.p_value = 1.0;  // the centre of the distribution
      return res;
    }
    uint64_t less = 0, greater = 0;
    for (int64_t s = 0; s <= max_sum; ++s) {
      if (s <= r) less += count[s];
      if (s >= r) greater += count[s];
    }
    if (!two_sided) {  // "greater": P(R+ >= r), "less": P(R+ <= r)
      const uint64_t tail = alternative == Alternative::kGreater ? greater : less;
      res.p_value = std::min(static_cast<double>(tail) / std::ldexp(1.0, static_cast<int>(n)), 1.0);
      return res;
    }
    const double p = 2.0 * static_cast<double>(std::min(less, greater)) / std::ldexp(1.0, static_cast<int>(n));
    res.p_value = std::min(p, 1.0);
    return res;
  }
  // Normal approximation with the tie correction, no continuity correction (correction=False):
  // mean n(n+1)/4, variance (n(n+1)(2n+1) - sum (t^3 - t)/2) / 24.
  const double mean = nd * (nd + 1.0) * 0.25;
  const double var = (nd * (nd + 1.0) * (2.0 * nd + 1.0) - 0.5 * tie_term) / 24.0;
  const double z = (res.statistic - mean) / std::sqrt(var);
  if (!two_sided) {  // "greater": P(Z > z), "less": P(Z < z), as scipy's norm.sf / norm.cdf
    const double upper = alternative == Alternative::kGreater ? z : -z;
    res.p_value = std::min(0.5 * std::erfc(upper / std::sqrt(2.0)), 1.0);
    return res;
  }
  res.p_value = std::min(TwoSidedNormalP(z), 1.0);
  return res;
}

TestResult MannWhitneyU(std::span<const double> a, std::span<const double> b) {
  const size_t n1 = a.size(), n2 = b.size();
  if (n1 == 0 || n2 == 0 || AnyNaN(a) || AnyNaN(b)) return {kNaN, kNaN, 0};
  std::vector<double> xy(a.begin(), a.end());
  xy.insert(xy.end(), b.begin(), b.end());
  double tie_term = 0.0;
  const std::vector<double> rank = AverageRanks(xy, &tie_term);
  const double d1 = static_cast<double>(n1), d2 = static_cast<double>(n2);
  double r1 = 0.0;
  for (size_t i = 0; i < n1; ++i) r1 += rank[i];
  const double u1 = r1 - d1 * (d1 + 1.0) / 2.0;
  const double u2 = d1 * d2 - u1;
  const double u = std::max(u1, u2);  // two-sided: twice the upper tail of the larger U
  TestResult res{u1, 1.0, static_cast<int64_t>(n1 + n2)};
  const bool ties = tie_term > 0.0;
  if ((n1 <= kMannWhitneyExactMaxMin || n2 <= kMannWhitneyExactMaxMin) && !ties) {
    // P(U >= u) = P(U <= n1 n2 - u) by symmetry.
    const int64_t k = static_cast<int64_t>(d1 * d2 - u);
    res.p_value = std::min(2.0 * MannWhitneyExactCdf(static_cast<int64_t>(n1),
                                                     static_cast<int64_t>(n2), k),
                           1.0);
    return res;
  }
  // Normal approximation with the tie correction and the continuity correction (subtract 1/2
  // from the upper-tail statistic): sd = sqrt(n1 n2 / 12 ((n + 1) - sum (t^3 - t) / (n(n-1)))).
  const double nn = d1 + d2;
  const double sd = std::sqrt(d1 * d2 / 12.0 * ((nn + 1.0) - tie_term / (nn * (nn - 1.0))));
  if (!(sd > 0.0)) return res;  // every value tied: no evidence, p = 1 (as scipy's clip)
  const double z = (u - d1 * d2 / 2.0 - 0.5) / sd;
  // Upper tail only (z may be slightly negative when u is the mean): 2 P(Z > z).
  res.p_value = std::min(std::erfc(z / std::sqrt(2.0)), 1.0);
  return res;
}

std::vector<double> BenjaminiHochberg(std::span<const double> p_values) {
  const size_t total = p_values.size();
  std::vector<double> q(total, kNaN);
  std::vector<size_t> order;
  order.reserve(total);
  for (size_t i = 0; i < total; ++i) {
    if (!std::isnan(p_values[i])) order.push_back(i);  // a NaN p-value is no test: not counted
  }
  const size_t m = order.size();
  std::stable_sort(order.begin(), order.end(),
                   [&](size_t x, size_t y) { return p_values[x] < p_values[y]; });
  // q_(i) = min_{j >= i} min(1, m p_(j) / j), the step-up adjustment (Benjamini and Hochberg
  // 1995), as a running minimum from the largest p-value down.
  double running = 1.0;
  for (size_t r = m; r-- > 0;) {
    const size_t idx = order[r];
    running = std::min(running,
                       p_values[idx] * static_cast<double>(m) / static_cast<double>(r + 1));
    q[idx] = running;
  }
  return q;
}

}  // namespace alicebench::stats
