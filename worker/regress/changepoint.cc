// The optimal L1 step fit of a series (changepoint.h).
#include "worker/regress/changepoint.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <functional>
#include <limits>
#include <queue>
#include <vector>

#include "absl/strings/str_cat.h"
#include "worker/common/field_error.h"

namespace alicebench::regress {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

// Median of `v` (numpy's: the mean of the two middle values when the size is even); reorders v.
double MedianInPlace(std::vector<double>& v) {
  const size_t n = v.size();
  const size_t mid = n / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double upper = v[mid];
  if (n % 2 == 1) return upper;
  const double lower = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lower + upper);
}

// sum |x - median| of a growing multiset: the lower half (with the median when the count is
// odd) in a max-heap, the upper half in a min-heap, and their sums. With s_1 <= ... <= s_k, the
// cost is the sum of the top floor(k/2) minus the sum of the bottom floor(k/2).
class RunningL1 {
 public:
  void Add(double x) {
    if (lower_.empty() || x <= lower_.top()) {
      lower_.push(x);
      lower_sum_ += x;
    } else {
      upper_.push(x);
      upper_sum_ += x;
    }
    if (lower_.size() > upper_.size() + 1) {
      const double t = lower_.top();
      lower_.pop();
      lower_sum_ -= t;
      upper_.push(t);
      upper_sum_ += t;
    } else if (upper_.size() > lower_.size()) {
      const double t = upper_.top();
      upper_.pop();
      upper_sum_ -= t;
      lower_.push(t);
      lower_sum_ += t;
    }
  }
  double Cost() const {
    const bool odd = lower_.size() > upper_.size();
    return upper_sum_ - (lower_sum_ - (odd ? lower_.top() : 0.0));
  }

 private:
  std::priority_queue<double> lower_;
  std::priority_queue<double, std::vector<double>, std::greater<double>> upper_;
  double lower_sum_ = 0.0;
  double upper_sum_ = 0.0;
};

}  // namespace

double NoiseFromSuccessiveDifferences(std::span<const double> series) {
  if (series.size() < 2) return 0.0;
  std::vector<double> d(series.size() - 1);
  for (size_t i = 0; i + 1 < series.size(); ++i) d[i] = series[i + 1] - series[i];
  std::vector<double> work = d;
  const double center = MedianInPlace(work);
  std::vector<double> dev(d.size());
  for (size_t i = 0; i < d.size(); ++i) dev[i] = std::fabs(d[i] - center);
  double mean_dev = 0.0;
  for (double v : dev) mean_dev += v;
  mean_dev /= static_cast<double>(dev.size());
  const double mad = MedianInPlace(dev);
  // 1.4826 = 1 / Phi^-1(3/4): the MAD of a normal sample is 0.6745 of its standard deviation.
  constexpr double kMadToSd = 1.482602218505602;
  if (mad > 0.0) return kMadToSd * mad / std::sqrt(2.0);
  // E|d| = 2 sd / sqrt(pi) for d ~ N(0, 2 sd^2).
  return std::sqrt(M_PI) / 2.0 * mean_dev;
}

absl::StatusOr<ChangePoints> DetectChangePoints(std::span<const double> series,
                                                const ChangePointOptions& options) {
  const int64_t n = static_cast<int64_t>(series.size());
  if (n == 0) {
    return FieldError(absl::StatusCode::kInvalidArgument, "series", "the series is empty");
  }
  if (n > kMaxChangePointSeries) {
    return FieldError(absl::StatusCode::kInvalidArgument, "series",
                      absl::StrCat(n, " values exceed the limit of ", kMaxChangePointSeries,
                                   " (the fit is quadratic in the length)"));
  }
  for (int64_t i = 0; i < n; ++i) {
    if (!std::isfinite(series[i])) {
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat("series[", i, "]"),
                        absl::StrCat("value ", series[i], " is not finite"));
    }
  }
  if (options.min_segment < 1) {
    return FieldError(absl::StatusCode::kInvalidArgument, "min_segment",
                      absl::StrCat("minimum segment length ", options.min_segment, " is below 1"));
  }
  if (options.penalty && !(std::isfinite(*options.penalty) && *options.penalty >= 0.0)) {
    return FieldError(absl::StatusCode::kInvalidArgument, "penalty",
                      absl::StrCat("penalty ", *options.penalty, " is not finite and >= 0"));
  }

  ChangePoints out;
  out.noise = NoiseFromSuccessiveDifferences(series);
  out.penalty = options.penalty
                    ? *options.penalty
                    : kDefaultPenaltyPerNoise * out.noise * std::log(static_cast<double>(n));
  const int64_t min_len = options.min_segment;

  // best[j]: the least objective of x_0 .. x_{j-1}; start[j]: where its last segment begins.
  // The costs are shift-invariant: subtract the first value so the running sums stay small.
  std::vector<double> best(static_cast<size_t>(n + 1), kInf);
  std::vector<int64_t> start(static_cast<size_t>(n + 1), 0);
  best[0] = 0.0;
  if (n < 2 * min_len) {
    best[n] = 0.0;  // one segment; its cost is filled in below
  } else {
    const double origin = series[0];
    for (int64_t i = 0; i + min_len <= n; ++i) {
      // best[i] is final here: every segment ending at i starts before i.
      if (best[i] == kInf) continue;
      RunningL1 run;
      for (int64_t j = i; j < n; ++j) {
        run.Add(series[j] - origin);
        const int64_t end = j + 1;
        if (end - i < min_len) continue;
        const double candidate = best[i] + run.Cost() + out.penalty;
        if (candidate < best[end]) {  // strict: on a tie the earlier start stays
          best[end] = candidate;
          start[end] = i;
        }
      }
    }
  }

  std::vector<int64_t> begins;
  for (int64_t end = n; end > 0; end = start[end]) begins.push_back(start[end]);
  std::reverse(begins.begin(), begins.end());
  out.objective = 0.0;
  for (size_t s = 0; s < begins.size(); ++s) {
    Segment seg;
    seg.begin = begins[s];
    seg.end = s + 1 < begins.size() ? begins[s + 1] : n;
    std::vector<double> values(series.begin() + seg.begin, series.begin() + seg.end);
    seg.level = MedianInPlace(values);
    for (int64_t i = seg.begin; i < seg.end; ++i) seg.cost += std::fabs(series[i] - seg.level);
    out.objective += seg.cost + out.penalty;
    if (s > 0) out.changes.push_back(seg.begin);
    out.segments.push_back(seg);
  }
  return out;
}

}  // namespace alicebench::regress
