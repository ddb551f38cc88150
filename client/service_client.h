// A typed client of the alicebench service with a deadline on every call. gRPC statuses come
// back as absl::Status carrying the server's AIP-193 details (ErrorInfo reason, BadRequest
// field) as payloads, read with ErrorReason() / ErrorField().
#ifndef ALICEBENCH_CLIENT_SERVICE_CLIENT_H_
#define ALICEBENCH_CLIENT_SERVICE_CLIENT_H_

#include <functional>
#include <memory>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "alicebench/v1/regress.grpc.pb.h"
#include "alicebench/v1/service.grpc.pb.h"
#include "client/channel.h"

namespace grpc {
class Channel;
class Status;
}  // namespace grpc

namespace alicebench {

// grpc::Status -> absl::Status with the details as payloads (same type URLs as the server).
absl::Status FromGrpcStatus(const grpc::Status& s);
// The ErrorInfo reason / the first BadRequest field of a status from the service, or "".
std::string ErrorReason(const absl::Status& s);
std::string ErrorField(const absl::Status& s);
// "INVALID_ARGUMENT (INVALID_SPEC) spec.system.A: expected 3x3, got 3x2" for the CLI.
std::string DescribeRpcError(const absl::Status& s);

class ServiceClient {
 public:
  // `deadline` bounds every unary call; WaitJob adds its own timeout; a WatchJob stream is
  // reopened every `watch_deadline` (so no call is ever unbounded, whatever the job's length).
  ServiceClient(std::shared_ptr<grpc::Channel> channel, absl::Duration deadline,
                absl::Duration watch_deadline = absl::Minutes(10));
  // A plaintext channel to host:port (tests, and `alicebench run`'s own loopback server).
  static std::unique_ptr<ServiceClient> Connect(const std::string& address,
                                                absl::Duration deadline);
  // A channel made by MakeChannel.
  static absl::StatusOr<std::unique_ptr<ServiceClient>> Connect(const std::string& address,
                                                                absl::Duration deadline,
                                                                const ChannelOptions& options);

  absl::StatusOr<v1::Job> CreateJob(const v1::CreateJobRequest& req);
  absl::StatusOr<v1::Job> GetJob(const std::string& name, v1::JobView view = v1::BASIC);
  absl::StatusOr<v1::ListJobsResponse> ListJobs(const v1::ListJobsRequest& req);
  absl::StatusOr<v1::Job> CancelJob(const std::string& name);
  absl::Status DeleteJob(const std::string& name);
  absl::StatusOr<v1::Job> ResumeJob(const std::string& name);
  absl::StatusOr<v1::Job> WaitJob(const std::string& name, absl::Duration timeout);
  // Streams progress to `on_progress` until the job is terminal (the last message carries the
  // terminal state); returns that last message.
  absl::StatusOr<v1::JobProgress> WatchJob(
      const std::string& name, const std::function<void(const v1::JobProgress&)>& on_progress);

  absl::StatusOr<v1::GetCurvesResponse> GetCurves(const v1::GetCurvesRequest& req);
  absl::StatusOr<v1::ListTrialsResponse> ListTrials(const v1::ListTrialsRequest& req);
  absl::StatusOr<v1::Trial> GetTrial(const v1::GetTrialRequest& req);
  absl::StatusOr<v1::CompareResponse> Compare(const v1::CompareRequest& req);

  absl::StatusOr<v1::BackupResponse> Backup(const std::string& destination);
  // Every job's results and PRAGMA integrity_check, or (`job` set) that job's results only.
  absl::StatusOr<v1::CheckResponse> Check(const std::string& job = "");
  absl::StatusOr<v1::RepairJobResponse> RepairJob(const std::string& job, bool validate_only);
  // Admin.Compact: each run's message to `on_run` as the server decides it; returns the last
  // message (the totals). The whole stream is bounded by the client's deadline.
  absl::StatusOr<v1::CompactProgress> Compact(
      const v1::CompactRequest& req, const std::function<void(const v1::RunCompaction&)>& on_run);

  // The Regress service (regress.proto).
  absl::StatusOr<v1::Suite> CreateSuite(const v1::CreateSuiteRequest& req);
  absl::StatusOr<v1::Suite> GetSuite(const std::string& name);
  absl::StatusOr<v1::ListSuitesResponse> ListSuites(const v1::ListSuitesRequest& req);
  absl::StatusOr<v1::Run> StartRun(const v1::StartRunRequest& req);
  absl::StatusOr<v1::Run> GetRun(const std::string& name);
  absl::StatusOr<v1::ListRunsResponse> ListRuns(const v1::ListRunsRequest& req);
  absl::StatusOr<v1::Blessing> BlessRun(const v1::BlessRunRequest& req);
  absl::StatusOr<v1::GetCellHistoryResponse> GetCellHistory(const v1::GetCellHistoryRequest& req);
  absl::StatusOr<v1::CompareRunsResponse> CompareRuns(const v1::CompareRunsRequest& req);

 private:
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Jobs::Stub> jobs_;
  std::unique_ptr<v1::Results::Stub> results_;
  std::unique_ptr<v1::Admin::Stub> admin_;
  std::unique_ptr<v1::Regress::Stub> regress_;
  absl::Duration deadline_;
  absl::Duration watch_deadline_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_SERVICE_CLIENT_H_
