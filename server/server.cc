#include "server/server.h"

#include <chrono>
#include <filesystem>
#include <string>
#include <system_error>
#include <utility>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/time/clock.h"
#include "alicebench/v1/service.grpc.pb.h"
#include "grpcpp/ext/proto_server_reflection_plugin.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/health_check_service_interface.h"
#include "server/errors.h"
#include "server/results.h"

namespace alicebench {
namespace {

// A spec with an explicit disturbance sequence of 10^6 steps x 3 coordinates is ~24 MB of
// doubles; results of a long trial (GetTrial) are of the same order. gRPC's 4 MB default would
// refuse both.
constexpr int kMaxMessageBytes = 256 << 20;

absl::Duration ToAbsl(const google::protobuf::Duration& d) {
  return absl::Seconds(d.seconds()) + absl::Nanoseconds(d.nanos());
}

// One WatchJob stream. The watch hub (server/watch_hub.h) drives it from its dispatcher thread
// (Send, SendLast, End: one write in flight at most, End or SendLast exactly once); gRPC's
// reactions report back to the hub. gRPC calls OnDone once End/SendLast has completed and every
// write has seen OnWriteDone (after OnCancel, if any), and only then: it deletes the stream,
// which the hub has let go of by then.
class WatchStream final : public grpc::ServerWriteReactor<v1::JobProgress>,
                          public WatchHub::Stream {
 public:
  explicit WatchStream(WatchHub* hub) : hub_(hub) {}

  void Send(const v1::JobProgress& p) override {
    message_ = p;  // read by gRPC until OnWriteDone
    StartWrite(&message_);
  }
  void SendLast(const v1::JobProgress& p) override {
    message_ = p;
    StartWriteAndFinish(&message_, grpc::WriteOptions(), grpc::Status::OK);
  }
  void End(const absl::Status& s) override { Finish(ToGrpcStatus(s)); }

  void OnWriteDone(bool ok) override { hub_->WriteDone(this, ok); }
  // A stream the hub has already let go of (or never took) is ignored there.
  void OnCancel() override { hub_->Cancel(this); }
  void OnDone() override { delete this; }

 private:
  WatchHub* const hub_;
  v1::JobProgress message_;
};

// WatchJob is callback-based (an open stream holds no thread: 4000 streams once made 2389
// threads and 2.5 GB); the other methods are synchronous.
class JobsImpl final : public v1::Jobs::WithCallbackMethod_WatchJob<v1::Jobs::Service> {
 public:
  explicit JobsImpl(JobManager* jobs) : jobs_(jobs) {}

  grpc::Status CreateJob(grpc::ServerContext* ctx, const v1::CreateJobRequest* req,
                         v1::Job* resp) override {
    return Reply(jobs_->CreateJob(*req, [ctx] { return ctx->IsCancelled(); }), resp);
  }
  grpc::Status GetJob(grpc::ServerContext*, const v1::GetJobRequest* req, v1::Job* resp) override {
    return Reply(jobs_->GetJob(req->name(), req->view()), resp);
  }
  grpc::Status ListJobs(grpc::ServerContext*, const v1::ListJobsRequest* req,
                        v1::ListJobsResponse* resp) override {
    return Reply(jobs_->ListJobs(*req), resp);
  }
  grpc::Status CancelJob(grpc::ServerContext*, const v1::CancelJobRequest* req,
                         v1::Job* resp) override {
    return Reply(jobs_->CancelJob(req->name()), resp);
  }
  grpc::Status WaitJob(grpc::ServerContext* ctx, const v1::WaitJobRequest* req,
                       v1::Job* resp) override {
    absl::Duration timeout = ToAbsl(req->timeout());
    // Never past the call's own deadline: answer just before it with the job as it is.
    const auto deadline = ctx->deadline();
    if (deadline != std::chrono::system_clock::time_point::max()) {
      const absl::Duration left =
          absl::FromChrono(deadline - std::chrono::system_clock::now()) - absl::Milliseconds(50);
      if (left <= absl::ZeroDuration()) {
        timeout = absl::Nanoseconds(1);
      } else if (timeout == absl::ZeroDuration() || left < timeout) {
        timeout = left;
      }
    }
    return Reply(jobs_->WaitJob(req->name(), timeout, [ctx] { return ctx->IsCancelled(); }),
                 resp);
  }
  grpc::ServerWriteReactor<v1::JobProgress>* WatchJob(grpc::CallbackServerContext* ctx,
                                                      const v1::WatchJobRequest* req) override {
    auto* stream = new WatchStream(jobs_->watch_hub());
    // Refused (a bad name, a limit, the shutdown): not registered, so it is ended here.
    if (absl::Status s = jobs_->WatchJob(req->name(), ctx->peer(), stream); !s.ok()) {
      stream->End(s);
    }
    return stream;
  }

 private:
  template <typename T>
  static grpc::Status Reply(absl::StatusOr<T> r, T* resp) {
    if (!r.ok()) return ToGrpcStatus(r.status());
    *resp = std::move(*r);
    return grpc::Status::OK;
  }
  JobManager* jobs_;
};

class ResultsImpl final : public v1::Results::Service {
 public:
  ResultsImpl(Store* store, JobManager* jobs) : q_(store, jobs) {}

  grpc::Status GetCurves(grpc::ServerContext*, const v1::GetCurvesRequest* req,
                         v1::GetCurvesResponse* resp) override {
    return Reply(q_.GetCurves(*req), resp);
  }
  grpc::Status ListTrials(grpc::ServerContext*, const v1::ListTrialsRequest* req,
                          v1::ListTrialsResponse* resp) override {
    return Reply(q_.ListTrials(*req), resp);
  }
  grpc::Status GetTrial(grpc::ServerContext*, const v1::GetTrialRequest* req,
                        v1::Trial* resp) override {
    return Reply(q_.GetTrial(*req), resp);
  }
  grpc::Status Compare(grpc::ServerContext*, const v1::CompareRequest* req,
                       v1::CompareResponse* resp) override {
    return Reply(q_.Compare(*req), resp);
  }

 private:
  template <typename T>
  static grpc::Status Reply(absl::StatusOr<T> r, T* resp) {
    if (!r.ok()) return ToGrpcStatus(r.status());
    *resp = std::move(*r);
    return grpc::Status::OK;
  }
  ResultQueries q_;
};

class AdminImpl final : public v1::Admin::Service {
 public:
  AdminImpl(Store* store, std::string db) : store_(store), db_(std::move(db)) {}

  grpc::Status Backup(grpc::ServerContext*, const v1::BackupRequest* req,
                      v1::BackupResponse* resp) override {
    const std::filesystem::path dest(req->destination());
    if (req->destination().empty() || !dest.is_absolute()) {
      return ToGrpcStatus(WithField(
          absl::InvalidArgumentError("destination: an absolute path on the server's host"),
          "destination"));
    }
    std::error_code ec;
    if (std::filesystem::exists(dest, ec)) {
      return ToGrpcStatus(WithField(
          absl::AlreadyExistsError(absl::StrCat("destination: ", dest.string(),
                                                " exists; a backup never overwrites")),
          "destination"));
    }
    if (absl::Status s = store_->Backup(dest.string()); !s.ok()) return ToGrpcStatus(s);
    resp->set_destination(dest.string());
    resp->set_bytes(static_cast<int64_t>(std::filesystem::file_size(dest, ec)));
    return grpc::Status::OK;
  }

  grpc::Status Check(grpc::ServerContext*, const v1::CheckRequest*,
                     v1::CheckResponse* resp) override {
    absl::StatusOr<std::string> r = store_->Check();
    if (!r.ok()) return ToGrpcStatus(r.status());
    resp->set_ok(*r == "ok");
    if (!resp->ok()) {
      for (absl::string_view line : absl::StrSplit(*r, '\n', absl::SkipEmpty())) {
        resp->add_problems(std::string(line));
      }
    }
    std::error_code ec;
    int64_t bytes = 0;
    for (const std::string& f : {db_, db_ + "-wal"}) {
      const auto size = std::filesystem::file_size(f, ec);
      if (!ec) bytes += static_cast<int64_t>(size);
    }
    resp->set_database_bytes(bytes);
    return grpc::Status::OK;
  }

 private:
  Store* store_;
  std::string db_;
};

}  // namespace

class ServiceImpls {
 public:
  ServiceImpls(Store* store, JobManager* jobs, const std::string& db)
      : jobs(jobs), results(store, jobs), admin(store, db) {}
  JobsImpl jobs;
  ResultsImpl results;
  AdminImpl admin;
};

absl::StatusOr<std::unique_ptr<ServiceServer>> ServiceServer::Start(const ServerConfig& config) {
  if (absl::Status s = ValidateServerConfig(config); !s.ok()) return s;
  std::unique_ptr<ServiceServer> srv(new ServiceServer());
  srv->config_ = config;
  StoreOptions opts;
  opts.read_connections = config.read_connections;
  opts.sync_results = config.sync_results;
  absl::StatusOr<std::unique_ptr<Store>> store = Store::Open(config.db, opts);
  if (!store.ok()) return store.status();
  srv->store_ = std::move(*store);
  absl::StatusOr<std::unique_ptr<JobManager>> jobs = JobManager::Create(srv->store_.get(), config);
  if (!jobs.ok()) return jobs.status();
  srv->jobs_ = std::move(*jobs);
  srv->services_ =
      std::make_unique<ServiceImpls>(srv->store_.get(), srv->jobs_.get(), config.db);

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(config.listen, grpc::InsecureServerCredentials(), &port);
  builder.SetMaxReceiveMessageSize(kMaxMessageBytes);
  builder.SetMaxSendMessageSize(kMaxMessageBytes);
  builder.RegisterService(&srv->services_->jobs);
  builder.RegisterService(&srv->services_->results);
  builder.RegisterService(&srv->services_->admin);
  srv->server_ = builder.BuildAndStart();
  if (srv->server_ == nullptr || port == 0) {
    srv->jobs_->Shutdown();
    return absl::UnavailableError(
        absl::StrCat("server.listen: cannot listen on \"", config.listen, "\""));
  }
  srv->port_ = port;
  std::string host = config.listen.substr(0, config.listen.rfind(':'));
  if (host.empty() || host == "0.0.0.0" || host == "[::]") host = "127.0.0.1";
  srv->address_ = absl::StrCat(host, ":", port);
  srv->server_->GetHealthCheckService()->SetServingStatus(true);
  return srv;
}

void ServiceServer::Shutdown(absl::Duration grace) {
  std::lock_guard<std::mutex> lock(shutdown_mu_);
  if (shut_down_) return;
  shut_down_ = true;
  // Load balancers and health probes see NOT_SERVING first.
  if (auto* health = server_->GetHealthCheckService()) health->SetServingStatus(false);
  // Ends WatchJob/WaitJob and stops the trials between two of them, so that no call waits on
  // a job during the grace period.
  jobs_->BeginShutdown();
  server_->Shutdown(std::chrono::system_clock::now() + absl::ToChronoMilliseconds(grace));
  jobs_->Shutdown();
  (void)store_->Flush();
}

void ServiceServer::Wait() { server_->Wait(); }

ServiceServer::~ServiceServer() {
  if (server_ != nullptr) Shutdown(absl::Milliseconds(config_.shutdown_grace_ms));
  server_.reset();
  jobs_.reset();
  services_.reset();
  store_.reset();
}

}  // namespace alicebench
