// The result queries over a job's stored trials, on internal types: its curves, a page of its
// trials, one trial, and the comparison of two algorithms. server/results_api.h maps the v1
// API's requests and responses (GetCurves, ListTrials, GetTrial, Compare) to these. Curves come
// from worker/analysis/curves.h's ComputeCurves, the same code path as the local runner, so a
// curve from the service equals the engine's for the same trials.
//
// Errors name the query's field, which is the request's field of the same name ("at",
// "quantiles[2]"), with the reason and the BadRequest field of server/errors.h.
#ifndef ALICEBENCH_SERVER_RESULTS_H_
#define ALICEBENCH_SERVER_RESULTS_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "server/job_manager.h"
#include "server/store.h"
#include "worker/analysis/curves.h"
#include "worker/experiment/experiment.h"
#include "worker/model/trial.h"

namespace alicebench {

// The job a query reads (ResultQueries::Open).
struct JobResults {
  std::string id;
  std::shared_ptr<const Experiment> experiment;
  // Retention compacted it (docs/regress.md, Retention): curves come from its materialised
  // ones, and the queries that need its series (Trial, Compare) are FailedPrecondition.
  bool compacted = false;

  // The index of the algorithm labelled `label`: NotFound naming `field` (and the job's labels)
  // when the job has none of that label.
  absl::StatusOr<int> Algorithm(const std::string& label, const std::string& field) const;
};

struct CurvesQuery {
  // Algorithm indices (JobResults::Algorithm), a repeated one counted once; empty: every
  // algorithm, in the spec's order.
  std::vector<int> algorithms;
  CurveRequest curve;  // metric, quantiles, steps, CI level (ComputeCurves checks them)
};

struct AlgorithmCurveResult {
  AlgorithmCurve curve;
  std::vector<int64_t> damaged_trials;  // left out because their stored blobs do not decode
};

struct CurvesResult {
  JobState state = JobState::kQueued;  // read before the trials: SUCCEEDED has all of them
  Convention convention = Convention::kDean;
  double j_star = 0.0;                       // of the first schedule (NaN when A_t varies)
  std::vector<AlgorithmCurveResult> curves;  // in the query's order
  std::vector<std::string> warnings;         // one per algorithm with damaged trials
};

struct TrialsQuery {
  int algorithm = -1;  // an index (JobResults::Algorithm); -1: every algorithm
  int page_size = 0;   // > 0; the store caps it
  std::string page_token;
};

// One trial as a table shows it.
struct TrialRow {
  std::string algorithm;  // its label ("#<index>" for a stored index outside the job)
  int64_t trial = 0;
  uint64_t job_seed = 0;
  // None: the stored row is damaged (`problem` says how; the final values are then NaN and
  // the digest is the row's, not to be trusted).
  std::optional<Outcome> outcome;
  std::string problem;
  int64_t failure_step = -1;
  double final_cum_cost = 0.0;
  double final_regret_path = 0.0;
  double final_regret_avg = 0.0;  // NaN when A_t varies
  double final_x_norm2 = 0.0;
  std::optional<Counters> counters;  // at the last checkpoint (only a single trial's query)
  uint64_t digest = 0;
};

struct TrialsPage {
  std::vector<TrialRow> trials;
  std::string next_page_token;
};

struct TrialQuery {
  int algorithm = 0;  // an index (JobResults::Algorithm)
  int64_t trial = 0;  // in [0, trials)
};

struct TrialDetail {
  TrialRow summary;
  std::vector<int64_t> steps;  // the checkpoints the stored series reach
  TrialResult result;          // its stored series and counters
};

struct CompareQuery {
  int algorithm_a = 0, algorithm_b = 0;  // two different indices (JobResults::Algorithm)
  Metric metric = Metric::kRegretPath;
  std::optional<int64_t> at;  // a checkpoint step; none: the horizon
  double ci_level = 0.0;      // in (0, 1)
  int resamples = 0;          // in [1, kMaxResamples]
  uint64_t bootstrap_seed = 0;
};

struct Comparison {
  int64_t at = 0;
  int64_t pairs = 0;  // trial indices stored (and not damaged) for both
  double median_a = 0.0, median_b = 0.0;
  double median_difference = 0.0;   // over pairs of (a - b); both failed counts as 0
  double ci_lo = 0.0, ci_hi = 0.0;  // percentile bootstrap CI of median_difference
  double wilcoxon_statistic = 0.0, p_value = 0.0;
  int64_t nonzero_pairs = 0;
  int64_t a_lower = 0, b_lower = 0;  // pairs with a < b, with b < a
  int64_t damaged_a = 0, damaged_b = 0;
  std::vector<std::string> warnings;  // one per side with damaged trials
};

class ResultQueries {
 public:
  // A bootstrap of 100000 resamples over 100000 pairs is already ~10^10 draws; beyond that a
  // query could hold a server thread for minutes.
  static constexpr int kMaxResamples = 100'000;

  // Both must outlive this object.
  ResultQueries(Store* store, JobManager* jobs) : store_(store), jobs_(jobs) {}

  // The job `id` and its experiment; JobManager's errors (JOB_NOT_FOUND) otherwise.
  absl::StatusOr<JobResults> Open(const std::string& id);

  // The curves of the stored trials (of a finished job, the kept ones when there are), without
  // the damaged ones, which are counted and named. Of a compacted job, from its materialised
  // curves: the same bytes for a request they cover (server/compacted.h, CurveFromStored),
  // FailedPrecondition naming the field otherwise.
  absl::StatusOr<CurvesResult> Curves(const JobResults& job, const CurvesQuery& q);
  // A page of trial rows, ordered by algorithm (spec order), then trial.
  absl::StatusOr<TrialsPage> Trials(const JobResults& job, const TrialsQuery& q);
  // One stored trial; InvalidArgument (field `trial`) outside the job, NotFound when absent.
  absl::StatusOr<TrialDetail> Trial(const JobResults& job, const TrialQuery& q);
  // The paired comparison of two algorithms at one checkpoint over the trial indices stored
  // for both; FailedPrecondition when there is none.
  absl::StatusOr<Comparison> Compare(const JobResults& job, const CompareQuery& q);

 private:
  Store* store_;
  JobManager* jobs_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_RESULTS_H_
