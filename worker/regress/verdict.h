// The verdict of one regression cell (issue 13): a (spec, algorithm, metric, checkpoint) of a
// candidate run against the same cell of a baseline run, from the trials alone. Pure
// computation: no gRPC, no SQLite; the suites/runs API builds on it.
//
// Tier 1, exact. Every trial is a function of (seed, trial index), so equal per-trial digests
// on every common trial index, and no trial index on one side only, is SAME: bit-identical, with
// the count. No statistics, no false alarm possible.
//
// Tier 2, results changed. Otherwise the changed trials are listed and the first difference is
// localised (the smallest changed trial index, the first checkpoint step where a stored series
// differs, and which series). Then, paired over the common trial indices, with
// d = candidate - baseline at the cell's step (lower is better for every metric; a failed
// trial's value is +inf from its failure step on, and a pair where both are +inf counts as
// d = 0, as the server's Compare):
//   - the median of d with a percentile bootstrap CI at level 1 - alpha (stats::BootstrapMedianCi),
//   - the two-sided Wilcoxon signed-rank p of d (the location test),
//   - TOST against the margin m = delta * |baseline median| (stats::PairedTost),
//   - the failures (DIVERGED + ALGORITHM_FAILED) of each side with Fisher's exact test of the
//     table [[candidate failed, candidate ok], [baseline failed, baseline ok]]. A failure is the
//     trial's outcome over its whole horizon, also when it failed after the cell's step.
// The verdict, with q the Benjamini-Hochberg q-value of a p-value (q = p before
// AdjustAcrossCells), exactly:
//   location = q(Wilcoxon) < alpha and |median difference| > m
//   failures = q(Fisher) < alpha (only when some trial failed and some did not: else no test)
//   if location or failures:
//     WORSE  if the change that is significant is for the worse (location: median difference
//            > 0; failures: the candidate failed more), or if both are significant and either
//            is for the worse (a gate must not pass a regression that an improvement hides);
//     BETTER otherwise;
//   else if TOST p < alpha (raw: equivalence claims are not adjusted) and |median difference|
//            <= m:  EQUIVALENT (bits changed, no practical change). The signed-rank tests
//            locate the pseudo-median of d, which can sit inside the margin while the median
//            does not: the second condition keeps the verdict and the median it reports
//            consistent;
//   else UNKNOWN, with trials_to_resolve.
// A margin that is 0 or not finite (baseline median 0 or +inf) gives no TOST (tost_p NaN):
// such a cell is never EQUIVALENT, and a location change then needs |median difference| > m.
//
// trials_to_resolve (UNKNOWN only) estimates the number of common trials at which the observed
// effects would decide the cell, by stats::TrialsToReach (z statistics growing as sqrt(n): the
// new trials behave like the observed ones, including the share of identical pairs; the normal
// approximation throughout). The smallest n over the ways the cell can resolve:
//   - the location test reaching q < alpha, when |median difference| > m (its p target is
//     alpha p / q, which is alpha before adjustment: BH's q scales with p at a fixed rank);
//   - the failure test reaching q < alpha, when the failure counts differ (target alpha p / q);
//   - TOST reaching p < alpha, when |median difference| <= m and m is positive and finite.
// Two-sided p-values and targets enter halved. It is > common_trials, or -1 when no way is
// open (the observed effects have no direction under this approximation).
//
// Reference arms. The reference arm of a spec (`optimal`, or any arm the suite marks) measures
// the environment, not an algorithm: when it changed, every changed cell of its spec is
// ENVIRONMENT_CHANGED when the two runs' platform fingerprints differ (compiler, BLAS: the
// platform explains it), NONDETERMINISM when they are equal (the same build gave other bits).
#ifndef ALICEBENCH_WORKER_REGRESS_VERDICT_H_
#define ALICEBENCH_WORKER_REGRESS_VERDICT_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "worker/analysis/curves.h"
#include "worker/experiment/experiment.h"
#include "worker/model/trial.h"

namespace alicebench::regress {

enum class Verdict {
  kSame,
  kBetter,
  kWorse,
  kEquivalent,
  kUnknown,
  kEnvironmentChanged,
  kNondeterminism,
};
// "SAME", "BETTER", "WORSE", "EQUIVALENT", "UNKNOWN", "ENVIRONMENT_CHANGED", "NONDETERMINISM".
const char* VerdictName(Verdict v);

struct CellThresholds {
  // The smallest relative change that matters: margin m = delta * |baseline median|.
  double delta = 0.05;
  // The significance level (after Benjamini-Hochberg across the suite's cells).
  double alpha = 0.05;
};

// One run's trials of one algorithm.
struct Side {
  const Experiment* experiment = nullptr;  // for MetricValue and the checkpoint grid
  int algorithm = 0;                       // index into experiment->algorithms()
  std::vector<const TrialResult*> trials;  // any subset of trial indices, any order, each once
};

// Where the results first differ. series is one of "cum_cost", "cum_comparator_cost",
// "x_norm2", "x_norminf", "u_norm2", "counters" (compared in this order at each step), or
// "outcome" (outcome or failure step differ, the series do not: step is the earlier failure
// step), or "checkpoints" (the two grids differ and the series agree on the common steps: step
// is the first step on one grid only).
struct FirstDifference {
  int64_t trial = 0;
  int64_t step = 0;
  std::string series;
};

struct CellComparison {
  Verdict verdict = Verdict::kUnknown;  // after CompareCell: SAME / BETTER / WORSE / EQUIVALENT /
                                        // UNKNOWN (before BH and the reference rules)
  int64_t common_trials = 0;            // trial indices present on both sides
  int64_t identical_trials = 0;         // of those, equal digests
  std::vector<int64_t> changed_trials;  // trial indices whose digests differ, ascending (all)
  // The smallest changed trial's first difference; nullopt when no trial changed, or when the
  // digests differ but no stored series, outcome or step does (a digest computed elsewhere).
  std::optional<FirstDifference> first_difference;
  int64_t only_baseline = 0, only_candidate = 0;  // trial indices on one side only

  // Paired statistics over the common trials, d = candidate - baseline at the cell's step.
  double baseline_median = 0.0, candidate_median = 0.0, median_difference = 0.0;
  double ci_lo = 0.0, ci_hi = 0.0;  // bootstrap CI of the median difference, level 1 - alpha
  double wilcoxon_p = 1.0;          // two-sided
  double tost_p = 1.0;              // NaN when the margin is 0 or not finite
  double margin = 0.0;              // delta * |baseline median|

  // Failures over the common trials: DIVERGED + ALGORITHM_FAILED, and split per outcome.
  int64_t baseline_failed = 0, candidate_failed = 0;
  int64_t baseline_diverged = 0, candidate_diverged = 0;
  int64_t baseline_algorithm_failed = 0, candidate_algorithm_failed = 0;
  double fisher_p = 1.0;  // scipy's two-sided fisher_exact: 1 when nothing (or all) failed

  // Benjamini-Hochberg q-values of wilcoxon_p and fisher_p (AdjustAcrossCells; = p before it,
  // and for a SAME cell).
  double q_value = 1.0;
  double fisher_q = 1.0;
  int64_t trials_to_resolve = 0;  // UNKNOWN only: the estimate above (or -1), else 0
  std::string reason;             // one line a reviewer reads: why this verdict
};

// Compares the cell (metric at `step`) of `candidate` against `baseline`, and decides with the
// raw p-values (q = p). `bootstrap_seed` and `resamples` are the CI's (identical on every
// machine). InvalidArgument naming the field (worker/common/field_error.h) for: a side without
// an experiment, an algorithm index out of range, a trial that is null, of another algorithm or
// given twice, a step that is not a checkpoint of both experiments, regret_avg where A_t
// varies, thresholds out of range (delta >= 0 and finite, 0 < alpha < 1), resamples < 1, and no
// common trial index.
absl::StatusOr<CellComparison> CompareCell(const Side& baseline, const Side& candidate,
                                           Metric metric, int64_t step, const CellThresholds& t,
                                           uint64_t bootstrap_seed, int resamples);

// Benjamini-Hochberg (stats::BenjaminiHochberg) over one family: the Wilcoxon p of every cell
// that is not SAME and the Fisher p of those of them where a test exists (some trial failed and
// some did not); q_value and fisher_q are set from it (= p for the others), then each such
// cell's BETTER / WORSE / EQUIVALENT / UNKNOWN, trials_to_resolve and reason are decided again
// from its q-values with its own thresholds t[i]. Cells already ENVIRONMENT_CHANGED or
// NONDETERMINISM keep their verdict. REQUIRES: t->size() == cells->size(). Idempotent.
void AdjustAcrossCells(std::vector<CellComparison>* cells, const std::vector<CellThresholds>& t);

// Reference arms: cell i belongs to spec spec_of_cell[i] and is a reference arm's cell when
// is_reference[i]. If a reference arm's cell of a spec changed (some trial's digest differs),
// every changed cell of that spec, the reference's own included, becomes ENVIRONMENT_CHANGED
// when the two runs' platform fingerprints differ (same_fingerprint false), NONDETERMINISM when
// they are equal; its reason says so. Unchanged cells keep their verdict. Call it after
// AdjustAcrossCells. REQUIRES: spec_of_cell and is_reference have cells->size() entries.
void ApplyReferenceArms(std::vector<CellComparison>* cells, const std::vector<int>& spec_of_cell,
                        const std::vector<bool>& is_reference, bool same_fingerprint);

}  // namespace alicebench::regress

#endif  // ALICEBENCH_WORKER_REGRESS_VERDICT_H_
