// The v1 API's view of results, the edge between the gRPC handlers (server/server.cc) and
// ResultQueries (server/results.h, which knows nothing of the API): the Results service's calls
// (request -> its checks and defaults -> internal query -> ResultQueries -> v1 message), and
// the conversions of metrics and outcomes. The checks of a request that concern the API (an
// unknown metric, the number of quantiles, the page size) are made here, in the order a
// request's fields have always been checked; the job's errors come first.
#ifndef ALICEBENCH_SERVER_RESULTS_API_H_
#define ALICEBENCH_SERVER_RESULTS_API_H_

#include "absl/status/statusor.h"
#include "alicebench/v1/service.pb.h"
#include "server/results.h"
#include "worker/analysis/curves.h"
#include "worker/model/trial.h"

namespace alicebench {

// v1::Metric <-> the engine's (METRIC_UNSPECIFIED is REGRET_PATH).
Metric MetricFromProto(v1::Metric m);
v1::Metric MetricToProto(Metric m);
v1::Outcome OutcomeToProto(Outcome o);

// The Results service over `queries`: jobs are "jobs/<id>" or "<id>" (InvalidArgument naming
// the field `job` otherwise), algorithms are labels (NotFound naming their field otherwise).
namespace results_api {

absl::StatusOr<v1::GetCurvesResponse> GetCurves(ResultQueries& queries,
                                                const v1::GetCurvesRequest& req);
absl::StatusOr<v1::ListTrialsResponse> ListTrials(ResultQueries& queries,
                                                  const v1::ListTrialsRequest& req);
absl::StatusOr<v1::Trial> GetTrial(ResultQueries& queries, const v1::GetTrialRequest& req);
absl::StatusOr<v1::CompareResponse> Compare(ResultQueries& queries, const v1::CompareRequest& req);

}  // namespace results_api

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_RESULTS_API_H_
