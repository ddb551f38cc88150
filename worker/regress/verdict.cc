// The verdict of a regression cell, tiers 1 and 2 (worker/regress/verdict.h).
#include "worker/regress/verdict.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <set>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "worker/common/field_error.h"
#include "worker/stats/paired.h"
#include "worker/stats/stats.h"

namespace alicebench::regress {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// Above this an estimate of trials is no number a suite could run (and near int64's range).
constexpr double kMaxTrialsEstimate = 1e18;

absl::Status Invalid(const std::string& path, const std::string& description) {
  return FieldError(absl::StatusCode::kInvalidArgument, path, description);
}

// The trials of one side by trial index, after the checks CompareCell documents.
absl::StatusOr<std::map<int64_t, const TrialResult*>> IndexSide(const Side& s,
                                                                const std::string& name) {
  if (s.experiment == nullptr) return Invalid(name + ".experiment", "is missing");
  const int count = static_cast<int>(s.experiment->algorithms().size());
  if (s.algorithm < 0 || s.algorithm >= count) {
    return Invalid(name + ".algorithm", absl::StrCat(s.algorithm, " is outside [0, ", count, ")"));
  }
  std::map<int64_t, const TrialResult*> by_trial;
  for (size_t i = 0; i < s.trials.size(); ++i) {
    const TrialResult* r = s.trials[i];
    const std::string path = absl::StrCat(name, ".trials[", i, "]");
    if (r == nullptr) return Invalid(path, "is null");
    if (r->algorithm != s.algorithm) {
      return Invalid(path, absl::StrCat("is trial ", r->trial, " of algorithm ", r->algorithm,
                                        ", not of algorithm ", s.algorithm));
    }
    if (!by_trial.emplace(r->trial, r).second) {
      return Invalid(path, absl::StrCat("trial index ", r->trial, " is given twice"));
    }
  }
  return by_trial;
}

// The index of `step` in the experiment's checkpoint grid.
absl::StatusOr<size_t> ColumnOf(const Experiment& e, int64_t step, const std::string& name) {
  const std::vector<int64_t>& grid = e.checkpoints();
  const auto it = std::lower_bound(grid.begin(), grid.end(), step);
  if (it == grid.end() || *it != step) {
    return Invalid("step",
                   absl::StrCat(step, " is not a checkpoint of the ", name, "'s experiment"));
  }
  return static_cast<size_t>(it - grid.begin());
}

// The value a trial contributes, as the server's Compare: NaN (only from a non-finite state or
// a series shorter than the grid) ranks with the failures.
double Value(const Experiment& e, const TrialResult& r, Metric metric, size_t column) {
  const double v = MetricValue(e, r, metric, column);
  return std::isnan(v) ? kInf : v;
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return stats::QuantileSorted(v, 0.5);
}

bool SameBits(double a, double b) {
  return std::bit_cast<uint64_t>(a) == std::bit_cast<uint64_t>(b);
}

// The first (step, series) where two results of the same trial index differ (verdict.h,
// FirstDifference), walking the two grids' steps in ascending order.
std::optional<FirstDifference> Localise(const Experiment& eb, const TrialResult& b,
                                        const Experiment& ec, const TrialResult& c) {
  static constexpr std::pair<const char*, std::vector<double> TrialResult::*> kSeries[] = {
      {"cum_cost", &TrialResult::cum_cost},
      {"cum_comparator_cost", &TrialResult::cum_comparator_cost},
      {"x_norm2", &TrialResult::x_norm2},
      {"x_norminf", &TrialResult::x_norminf},
      {"u_norm2", &TrialResult::u_norm2}};
  const std::vector<int64_t>& gb = eb.checkpoints();
  const std::vector<int64_t>& gc = ec.checkpoints();
  std::optional<int64_t> one_grid_only;  // the first step on one grid only
  size_t i = 0, j = 0;
  while (i < gb.size() || j < gc.size()) {
    if (j == gc.size() || (i < gb.size() && gb[i] < gc[j])) {
      if (!one_grid_only) one_grid_only = gb[i];
      ++i;
      continue;
    }
    if (i == gb.size() || gc[j] < gb[i]) {
      if (!one_grid_only) one_grid_only = gc[j];
      ++j;
      continue;
    }
    const int64_t step = gb[i];
    for (const auto& [name, member] : kSeries) {
      const std::vector<double>& x = b.*member;
      const std::vector<double>& y = c.*member;
      const bool in_x = i < x.size(), in_y = j < y.size();
      if (in_x != in_y || (in_x && !SameBits(x[i], y[j]))) {
        return FirstDifference{b.trial, step, name};
      }
    }
    const bool in_x = i < b.counters.size(), in_y = j < c.counters.size();
    if (in_x != in_y || (in_x && !(b.counters[i] == c.counters[j]))) {
      return FirstDifference{b.trial, step, "counters"};
    }
    ++i;
    ++j;
  }
  if (b.outcome != c.outcome || b.failure_step != c.failure_step) {
    // The earlier failure step (a trial that did not fail has -1).
    int64_t step = std::max(b.failure_step, c.failure_step);
    if (b.failure_step >= 0 && c.failure_step >= 0) step = std::min(b.failure_step, c.failure_step);
    return FirstDifference{b.trial, step, "outcome"};
  }
  if (one_grid_only) return FirstDifference{b.trial, *one_grid_only, "checkpoints"};
  return std::nullopt;
}

bool IsSame(const CellComparison& c) {
  return c.changed_trials.empty() && c.only_baseline == 0 && c.only_candidate == 0;
}

// A Fisher test exists when some common trial failed and some did not (else scipy's table has
// a zero column and p = 1 whatever the data).
bool FisherTested(const CellComparison& c) {
  const int64_t failed = c.baseline_failed + c.candidate_failed;
  return failed > 0 && failed < 2 * c.common_trials;
}

// The p a test must reach on more trials for its BH q to fall below alpha: q scales with p at a
// fixed rank, so alpha p / q (alpha before adjustment, where q = p).
double TargetP(double p, double q, double alpha) {
  return (q > 0.0 && p > 0.0 && q >= p) ? alpha * p / q : alpha;
}

// trials_to_resolve of an UNKNOWN cell (verdict.h).
int64_t EstimateTrials(const CellComparison& c, const CellThresholds& t) {
  const int64_t n = c.common_trials;
  double best = kInf;
  if (std::fabs(c.median_difference) > c.margin && !(c.q_value < t.alpha)) {
    const double target = TargetP(c.wilcoxon_p, c.q_value, t.alpha);
    best = std::min(best, stats::TrialsToReach(n, 0.5 * c.wilcoxon_p, 0.5 * target));
  }
  if (FisherTested(c) && c.baseline_failed != c.candidate_failed && !(c.fisher_q < t.alpha)) {
    const double target = TargetP(c.fisher_p, c.fisher_q, t.alpha);
    best = std::min(best, stats::TrialsToReach(n, 0.5 * c.fisher_p, 0.5 * target));
  }
  if (std::fabs(c.median_difference) <= c.margin && std::isfinite(c.tost_p) &&
      !(c.tost_p < t.alpha)) {
    best = std::min(best, stats::TrialsToReach(n, c.tost_p, t.alpha));
  }
  if (!(best <= kMaxTrialsEstimate)) return -1;  // +inf or NaN: no way is open
  return std::max(n + 1, static_cast<int64_t>(std::ceil(best)));
}

std::string G(double x) { return absl::StrFormat("%.4g", x); }

// What changed, for every reason but SAME's.
std::string ChangeSummary(const CellComparison& c) {
  std::string s =
      absl::StrCat(c.changed_trials.size(), " of ", c.common_trials, " common trials changed");
  if (c.first_difference) {
    const FirstDifference& f = *c.first_difference;
    absl::StrAppend(&s, " (first: trial ", f.trial, ", step ", f.step, ", ", f.series, ")");
  }
  if (c.only_baseline > 0) absl::StrAppend(&s, ", ", c.only_baseline, " only in the baseline");
  if (c.only_candidate > 0) absl::StrAppend(&s, ", ", c.only_candidate, " only in the candidate");
  return s;
}

// The verdict rule of verdict.h from the cell's q-values; sets verdict, trials_to_resolve and
// reason.
void Decide(CellComparison* c, const CellThresholds& t) {
  c->trials_to_resolve = 0;
  if (IsSame(*c)) {
    c->verdict = Verdict::kSame;
    c->reason = absl::StrCat("bit-identical: all ", c->common_trials, " trials have equal digests");
    return;
  }
  const std::string alpha = G(t.alpha);
  const bool location = c->q_value < t.alpha && std::fabs(c->median_difference) > c->margin;
  const bool failures = FisherTested(*c) && c->fisher_q < t.alpha;
  std::string why = ChangeSummary(*c);
  if (location || failures) {
    const bool worse = (location && c->median_difference > 0.0) ||
                       (failures && c->candidate_failed > c->baseline_failed);
    c->verdict = worse ? Verdict::kWorse : Verdict::kBetter;
    if (location) {
      absl::StrAppend(&why, "; median difference ", absl::StrFormat("%+.4g", c->median_difference),
                      " (CI [", G(c->ci_lo), ", ", G(c->ci_hi), "]) beyond the margin ",
                      G(c->margin), ", Wilcoxon q = ", G(c->q_value), " < ", alpha);
    }
    if (failures) {
      absl::StrAppend(&why, "; failed trials ", c->baseline_failed, " -> ", c->candidate_failed,
                      " of ", c->common_trials, ", Fisher q = ", G(c->fisher_q), " < ", alpha);
    }
    c->reason = std::move(why);
    return;
  }
  if (c->tost_p < t.alpha && std::fabs(c->median_difference) <= c->margin) {
    c->verdict = Verdict::kEquivalent;
    absl::StrAppend(&why, "; no practical change: median difference ",
                    absl::StrFormat("%+.4g", c->median_difference), " within the margin ",
                    G(c->margin), ", TOST p = ", G(c->tost_p), " < ", alpha);
    if (c->baseline_failed != c->candidate_failed) {  // a reviewer sees them even so
      absl::StrAppend(&why, "; failed trials ", c->baseline_failed, " -> ", c->candidate_failed,
                      " of ", c->common_trials, ", not significant (Fisher q = ", G(c->fisher_q),
                      ")");
    }
    c->reason = std::move(why);
    return;
  }
  c->verdict = Verdict::kUnknown;
  c->trials_to_resolve = EstimateTrials(*c, t);
  absl::StrAppend(&why, "; not enough evidence: median difference ",
                  absl::StrFormat("%+.4g", c->median_difference), " (margin ", G(c->margin),
                  "), Wilcoxon q = ", G(c->q_value), ", TOST p = ", G(c->tost_p));
  if (FisherTested(*c)) {
    absl::StrAppend(&why, ", failed trials ", c->baseline_failed, " -> ", c->candidate_failed,
                    " (Fisher q = ", G(c->fisher_q), ")");
  }
  absl::StrAppend(&why, ", alpha ", alpha);
  if (c->trials_to_resolve > 0) {
    absl::StrAppend(&why, "; about ", c->trials_to_resolve, " common trials would resolve it");
  } else {
    absl::StrAppend(&why, "; no number of trials would resolve it at the observed effect");
  }
  c->reason = std::move(why);
}

}  // namespace

const char* VerdictName(Verdict v) {
  switch (v) {
    case Verdict::kSame:
      return "SAME";
    case Verdict::kBetter:
      return "BETTER";
    case Verdict::kWorse:
      return "WORSE";
    case Verdict::kEquivalent:
      return "EQUIVALENT";
    case Verdict::kUnknown:
      return "UNKNOWN";
    case Verdict::kEnvironmentChanged:
      return "ENVIRONMENT_CHANGED";
    case Verdict::kNondeterminism:
      return "NONDETERMINISM";
  }
  return "UNKNOWN";
}

absl::StatusOr<CellComparison> CompareCell(const Side& baseline, const Side& candidate,
                                           Metric metric, int64_t step, const CellThresholds& t,
                                           uint64_t bootstrap_seed, int resamples) {
  absl::StatusOr<std::map<int64_t, const TrialResult*>> base = IndexSide(baseline, "baseline");
  if (!base.ok()) return base.status();
  absl::StatusOr<std::map<int64_t, const TrialResult*>> cand = IndexSide(candidate, "candidate");
  if (!cand.ok()) return cand.status();
  const Experiment& eb = *baseline.experiment;
  const Experiment& ec = *candidate.experiment;
  absl::StatusOr<size_t> col_b = ColumnOf(eb, step, "baseline");
  if (!col_b.ok()) return col_b.status();
  absl::StatusOr<size_t> col_c = ColumnOf(ec, step, "candidate");
  if (!col_c.ok()) return col_c.status();
  if (metric == Metric::kRegretAvg) {
    for (const auto& [name, side] :
         {std::pair{"baseline", &baseline}, std::pair{"candidate", &candidate}}) {
      if (side->experiment->dynamics_of(side->algorithm).time_varying()) {
        return Invalid("metric", absl::StrCat("regret_avg is not defined when A_t varies (the ",
                                              name, "'s); use regret_path"));
      }
    }
  }
  if (!(t.delta >= 0.0) || !std::isfinite(t.delta)) {
    return Invalid("thresholds.delta", absl::StrCat(t.delta, " is not finite and >= 0"));
  }
  if (!(t.alpha > 0.0 && t.alpha < 1.0)) {
    return Invalid("thresholds.alpha", absl::StrCat(t.alpha, " is outside (0, 1)"));
  }
  if (resamples < 1) return Invalid("resamples", absl::StrCat(resamples, " is below 1"));

  CellComparison out;
  std::vector<double> vb, vc, d;
  const TrialResult* first_changed_b = nullptr;
  const TrialResult* first_changed_c = nullptr;
  for (const auto& [trial, rb] : *base) {
    const auto it = cand->find(trial);
    if (it == cand->end()) {
      ++out.only_baseline;
      continue;
    }
    const TrialResult* rc = it->second;
    ++out.common_trials;
    if (rb->digest == rc->digest) {
      ++out.identical_trials;
    } else {
      out.changed_trials.push_back(trial);  // ascending: the map is ordered
      if (first_changed_b == nullptr) {
        first_changed_b = rb;
        first_changed_c = rc;
      }
    }
    const double x = Value(eb, *rb, metric, *col_b), y = Value(ec, *rc, metric, *col_c);
    vb.push_back(x);
    vc.push_back(y);
    d.push_back(x == y ? 0.0 : y - x);  // both failed: equally bad, no difference
    for (const auto& [r, failed, diverged, algorithm_failed] :
         {std::tuple{rb, &out.baseline_failed, &out.baseline_diverged,
                     &out.baseline_algorithm_failed},
          std::tuple{rc, &out.candidate_failed, &out.candidate_diverged,
                     &out.candidate_algorithm_failed}}) {
      if (r->outcome == Outcome::kDiverged) ++*diverged;
      if (r->outcome == Outcome::kAlgorithmFailed) ++*algorithm_failed;
      if (r->outcome != Outcome::kOk) ++*failed;
    }
  }
  out.only_candidate = static_cast<int64_t>(cand->size()) - out.common_trials;
  if (out.common_trials == 0) {
    return Invalid("trials", absl::StrCat("no trial index is present on both sides (the "
                                          "baseline has ",
                                          base->size(), ", the candidate ", cand->size(), ")"));
  }
  if (first_changed_b != nullptr) {
    out.first_difference = Localise(eb, *first_changed_b, ec, *first_changed_c);
  }

  out.baseline_median = Median(vb);
  out.candidate_median = Median(vc);
  out.median_difference = Median(d);
  // Every resample of differences that are all zero (a SAME cell, the common case) has median
  // 0: the bootstrap's interval is [0, 0] without resampling.
  if (std::any_of(d.begin(), d.end(), [](double x) { return x != 0.0; })) {
    const stats::Interval ci =
        stats::BootstrapMedianCi(d, 1.0 - t.alpha, resamples, bootstrap_seed);
    out.ci_lo = ci.lo;
    out.ci_hi = ci.hi;
  }
  out.wilcoxon_p = stats::WilcoxonSignedRank(d).p_value;
  out.margin = t.delta * std::fabs(out.baseline_median);
  out.tost_p = stats::PairedTost(d, out.margin).p_value;
  out.fisher_p = stats::FisherExact(out.candidate_failed, out.common_trials - out.candidate_failed,
                                    out.baseline_failed, out.common_trials - out.baseline_failed)
                     .p_value;
  out.q_value = out.wilcoxon_p;
  out.fisher_q = out.fisher_p;
  Decide(&out, t);
  return out;
}

void AdjustAcrossCells(std::vector<CellComparison>* cells, const std::vector<CellThresholds>& t) {
  std::vector<double> family;
  std::vector<double*> slot;  // where each q-value of the family goes
  for (CellComparison& c : *cells) {
    c.q_value = c.wilcoxon_p;
    c.fisher_q = c.fisher_p;
    if (IsSame(c)) continue;
    family.push_back(c.wilcoxon_p);
    slot.push_back(&c.q_value);
    if (FisherTested(c)) {
      family.push_back(c.fisher_p);
      slot.push_back(&c.fisher_q);
    }
  }
  const std::vector<double> q = stats::BenjaminiHochberg(family);
  for (size_t k = 0; k < q.size(); ++k) *slot[k] = q[k];
  for (size_t i = 0; i < cells->size() && i < t.size(); ++i) {
    CellComparison& c = (*cells)[i];
    if (c.verdict == Verdict::kEnvironmentChanged || c.verdict == Verdict::kNondeterminism)
      continue;
    Decide(&c, t[i]);
  }
}

void ApplyReferenceArms(std::vector<CellComparison>* cells, const std::vector<int>& spec_of_cell,
                        const std::vector<bool>& is_reference, bool same_fingerprint) {
  const size_t n = std::min({cells->size(), spec_of_cell.size(), is_reference.size()});
  std::set<int> changed_specs;
  for (size_t i = 0; i < n; ++i) {
    if (is_reference[i] && !(*cells)[i].changed_trials.empty())
      changed_specs.insert(spec_of_cell[i]);
  }
  for (size_t i = 0; i < n; ++i) {
    CellComparison& c = (*cells)[i];
    if (c.changed_trials.empty() || !changed_specs.contains(spec_of_cell[i])) continue;
    if (c.verdict == Verdict::kEnvironmentChanged || c.verdict == Verdict::kNondeterminism)
      continue;
    const char* statistics = VerdictName(c.verdict);
    c.verdict = same_fingerprint ? Verdict::kNondeterminism : Verdict::kEnvironmentChanged;
    c.trials_to_resolve = 0;
    c.reason = absl::StrCat(
        same_fingerprint
            ? "a reference arm of this spec changed too, on the same platform fingerprint: "
              "the same build gave other bits (nondeterminism)"
            : "a reference arm of this spec changed too, and the platform fingerprints differ: "
              "the environment changed, not the algorithm",
        "; the statistics alone said ", statistics, ": ", c.reason);
  }
}

}  // namespace alicebench::regress
