// Quantile curves across trials (SPEC sections 2 and 6).
#include "worker/analysis/curves.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <utility>

#include "absl/strings/str_cat.h"
#include "worker/common/field_error.h"
#include "worker/stats/stats.h"

namespace alicebench {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

const std::vector<double>* SeriesOf(const TrialResult& r, Metric metric) {
  switch (metric) {
    case Metric::kRegretPath:
    case Metric::kRegretAvg:
    case Metric::kCumCost: return &r.cum_cost;
    case Metric::kStateNorm2: return &r.x_norm2;
    case Metric::kStateNormInf: return &r.x_norminf;
    case Metric::kInputNorm2: return &r.u_norm2;
  }
  return &r.cum_cost;
}

// Every series the metric reads, for the length check.
bool SeriesComplete(const TrialResult& r, Metric metric, size_t k) {
  if (SeriesOf(r, metric)->size() != k) return false;
  return metric != Metric::kRegretPath || r.cum_comparator_cost.size() == k;
}

}  // namespace

const char* MetricName(Metric m) {
  switch (m) {
    case Metric::kRegretPath: return "regret_path";
    case Metric::kRegretAvg: return "regret_avg";
    case Metric::kCumCost: return "cum_cost";
    case Metric::kStateNorm2: return "state_norm2";
    case Metric::kStateNormInf: return "state_norminf";
    case Metric::kInputNorm2: return "input_norm2";
  }
  return "unknown";
}

bool ParseMetric(const std::string& s, Metric* m) {
  for (Metric c : {Metric::kRegretPath, Metric::kRegretAvg, Metric::kCumCost,
                   Metric::kStateNorm2, Metric::kStateNormInf, Metric::kInputNorm2}) {
    if (s == MetricName(c)) {
      *m = c;
      return true;
    }
  }
  return false;
}

double MetricValue(const Experiment& e, const TrialResult& r, Metric metric, size_t i) {
  const int64_t k = e.checkpoints()[i];
  // A failed trial counts as worst-ranked (+inf) from its failure step on (SPEC section 2),
  // whatever its series hold there.
  if (r.failure_step >= 0 && k >= r.failure_step) return kInf;
  const std::vector<double>& s = *SeriesOf(r, metric);
  if (i >= s.size()) return kNaN;
  switch (metric) {
    case Metric::kRegretPath:
      // R_path(k) = sum_{t<k} c_t(alg) - sum_{t<k} c_t(K*): Eq. (4) [regret] read pathwise,
      // the comparator run on the same x_0 and w.
      if (i >= r.cum_comparator_cost.size()) return kNaN;
      return r.cum_cost[i] - r.cum_comparator_cost[i];
    case Metric::kRegretAvg:
      // R_avg(k) = sum c_t - k J* (Dean et al. 2018); J* is NaN when A_t varies.
      return r.cum_cost[i] - static_cast<double>(k) * e.dynamics_of(r.algorithm).J_star();
    default:
      return s[i];
  }
}

absl::StatusOr<std::vector<AlgorithmCurve>> ComputeCurves(const Experiment& e,
                                                          const std::vector<TrialResult>& results,
                                                          const CurveRequest& req) {
  std::vector<const TrialResult*> pointers;
  pointers.reserve(results.size());
  for (const TrialResult& r : results) pointers.push_back(&r);
  return ComputeCurves(e, pointers, req);
}

absl::StatusOr<std::vector<AlgorithmCurve>> ComputeCurves(
    const Experiment& e, const std::vector<const TrialResult*>& results, const CurveRequest& req) {
  for (size_t q = 0; q < req.quantiles.size(); ++q) {
    const double p = req.quantiles[q];
    if (!(p >= 0.0 && p <= 1.0)) {
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat("quantiles[", q, "]"),
                        absl::StrCat(p, " is outside [0, 1]"));
    }
  }
  if (!(req.ci_level > 0.0 && req.ci_level < 1.0)) {
    return FieldError(absl::StatusCode::kInvalidArgument, "ci_level",
                      absl::StrCat(req.ci_level, " is outside (0, 1)"));
  }
  const int algorithms = static_cast<int>(e.algorithms().size());
  if (req.metric == Metric::kRegretAvg) {
    for (int a = 0; a < algorithms; ++a) {
      if (e.dynamics_of(a).time_varying()) {
        return FieldError(absl::StatusCode::kInvalidArgument, "metric",
                          absl::StrCat("regret_avg is not defined when A_t varies (algorithm \"",
                                       e.algorithms()[a].label, "\"); use regret_path"));
      }
    }
  }

  const std::vector<int64_t>& grid = e.checkpoints();
  std::vector<size_t> columns;  // checkpoint indices to report
  if (req.at.empty()) {
    columns.resize(grid.size());
    for (size_t i = 0; i < grid.size(); ++i) columns[i] = i;
  } else {
    for (size_t j = 0; j < req.at.size(); ++j) {
      const auto it = std::lower_bound(grid.begin(), grid.end(), req.at[j]);
      if (it == grid.end() || *it != req.at[j]) {
        return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat("at[", j, "]"),
                          absl::StrCat("step ", req.at[j], " is not a checkpoint"));
      }
      columns.push_back(static_cast<size_t>(it - grid.begin()));
    }
  }

  // Group the results by algorithm; the same (algorithm, trial) twice would count it twice.
  std::vector<std::vector<const TrialResult*>> by_algorithm(algorithms);
  std::set<std::pair<int, int64_t>> seen;
  for (size_t j = 0; j < results.size(); ++j) {
    const TrialResult& r = *results[j];
    if (r.algorithm < 0 || r.algorithm >= algorithms) {
      return FieldError(absl::StatusCode::kInvalidArgument,
                        absl::StrCat("results[", j, "].algorithm"),
                        absl::StrCat(r.algorithm, " is not an algorithm"));
    }
    if (!seen.emplace(r.algorithm, r.trial).second) {
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat("results[", j, "]"),
                        absl::StrCat("trial ", r.trial, " of \"", e.algorithms()[r.algorithm].label,
                                     "\" appears twice"));
    }
    if (!SeriesComplete(r, req.metric, grid.size())) {
      return FieldError(absl::StatusCode::kInvalidArgument, absl::StrCat("results[", j, "]"),
                        absl::StrCat("series of length ", SeriesOf(r, req.metric)->size(),
                                     ", expected one value per checkpoint (", grid.size(), ")"));
    }
    by_algorithm[r.algorithm].push_back(&r);
  }

  std::vector<AlgorithmCurve> curves;
  curves.reserve(algorithms);
  std::vector<double> column;
  for (int a = 0; a < algorithms; ++a) {
    const std::vector<const TrialResult*>& rs = by_algorithm[a];
    AlgorithmCurve c;
    c.label = e.algorithms()[a].label;
    c.contract = e.algorithms()[a].contract;
    c.trials = static_cast<int64_t>(rs.size());
    for (const TrialResult* r : rs) {
      switch (r->outcome) {
        case Outcome::kOk: ++c.outcomes.ok; break;
        case Outcome::kDiverged: ++c.outcomes.diverged; break;
        case Outcome::kAlgorithmFailed: ++c.outcomes.algorithm_failed; break;
      }
    }
    c.quantiles.assign(req.quantiles.size(), std::vector<double>(columns.size(), kNaN));
    c.median_lo.assign(columns.size(), kNaN);
    c.median_hi.assign(columns.size(), kNaN);
    const stats::MedianCiRanks ranks = stats::MedianCiBinomialRanks(
        std::max<int64_t>(c.trials, 1), req.ci_level);
    for (size_t s = 0; s < columns.size(); ++s) {
      const size_t i = columns[s];
      c.steps.push_back(grid[i]);
      if (rs.empty()) continue;  // no trial yet: NaN, and trials == 0 says why
      column.clear();
      for (const TrialResult* r : rs) {
        // A NaN can only come from a non-finite state, which ends a trial DIVERGED: rank it
        // with the failures (+inf) rather than let it break the sort.
        const double v = MetricValue(e, *r, req.metric, i);
        column.push_back(std::isnan(v) ? kInf : v);
      }
      std::sort(column.begin(), column.end());
      for (size_t q = 0; q < req.quantiles.size(); ++q)
        c.quantiles[q][s] = stats::QuantileSorted(column, req.quantiles[q]);
      // The same ranks at every step of this algorithm (its trial count does not change).
      c.median_lo[s] = column[ranks.lo_rank - 1];
      c.median_hi[s] = column[ranks.hi_rank - 1];
    }
    curves.push_back(std::move(c));
  }
  return curves;
}

}  // namespace alicebench
