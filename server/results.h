// The result queries of the API (GetCurves, ListTrials, GetTrial, Compare), from the stored
// trials. Curves come from worker/analysis/curves.h's ComputeCurves, the same code path as the local
// runner, so a curve from the service equals the engine's for the same trials.
#ifndef ALICEBENCH_SERVER_RESULTS_H_
#define ALICEBENCH_SERVER_RESULTS_H_

#include "absl/status/statusor.h"
#include "alicebench/v1/service.pb.h"
#include "server/job_manager.h"
#include "server/store.h"
#include "worker/analysis/curves.h"

namespace alicebench {

// v1::Metric <-> the engine's (METRIC_UNSPECIFIED is REGRET_PATH).
Metric MetricFromProto(v1::Metric m);
v1::Metric MetricToProto(Metric m);
v1::Outcome OutcomeToProto(Outcome o);

class ResultQueries {
 public:
  // Both must outlive this object.
  ResultQueries(Store* store, JobManager* jobs) : store_(store), jobs_(jobs) {}

  absl::StatusOr<v1::GetCurvesResponse> GetCurves(const v1::GetCurvesRequest& req);
  absl::StatusOr<v1::ListTrialsResponse> ListTrials(const v1::ListTrialsRequest& req);
  absl::StatusOr<v1::Trial> GetTrial(const v1::GetTrialRequest& req);
  absl::StatusOr<v1::CompareResponse> Compare(const v1::CompareRequest& req);

 private:
  Store* store_;
  JobManager* jobs_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_RESULTS_H_
