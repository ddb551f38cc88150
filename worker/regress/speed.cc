// The speed tier of a cell (speed.h).
#include "worker/regress/speed.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"
#include "worker/stats/shift.h"
#include "worker/stats/stats.h"

namespace alicebench::regress {
namespace {

// Below this many blocks in one run MannWhitneyU can take its exact distribution (scipy's rule).
constexpr int64_t kFewBlocks = 8;

// log(cpu_algorithm / cpu_reference) per block of one run, or the error naming the bad time.
absl::StatusOr<std::vector<double>> LogRatios(const BlockTimes& t, const char* run) {
  const size_t n = t.algorithm_cpu_s.size();
  if (n == 0) {
    return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(run, ".algorithm_cpu_s"),
                      "the run has no blocks");
  }
  if (t.reference_cpu_s.size() != n) {
    return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat(run, ".reference_cpu_s"),
                      absl::StrCat(t.reference_cpu_s.size(), " blocks, but algorithm_cpu_s has ", n,
                                   " (one value per block in both)"));
  }
  std::vector<double> out(n);
  for (size_t b = 0; b < n; ++b) {
    const double alg = t.algorithm_cpu_s[b], ref = t.reference_cpu_s[b];
    for (const auto& [name, v] : {std::pair<const char*, double>{"algorithm_cpu_s", alg},
                                  std::pair<const char*, double>{"reference_cpu_s", ref}}) {
      if (!(std::isfinite(v) && v > 0.0)) {
        return FieldError(
            absl::StatusCode::kInvalidArgument, absl::StrCat(run, ".", name, "[", b, "]"),
            absl::StrCat("CPU time ", v, " s of block ", b, " is not positive and finite"));
      }
    }
    out[b] = std::log(alg / ref);
  }
  return out;
}

}  // namespace

std::string_view SpeedVerdictName(SpeedVerdict v) {
  switch (v) {
    case SpeedVerdict::kSame:
      return "SAME";
    case SpeedVerdict::kFaster:
      return "FASTER";
    case SpeedVerdict::kSlower:
      return "SLOWER";
  }
  return "SAME";
}

absl::StatusOr<SpeedComparison> CompareSpeed(const BlockTimes& baseline,
                                             const BlockTimes& candidate,
                                             const SpeedOptions& options) {
  if (!(std::isfinite(options.threshold) && options.threshold > 0.0)) {
    return FieldError(absl::StatusCode::kInvalidArgument, "threshold",
                      absl::StrCat("relative threshold ", options.threshold, " is not > 0"));
  }
  if (!(options.alpha > 0.0 && options.alpha < 1.0)) {
    return FieldError(absl::StatusCode::kInvalidArgument, "alpha",
                      absl::StrCat("alpha ", options.alpha, " is not in (0, 1)"));
  }
  AB_ASSIGN_OR_RETURN(const std::vector<double> base, LogRatios(baseline, "baseline"));
  AB_ASSIGN_OR_RETURN(const std::vector<double> cand, LogRatios(candidate, "candidate"));

  SpeedComparison r;
  r.threshold = options.threshold;
  r.alpha = options.alpha;
  r.baseline_blocks = static_cast<int64_t>(base.size());
  r.candidate_blocks = static_cast<int64_t>(cand.size());
  r.p_value = stats::MannWhitneyU(cand, base).p_value;
  AB_ASSIGN_OR_RETURN(const stats::ShiftEstimate shift,
                      stats::HodgesLehmannShift(base, cand, 1.0 - options.alpha));
  r.log_shift = shift.shift;
  r.log_lo = shift.lo;
  r.log_hi = shift.hi;
  r.ci_level = shift.level;
  r.ci_exact = shift.exact;
  r.factor = std::exp(r.log_shift);
  r.factor_lo = std::exp(r.log_lo);
  r.factor_hi = std::exp(r.log_hi);

  const double t = std::log1p(options.threshold);
  const bool significant = r.p_value < options.alpha;
  std::string why;
  if (significant && r.log_lo > t) {
    r.verdict = SpeedVerdict::kSlower;
    why = absl::StrFormat("the whole interval is slower than x%.4g (+%.4g%%)", 1.0 + r.threshold,
                          100.0 * r.threshold);
  } else if (significant && r.log_hi < -t) {
    r.verdict = SpeedVerdict::kFaster;
    why = absl::StrFormat("the whole interval is faster than x%.4g (1 / (1 + %.4g%%))",
                          1.0 / (1.0 + r.threshold), 100.0 * r.threshold);
  } else if (significant) {
    why = absl::StrFormat("significant, but the interval reaches inside x%.4g .. x%.4g",
                          1.0 / (1.0 + r.threshold), 1.0 + r.threshold);
  } else {
    why = absl::StrFormat("p is not below alpha %.4g", r.alpha);
    // With few blocks the exact test (the one MannWhitneyU takes for them, without ties)
    // cannot reach alpha at all, whatever the times: say so. Its smallest p is 2 P(U = 0).
    if (std::min(r.baseline_blocks, r.candidate_blocks) <= kFewBlocks) {
      const double min_p =
          2.0 * stats::MannWhitneyExactCdf(r.baseline_blocks, r.candidate_blocks, 0);
      if (min_p >= r.alpha) {
        absl::StrAppendFormat(&why, " (too few blocks: with %d and %d the exact p is >= %.3g)",
                              r.baseline_blocks, r.candidate_blocks, min_p);
      }
    }
  }
  r.reason = absl::StrFormat(
      "%s: candidate/baseline time ratio x%.4g (%.4g%% CI x%.4g .. x%.4g), Mann-Whitney p = "
      "%.3g, %d baseline and %d candidate blocks; %s",
      SpeedVerdictName(r.verdict), r.factor, 100.0 * r.ci_level, r.factor_lo, r.factor_hi,
      r.p_value, r.baseline_blocks, r.candidate_blocks, why);
  return r;
}

}  // namespace alicebench::regress
