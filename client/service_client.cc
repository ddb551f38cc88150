#include "client/service_client.h"

#include <chrono>
#include <utility>

#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "alicebench/v1/rpc_status.pb.h"
#include "grpcpp/grpcpp.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

constexpr char kErrorInfoUrl[] = "type.googleapis.com/google.rpc.ErrorInfo";
constexpr char kBadRequestUrl[] = "type.googleapis.com/google.rpc.BadRequest";
// WaitJob's own timeout plus this margin is the call's deadline (the server answers just
// before the deadline with the job as it is).
constexpr absl::Duration kWaitMargin = absl::Seconds(5);

void SetDeadline(grpc::ClientContext* ctx, absl::Duration d) {
  ctx->set_deadline(std::chrono::system_clock::now() + absl::ToChronoMilliseconds(d));
}

template <typename Req, typename Resp, typename Fn>
absl::StatusOr<Resp> Call(Fn fn, const Req& req, absl::Duration deadline) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, deadline);
  Resp resp;
  grpc::Status s = fn(&ctx, req, &resp);
  if (!s.ok()) return FromGrpcStatus(s);
  return resp;
}

const char* CodeName(absl::StatusCode c) {
  switch (c) {
    case absl::StatusCode::kOk: return "OK";
    case absl::StatusCode::kCancelled: return "CANCELLED";
    case absl::StatusCode::kUnknown: return "UNKNOWN";
    case absl::StatusCode::kInvalidArgument: return "INVALID_ARGUMENT";
    case absl::StatusCode::kDeadlineExceeded: return "DEADLINE_EXCEEDED";
    case absl::StatusCode::kNotFound: return "NOT_FOUND";
    case absl::StatusCode::kAlreadyExists: return "ALREADY_EXISTS";
    case absl::StatusCode::kPermissionDenied: return "PERMISSION_DENIED";
    case absl::StatusCode::kResourceExhausted: return "RESOURCE_EXHAUSTED";
    case absl::StatusCode::kFailedPrecondition: return "FAILED_PRECONDITION";
    case absl::StatusCode::kAborted: return "ABORTED";
    case absl::StatusCode::kOutOfRange: return "OUT_OF_RANGE";
    case absl::StatusCode::kUnimplemented: return "UNIMPLEMENTED";
    case absl::StatusCode::kInternal: return "INTERNAL";
    case absl::StatusCode::kUnavailable: return "UNAVAILABLE";
    case absl::StatusCode::kDataLoss: return "DATA_LOSS";
    case absl::StatusCode::kUnauthenticated: return "UNAUTHENTICATED";
    default: return "UNKNOWN";
  }
}

}  // namespace

absl::Status FromGrpcStatus(const grpc::Status& s) {
  if (s.ok()) return absl::OkStatus();
  absl::Status out(static_cast<absl::StatusCode>(static_cast<int>(s.error_code())),
                   s.error_message());
  v1::RpcStatus details;
  if (!s.error_details().empty() && details.ParseFromString(s.error_details())) {
    for (const auto& any : details.details()) {
      out.SetPayload(any.type_url(), absl::Cord(any.value()));
    }
  }
  return out;
}

std::string ErrorReason(const absl::Status& s) {
  absl::optional<absl::Cord> p = s.GetPayload(kErrorInfoUrl);
  v1::ErrorInfo info;
  if (!p || !info.ParseFromString(std::string(*p))) return "";
  return info.reason();
}

std::string ErrorField(const absl::Status& s) {
  absl::optional<absl::Cord> p = s.GetPayload(kBadRequestUrl);
  v1::BadRequest bad;
  if (!p || !bad.ParseFromString(std::string(*p)) || bad.field_violations_size() == 0) return "";
  return bad.field_violations(0).field();
}

std::string DescribeRpcError(const absl::Status& s) {
  const std::string reason = ErrorReason(s);
  return absl::StrCat(CodeName(s.code()), reason.empty() ? "" : absl::StrCat(" (", reason, ")"),
                      ": ", s.message());
}

ServiceClient::ServiceClient(std::shared_ptr<grpc::Channel> channel, absl::Duration deadline,
                             absl::Duration watch_deadline)
    : channel_(std::move(channel)),
      jobs_(v1::Jobs::NewStub(channel_)),
      results_(v1::Results::NewStub(channel_)),
      admin_(v1::Admin::NewStub(channel_)),
      regress_(v1::Regress::NewStub(channel_)),
      deadline_(deadline),
      watch_deadline_(watch_deadline) {}

std::unique_ptr<ServiceClient> ServiceClient::Connect(const std::string& address,
                                                      absl::Duration deadline) {
  return std::make_unique<ServiceClient>(MakePlaintextChannel(address), deadline);
}

absl::StatusOr<std::unique_ptr<ServiceClient>> ServiceClient::Connect(
    const std::string& address, absl::Duration deadline, const ChannelOptions& options) {
  AB_ASSIGN_OR_RETURN(std::shared_ptr<grpc::Channel> channel, MakeChannel(address, options));
  return std::make_unique<ServiceClient>(std::move(channel), deadline);
}

absl::StatusOr<v1::Job> ServiceClient::CreateJob(const v1::CreateJobRequest& req) {
  return Call<v1::CreateJobRequest, v1::Job>(
      [this](grpc::ClientContext* c, const v1::CreateJobRequest& r, v1::Job* o) {
        return jobs_->CreateJob(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::Job> ServiceClient::GetJob(const std::string& name, v1::JobView view) {
  v1::GetJobRequest req;
  req.set_name(name);
  req.set_view(view);
  return Call<v1::GetJobRequest, v1::Job>(
      [this](grpc::ClientContext* c, const v1::GetJobRequest& r, v1::Job* o) {
        return jobs_->GetJob(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::ListJobsResponse> ServiceClient::ListJobs(const v1::ListJobsRequest& req) {
  return Call<v1::ListJobsRequest, v1::ListJobsResponse>(
      [this](grpc::ClientContext* c, const v1::ListJobsRequest& r, v1::ListJobsResponse* o) {
        return jobs_->ListJobs(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::Job> ServiceClient::CancelJob(const std::string& name) {
  v1::CancelJobRequest req;
  req.set_name(name);
  return Call<v1::CancelJobRequest, v1::Job>(
      [this](grpc::ClientContext* c, const v1::CancelJobRequest& r, v1::Job* o) {
        return jobs_->CancelJob(c, r, o);
      },
      req, deadline_);
}

absl::Status ServiceClient::DeleteJob(const std::string& name) {
  v1::DeleteJobRequest req;
  req.set_name(name);
  return Call<v1::DeleteJobRequest, google::protobuf::Empty>(
             [this](grpc::ClientContext* c, const v1::DeleteJobRequest& r,
                    google::protobuf::Empty* o) { return jobs_->DeleteJob(c, r, o); },
             req, deadline_)
      .status();
}

absl::StatusOr<v1::Job> ServiceClient::ResumeJob(const std::string& name) {
  v1::ResumeJobRequest req;
  req.set_name(name);
  return Call<v1::ResumeJobRequest, v1::Job>(
      [this](grpc::ClientContext* c, const v1::ResumeJobRequest& r, v1::Job* o) {
        return jobs_->ResumeJob(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::Job> ServiceClient::WaitJob(const std::string& name, absl::Duration timeout) {
  v1::WaitJobRequest req;
  req.set_name(name);
  const int64_t ms = absl::ToInt64Milliseconds(timeout);
  req.mutable_timeout()->set_seconds(ms / 1000);
  req.mutable_timeout()->set_nanos(static_cast<int32_t>((ms % 1000) * 1'000'000));
  return Call<v1::WaitJobRequest, v1::Job>(
      [this](grpc::ClientContext* c, const v1::WaitJobRequest& r, v1::Job* o) {
        return jobs_->WaitJob(c, r, o);
      },
      req, timeout + kWaitMargin);
}

absl::StatusOr<v1::JobProgress> ServiceClient::WatchJob(
    const std::string& name, const std::function<void(const v1::JobProgress&)>& on_progress) {
  v1::WatchJobRequest req;
  req.set_name(name);
  for (;;) {
    grpc::ClientContext ctx;
    SetDeadline(&ctx, watch_deadline_);
    std::unique_ptr<grpc::ClientReader<v1::JobProgress>> reader = jobs_->WatchJob(&ctx, req);
    v1::JobProgress p, last;
    bool any = false;
    while (reader->Read(&p)) {
      any = true;
      if (on_progress) on_progress(p);
      last = p;
    }
    grpc::Status s = reader->Finish();
    const bool terminal = last.state() == v1::Job::SUCCEEDED ||
                          last.state() == v1::Job::FAILED || last.state() == v1::Job::CANCELLED;
    if (s.ok() && any && terminal) return last;
    if (!s.ok() && s.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED) {
      return FromGrpcStatus(s);
    }
    if (s.ok() && !terminal) {
      return absl::InternalError("WatchJob ended before the job reached a terminal state");
    }
    // The stream's deadline passed while the job runs: reopen it.
  }
}

absl::StatusOr<v1::GetCurvesResponse> ServiceClient::GetCurves(const v1::GetCurvesRequest& req) {
  return Call<v1::GetCurvesRequest, v1::GetCurvesResponse>(
      [this](grpc::ClientContext* c, const v1::GetCurvesRequest& r, v1::GetCurvesResponse* o) {
        return results_->GetCurves(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::ListTrialsResponse> ServiceClient::ListTrials(
    const v1::ListTrialsRequest& req) {
  return Call<v1::ListTrialsRequest, v1::ListTrialsResponse>(
      [this](grpc::ClientContext* c, const v1::ListTrialsRequest& r, v1::ListTrialsResponse* o) {
        return results_->ListTrials(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::Trial> ServiceClient::GetTrial(const v1::GetTrialRequest& req) {
  return Call<v1::GetTrialRequest, v1::Trial>(
      [this](grpc::ClientContext* c, const v1::GetTrialRequest& r, v1::Trial* o) {
        return results_->GetTrial(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::CompareResponse> ServiceClient::Compare(const v1::CompareRequest& req) {
  return Call<v1::CompareRequest, v1::CompareResponse>(
      [this](grpc::ClientContext* c, const v1::CompareRequest& r, v1::CompareResponse* o) {
        return results_->Compare(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::BackupResponse> ServiceClient::Backup(const std::string& destination) {
  v1::BackupRequest req;
  req.set_destination(destination);
  return Call<v1::BackupRequest, v1::BackupResponse>(
      [this](grpc::ClientContext* c, const v1::BackupRequest& r, v1::BackupResponse* o) {
        return admin_->Backup(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::CheckResponse> ServiceClient::Check(const std::string& job) {
  v1::CheckRequest req;
  req.set_job(job);
  return Call<v1::CheckRequest, v1::CheckResponse>(
      [this](grpc::ClientContext* c, const v1::CheckRequest& r, v1::CheckResponse* o) {
        return admin_->Check(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::RepairJobResponse> ServiceClient::RepairJob(const std::string& job,
                                                               bool validate_only) {
  v1::RepairJobRequest req;
  req.set_job(job);
  req.set_validate_only(validate_only);
  return Call<v1::RepairJobRequest, v1::RepairJobResponse>(
      [this](grpc::ClientContext* c, const v1::RepairJobRequest& r, v1::RepairJobResponse* o) {
        return admin_->RepairJob(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::CompactProgress> ServiceClient::Compact(
    const v1::CompactRequest& req, const std::function<void(const v1::RunCompaction&)>& on_run) {
  grpc::ClientContext ctx;
  SetDeadline(&ctx, deadline_);
  std::unique_ptr<grpc::ClientReader<v1::CompactProgress>> reader = admin_->Compact(&ctx, req);
  v1::CompactProgress p, last;
  while (reader->Read(&p)) {
    if (p.has_run() && on_run) on_run(p.run());
    last = p;
  }
  grpc::Status s = reader->Finish();
  if (!s.ok()) return FromGrpcStatus(s);
  if (!last.done()) return absl::InternalError("Compact ended before its totals");
  return last;
}

absl::StatusOr<v1::Suite> ServiceClient::CreateSuite(const v1::CreateSuiteRequest& req) {
  return Call<v1::CreateSuiteRequest, v1::Suite>(
      [this](grpc::ClientContext* c, const v1::CreateSuiteRequest& r, v1::Suite* o) {
        return regress_->CreateSuite(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::Suite> ServiceClient::GetSuite(const std::string& name) {
  v1::GetSuiteRequest req;
  req.set_name(name);
  return Call<v1::GetSuiteRequest, v1::Suite>(
      [this](grpc::ClientContext* c, const v1::GetSuiteRequest& r, v1::Suite* o) {
        return regress_->GetSuite(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::ListSuitesResponse> ServiceClient::ListSuites(const v1::ListSuitesRequest& req) {
  return Call<v1::ListSuitesRequest, v1::ListSuitesResponse>(
      [this](grpc::ClientContext* c, const v1::ListSuitesRequest& r, v1::ListSuitesResponse* o) {
        return regress_->ListSuites(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::Run> ServiceClient::StartRun(const v1::StartRunRequest& req) {
  return Call<v1::StartRunRequest, v1::Run>(
      [this](grpc::ClientContext* c, const v1::StartRunRequest& r, v1::Run* o) {
        return regress_->StartRun(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::Run> ServiceClient::GetRun(const std::string& name) {
  v1::GetRunRequest req;
  req.set_name(name);
  return Call<v1::GetRunRequest, v1::Run>([this](grpc::ClientContext* c, const v1::GetRunRequest& r,
                                                 v1::Run* o) { return regress_->GetRun(c, r, o); },
                                          req, deadline_);
}

absl::StatusOr<v1::ListRunsResponse> ServiceClient::ListRuns(const v1::ListRunsRequest& req) {
  return Call<v1::ListRunsRequest, v1::ListRunsResponse>(
      [this](grpc::ClientContext* c, const v1::ListRunsRequest& r, v1::ListRunsResponse* o) {
        return regress_->ListRuns(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::Blessing> ServiceClient::BlessRun(const v1::BlessRunRequest& req) {
  return Call<v1::BlessRunRequest, v1::Blessing>(
      [this](grpc::ClientContext* c, const v1::BlessRunRequest& r, v1::Blessing* o) {
        return regress_->BlessRun(c, r, o);
      },
      req, deadline_);
}

absl::StatusOr<v1::GetCellHistoryResponse> ServiceClient::GetCellHistory(
    const v1::GetCellHistoryRequest& req) {
  return Call<v1::GetCellHistoryRequest, v1::GetCellHistoryResponse>(
      [this](grpc::ClientContext* c, const v1::GetCellHistoryRequest& r,
             v1::GetCellHistoryResponse* o) { return regress_->GetCellHistory(c, r, o); },
      req, deadline_);
}

absl::StatusOr<v1::CompareRunsResponse> ServiceClient::CompareRuns(
    const v1::CompareRunsRequest& req) {
  return Call<v1::CompareRunsRequest, v1::CompareRunsResponse>(
      [this](grpc::ClientContext* c, const v1::CompareRunsRequest& r, v1::CompareRunsResponse* o) {
        return regress_->CompareRuns(c, r, o);
      },
      req, deadline_);
}

}  // namespace alicebench
