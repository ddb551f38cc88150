// The Hodges-Lehmann shift and its Mann-Whitney confidence interval (shift.h says which ranks).
#include "worker/stats/shift.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"
#include "worker/stats/paired.h"  // NormalQuantile
#include "worker/stats/stats.h"

namespace alicebench::stats {
namespace {

// scipy.stats.mannwhitneyu(method="auto") (scipy 1.10, _mwu_choose_method) takes the exact
// distribution when one sample has at most this many values and the pooled values have no tie
// (MannWhitneyU in stats.cc follows the same rule).
constexpr size_t kExactMaxMinSize = 8;

absl::Status CheckSample(std::span<const double> v, const char* name) {
  if (v.empty()) {
    return FieldError(absl::StatusCode::kInvalidArgument, name, "the sample is empty");
  }
  for (size_t i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v[i])) {
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(name, "[", i, "]"),
                        absl::StrCat("value ", v[i], " is not finite"));
    }
  }
  return absl::OkStatus();
}

// sum over the tie groups within `v` of (t^3 - t), t the group's size.
double TieTerm(std::span<const double> v) {
  std::vector<double> sorted(v.begin(), v.end());
  std::sort(sorted.begin(), sorted.end());
  double ties = 0.0;
  for (size_t i = 0; i < sorted.size();) {
    size_t j = i + 1;
    while (j < sorted.size() && sorted[j] == sorted[i]) ++j;
    const double t = static_cast<double>(j - i);
    ties += t * t * t - t;
    i = j;
  }
  return ties;
}

// Upper normal tail Q(z) = P(Z > z), accurate far into the tail.
double UpperTail(double z) { return 0.5 * std::erfc(z / std::sqrt(2.0)); }

}  // namespace

absl::StatusOr<ShiftEstimate> HodgesLehmannShift(std::span<const double> a,
                                                 std::span<const double> b, double level) {
  AB_RETURN_IF_ERROR(CheckSample(a, "a"));
  AB_RETURN_IF_ERROR(CheckSample(b, "b"));
  if (!(level > 0.0 && level < 1.0)) {
    return FieldError(absl::StatusCode::kInvalidArgument, "level",
                      absl::StrCat("confidence level ", level, " is not in (0, 1)"));
  }
  const int64_t m = static_cast<int64_t>(a.size()), n = static_cast<int64_t>(b.size());
  if (m > kMaxShiftPairs / n) {
    return FieldError(
        absl::StatusCode::kInvalidArgument, "a, b",
        absl::StrCat(m, " x ", n, " pairwise differences exceed the limit of ", kMaxShiftPairs));
  }
  const int64_t mn = m * n;
  std::vector<double> d;
  d.reserve(static_cast<size_t>(mn));
  for (double bj : b) {
    for (double ai : a) d.push_back(bj - ai);
  }
  std::sort(d.begin(), d.end());

  ShiftEstimate r;
  const size_t mid = static_cast<size_t>(mn / 2);
  r.shift = mn % 2 == 1 ? d[mid] : 0.5 * (d[mid - 1] + d[mid]);

  // The largest rank k <= (mn + 1) / 2 (so that k <= mn + 1 - k) whose interval reaches `level`.
  const int64_t k_max = (mn + 1) / 2;
  // The ties of a + s and b for a shift s off the grid of differences: those within each sample
  // (a tie between the samples holds at one shift only).
  const double tie_term = TieTerm(a) + TieTerm(b);
  r.exact =
      (static_cast<size_t>(m) <= kExactMaxMinSize || static_cast<size_t>(n) <= kExactMaxMinSize) &&
      tie_term == 0.0;
  int64_t k = 1;
  if (r.exact) {
    // coverage(k) = 1 - 2 P(U <= k - 1) decreases in k: bisect for the last k reaching `level`.
    auto coverage = [&](int64_t kk) { return 1.0 - 2.0 * MannWhitneyExactCdf(m, n, kk - 1); };
    int64_t good = 1, bad = k_max + 1;  // invariant: k = good is taken, bad is past the end
    while (bad - good > 1) {
      const int64_t probe = good + (bad - good) / 2;
      (coverage(probe) >= level ? good : bad) = probe;
    }
    k = good;
    r.level = coverage(k);
  } else {
    const double dm = static_cast<double>(m), dn = static_cast<double>(n);
    const double nn = dm + dn;
    const double mean = dm * dn / 2.0;
    const double sd = std::sqrt(dm * dn / 12.0 * ((nn + 1.0) - tie_term / (nn * (nn - 1.0))));
    const double z = NormalQuantile(0.5 * (1.0 + level));
    const double k_real = std::floor(mean + 0.5 - z * sd);
    k = std::clamp(static_cast<int64_t>(std::max(k_real, 1.0)), int64_t{1}, k_max);
    // Continuity-corrected P(U <= k - 1) = Phi((k - 1/2 - mean) / sd); every value tied (sd = 0)
    // leaves one point, covered with certainty.
    r.level = sd > 0.0 ? 1.0 - 2.0 * UpperTail((mean - (static_cast<double>(k) - 0.5)) / sd) : 1.0;
  }
  r.lo_rank = k;
  r.hi_rank = mn + 1 - k;
  r.lo = d[static_cast<size_t>(r.lo_rank - 1)];
  r.hi = d[static_cast<size_t>(r.hi_rank - 1)];
  return r;
}

}  // namespace alicebench::stats
