// The v1 Regress API's edge (proto/alicebench/v1/regress.proto): resource names, the checks
// of each request naming the offending field (a suite's specs are validated as CreateJob
// validates a spec, under "suite.specs[i].spec."), the mapping of RegressStore's and
// RegressRuns' internal types to the API's messages, and the gRPC service over them, which
// server/server.cc registers.
#ifndef ALICEBENCH_SERVER_REGRESS_API_H_
#define ALICEBENCH_SERVER_REGRESS_API_H_

#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "alicebench/v1/regress.pb.h"
#include "alicebench/v1/regress_limits.h"  // kMaxSlotLength
#include "server/job_manager.h"
#include "server/regress_runs.h"
#include "server/regress_store.h"
#include "server/results.h"
#include "server/store.h"

namespace grpc {
class Service;
}

namespace alicebench {

// Bounds of a suite (each a field error beyond it).
inline constexpr int kMaxSuiteSpecs = 32;
inline constexpr int kMaxSuiteCells = 256;
inline constexpr int kMaxSuiteNameLength = 63;
inline constexpr size_t kMaxSuiteDescriptionBytes = 1000;
inline constexpr size_t kMaxBlessReasonBytes = 1000;
inline constexpr size_t kMaxBlessWhoBytes = 128;

// "suites/<name>" / "runs/<id>" (or the bare name or id) -> the name or id; InvalidArgument
// naming `field` otherwise.
absl::StatusOr<std::string> SuiteFromName(const std::string& name, const std::string& field);
absl::StatusOr<std::string> RunFromName(const std::string& name, const std::string& field);

// "spec/algorithm/METRIC@checkpoint", METRIC the v1::Metric name (e.g. REGRET_PATH).
std::string CellKey(const CellRecord& cell);

namespace regress_api {

// The calls of the Regress service (see regress.proto), each request checked here first.
class RegressApi {
 public:
  // Both must outlive this object.
  RegressApi(Store* store, JobManager* jobs)
      : db_(store), store_(store), jobs_(jobs), runs_(&store_, jobs), results_(store, jobs) {}

  absl::StatusOr<v1::Suite> CreateSuite(const v1::CreateSuiteRequest& req);
  absl::StatusOr<v1::Suite> GetSuite(const v1::GetSuiteRequest& req);
  absl::StatusOr<v1::ListSuitesResponse> ListSuites(const v1::ListSuitesRequest& req);
  absl::StatusOr<v1::Run> StartRun(const v1::StartRunRequest& req);
  absl::StatusOr<v1::Run> GetRun(const v1::GetRunRequest& req);
  absl::StatusOr<v1::ListRunsResponse> ListRuns(const v1::ListRunsRequest& req);
  absl::StatusOr<v1::Blessing> BlessRun(const v1::BlessRunRequest& req);
  absl::StatusOr<v1::GetCellHistoryResponse> GetCellHistory(const v1::GetCellHistoryRequest& req);
  absl::StatusOr<v1::CompareRunsResponse> CompareRuns(const v1::CompareRunsRequest& req);

 private:
  Store* db_;  // the trials CompareRuns loads
  RegressStore store_;
  JobManager* jobs_;
  RegressRuns runs_;
  ResultQueries results_;
};

// The gRPC service over a RegressApi of `store` and `jobs` (both must outlive it).
std::unique_ptr<grpc::Service> MakeService(Store* store, JobManager* jobs);

}  // namespace regress_api

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_REGRESS_API_H_
