#include "server/server.h"

#include <cctype>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <optional>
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
#include "server/auth.h"
#include "server/errors.h"
#include "server/job_api.h"
#include "server/regress_api.h"
#include "server/report_info.h"
#include "server/results.h"
#include "server/results_api.h"
#include "server/retention.h"
#include "server/workers_service.h"
#include "worker/common/loopback.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

// Replies: results of a long trial (GetTrial) or curves of many checkpoints are tens of MB;
// gRPC's 4 MB default would refuse them. Requests are bounded by limits.max_request_bytes.
constexpr int kMaxMessageBytes = 256 << 20;
// Admin.Backup's destination is a file name in the backup directory: short, and plain enough to
// be neither a path nor a hidden or special name.
constexpr size_t kMaxBackupNameLength = 128;

absl::Status ValidateBackupName(const std::string& name) {
  auto refuse = [](const std::string& what) {
    return WithField(WithReason(absl::InvalidArgumentError(absl::StrCat("destination: ", what)),
                                kReasonInvalidRequest),
                     "destination");
  };
  if (name.empty()) return refuse("empty; give a file name for the server's backup directory");
  if (name.size() > kMaxBackupNameLength) {
    return refuse(absl::StrCat(name.size(), " characters; at most ", kMaxBackupNameLength));
  }
  if (name.find('/') != std::string::npos) {
    return refuse("a file name, not a path: backups go to the server's backup directory "
                  "(server.backup_dir)");
  }
  if (name[0] == '.') return refuse("may not start with '.' (nor be \".\" or \"..\")");
  for (char c : name) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '_' && c != '-') {
      return refuse("only letters, digits and . _ - are allowed");
    }
  }
  return absl::OkStatus();
}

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
  explicit WatchStream(WatchHub* hub) : hub_(hub) { std::lock_guard<std::mutex> lock(mu_); }

  void Send(const JobProgressInfo& p) override {
    std::lock_guard<std::mutex> lock(mu_);
    message_ = ApiProgress(p);  // read by gRPC until OnWriteDone
    StartWrite(&message_);
  }
  void SendLast(const JobProgressInfo& p) override {
    std::lock_guard<std::mutex> lock(mu_);
    message_ = ApiProgress(p);
    StartWriteAndFinish(&message_, grpc::WriteOptions(), grpc::Status::OK);
  }
  void End(const absl::Status& s) override {
    std::lock_guard<std::mutex> lock(mu_);
    Finish(ToGrpcStatus(s));
  }

  void OnWriteDone(bool ok) override { hub()->WriteDone(this, ok); }
  // A stream the hub has already let go of (or never took) is ignored there.
  void OnCancel() override { hub()->Cancel(this); }
  void OnDone() override {
    { std::lock_guard<std::mutex> lock(mu_); }
    delete this;
  }

 private:
  WatchHub* const hub_;
  WatchHub* hub() {
    std::lock_guard<std::mutex> lock(mu_);
    return hub_;
  }

  // gRPC already orders the construction and the last Send/SendLast/End before the reactions
  // and OnDone, inside libgrpc where ThreadSanitizer cannot see it (tests/sanitizers/README.md);
  // this mutex (taken by each of them) makes the order visible to it, so it can still report a
  // stream used after OnDone.
  std::mutex mu_;
  v1::JobProgress message_;
};

// WatchJob is callback-based (an open stream holds no thread: 4000 streams once made 2389
// threads and 2.5 GB); the other methods are synchronous.
class JobsImpl final : public v1::Jobs::WithCallbackMethod_WatchJob<v1::Jobs::Service> {
 public:
  explicit JobsImpl(JobManager* jobs) : jobs_(jobs) {}

  grpc::Status CreateJob(grpc::ServerContext* ctx, const v1::CreateJobRequest* req,
                         v1::Job* resp) override {
    return Reply(job_api::CreateJob(*jobs_, *req, [ctx] { return ctx->IsCancelled(); }), resp);
  }
  grpc::Status GetJob(grpc::ServerContext*, const v1::GetJobRequest* req, v1::Job* resp) override {
    return Reply(
        WithReportInfo(*jobs_, req->view(), job_api::GetJob(*jobs_, req->name(), req->view())),
        resp);
  }
  grpc::Status ListJobs(grpc::ServerContext*, const v1::ListJobsRequest* req,
                        v1::ListJobsResponse* resp) override {
    return Reply(job_api::ListJobs(*jobs_, *req), resp);
  }
  grpc::Status CancelJob(grpc::ServerContext*, const v1::CancelJobRequest* req,
                         v1::Job* resp) override {
    return Reply(job_api::CancelJob(*jobs_, req->name()), resp);
  }
  grpc::Status DeleteJob(grpc::ServerContext*, const v1::DeleteJobRequest* req,
                         google::protobuf::Empty*) override {
    return ToGrpcStatus(job_api::DeleteJob(*jobs_, req->name()));
  }
  grpc::Status ResumeJob(grpc::ServerContext*, const v1::ResumeJobRequest* req,
                         v1::Job* resp) override {
    return Reply(job_api::ResumeJob(*jobs_, req->name()), resp);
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
    return Reply(
        job_api::WaitJob(*jobs_, req->name(), timeout, [ctx] { return ctx->IsCancelled(); }), resp);
  }
  grpc::ServerWriteReactor<v1::JobProgress>* WatchJob(grpc::CallbackServerContext* ctx,
                                                      const v1::WatchJobRequest* req) override {
    auto* stream = new WatchStream(jobs_->watch_hub());
    // Refused (a bad name, a limit, the shutdown): not registered, so it is ended here.
    if (absl::Status s = job_api::WatchJob(*jobs_, req->name(), ctx->peer(), stream); !s.ok()) {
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
    return Reply(results_api::GetCurves(q_, *req), resp);
  }
  grpc::Status ListTrials(grpc::ServerContext*, const v1::ListTrialsRequest* req,
                          v1::ListTrialsResponse* resp) override {
    return Reply(results_api::ListTrials(q_, *req), resp);
  }
  grpc::Status GetTrial(grpc::ServerContext*, const v1::GetTrialRequest* req,
                        v1::Trial* resp) override {
    return Reply(results_api::GetTrial(q_, *req), resp);
  }
  grpc::Status Compare(grpc::ServerContext*, const v1::CompareRequest* req,
                       v1::CompareResponse* resp) override {
    return Reply(results_api::Compare(q_, *req), resp);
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

// A check that runs longer than this logs its progress on the server's stderr each time (a
// large file takes minutes; the caller sees only the final answer).
constexpr auto kCheckProgressInterval = std::chrono::seconds(10);

class AdminImpl final : public v1::Admin::Service {
 public:
  AdminImpl(Store* store, JobManager* jobs, std::string db)
      : store_(store), jobs_(jobs), db_(std::move(db)) {}

  // Set by ServiceServer::Start: the one directory Backup writes to (ServerConfig::BackupDir).
  void set_backup_dir(std::string dir) { backup_dir_ = std::move(dir); }

  grpc::Status Backup(grpc::ServerContext*, const v1::BackupRequest* req,
                      v1::BackupResponse* resp) override {
    namespace fs = std::filesystem;
    if (absl::Status s = ValidateBackupName(req->destination()); !s.ok()) return ToGrpcStatus(s);
    std::error_code ec;
    const fs::path dir = fs::absolute(backup_dir_, ec);
    // Made on first use, readable by the server's user only (a backup holds every job).
    if (fs::create_directories(dir, ec)) {
      fs::permissions(dir, fs::perms::owner_all, fs::perm_options::replace, ec);
    }
    if (ec || !fs::is_directory(dir)) {
      return ToGrpcStatus(absl::FailedPreconditionError(absl::StrCat(
          "server.backup_dir: ", dir.string(), " is not a directory the server can create",
          ec ? absl::StrCat(" (", ec.message(), ")") : "")));
    }
    const std::string dest = (dir / req->destination()).string();
    if (absl::Status s = store_->Backup(dest); !s.ok()) {
      if (s.code() == absl::StatusCode::kAlreadyExists) s = WithField(s, "destination");
      return ToGrpcStatus(s);
    }
    resp->set_destination(dest);
    resp->set_bytes(static_cast<int64_t>(fs::file_size(dest, ec)));
    return grpc::Status::OK;
  }

  grpc::Status Check(grpc::ServerContext*, const v1::CheckRequest* req,
                     v1::CheckResponse* resp) override {
    const auto start = std::chrono::steady_clock::now();
    std::string job_id;
    if (!req->job().empty()) {
      absl::StatusOr<std::string> id = JobIdFromName(req->job(), "job");
      if (!id.ok()) return ToGrpcStatus(id.status());
      job_id = *id;
    } else {
      absl::StatusOr<std::string> r = store_->IntegrityCheck();
      if (!r.ok()) return ToGrpcStatus(r.status());
      if (*r != "ok") {
        for (absl::string_view line : absl::StrSplit(*r, '\n', absl::SkipEmpty())) {
          resp->add_problems(std::string(line));
        }
      }
    }
    absl::StatusOr<ResultsCheck> results = Verify(job_id, "check");
    if (!results.ok()) return ToGrpcStatus(results.status());
    for (const DamagedTrial& d : results->damaged) {
      v1::DamagedTrial* out = resp->add_damaged();
      Describe(d, out);
      resp->add_problems(absl::StrCat(out->job(), " algorithm ", out->algorithm(), " trial ",
                                      out->trial(), ": ", out->problem()));
    }
    const int64_t listed = static_cast<int64_t>(results->damaged.size());
    if (results->damaged_total > listed) {
      resp->add_problems(
          absl::StrCat(results->damaged_total - listed, " more damaged trials not listed"));
    }
    resp->set_damaged_total(results->damaged_total);
    resp->set_blobs_checked(results->blobs);
    resp->set_blob_bytes(results->bytes);
    resp->set_ok(resp->problems_size() == 0);
    resp->set_seconds(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    std::error_code ec;
    int64_t bytes = 0;
    for (const std::string& f : {db_, db_ + "-wal"}) {
      const auto size = std::filesystem::file_size(f, ec);
      if (!ec) bytes += static_cast<int64_t>(size);
    }
    resp->set_database_bytes(bytes);
    return grpc::Status::OK;
  }

  grpc::Status RepairJob(grpc::ServerContext*, const v1::RepairJobRequest* req,
                         v1::RepairJobResponse* resp) override {
    absl::StatusOr<std::string> id = JobIdFromName(req->job(), "job");
    if (!id.ok()) return ToGrpcStatus(id.status());
    // Refused before the scan when it is plainly running; RepairTrials decides under its lock.
    absl::StatusOr<JobState> state = jobs_->StateOf(*id);
    if (!state.ok()) return ToGrpcStatus(JobNotFound(state.status(), *id));
    if (!IsTerminal(*state)) {
      return ToGrpcStatus(
          WithReason(absl::FailedPreconditionError(
                         absl::StrCat("job ", *id, " is ", JobStateName(*state),
                                      "; repair it once it has ended (jobs wait, or jobs cancel)")),
                     kReasonFailedPrecondition, {{"job", JobName(*id)}}));
    }
    absl::StatusOr<ResultsCheck> results = Verify(*id, "repair");
    if (!results.ok()) return ToGrpcStatus(JobNotFound(results.status(), *id));
    std::vector<std::pair<int, int64_t>> trials;
    for (const DamagedTrial& d : results->damaged) {
      trials.emplace_back(d.algorithm, d.trial);
      Describe(d, resp->add_repaired());
    }
    resp->set_damaged_total(results->damaged_total);
    absl::StatusOr<JobInfo> job =
        req->validate_only() ? jobs_->GetJob(*id) : jobs_->RepairTrials(*id, std::move(trials));
    if (!job.ok()) return ToGrpcStatus(job.status());
    *resp->mutable_job() = ApiJob(std::move(*job));
    return grpc::Status::OK;
  }

  grpc::Status Compact(grpc::ServerContext*, const v1::CompactRequest* req,
                       grpc::ServerWriter<v1::CompactProgress>* writer) override {
    const auto start = std::chrono::steady_clock::now();
    RetentionQuery q;
    if (!req->suite().empty()) {
      absl::StatusOr<std::string> suite = SuiteFromName(req->suite(), "suite");
      if (!suite.ok()) return ToGrpcStatus(suite.status());
      q.suite = *suite;
    }
    q.dry_run = req->dry_run();
    q.keep_runs = req->has_keep_runs() ? req->keep_runs()
                                       : static_cast<int>(jobs_->config().regress_keep_runs);
    RegressStore regress(store_);
    absl::StatusOr<RetentionReport> report =
        ApplyRetention(store_, &regress, jobs_, q, [&](const RunRetention& r) {
          v1::CompactProgress p;
          v1::RunCompaction* out = p.mutable_run();
          out->set_run(absl::StrCat("runs/", r.run_id));
          out->set_suite(absl::StrCat("suites/", r.suite));
          out->set_slot(r.slot);
          out->set_action(r.action);
          out->set_jobs(r.jobs);
          out->set_jobs_compacted(r.jobs_compacted);
          out->set_bytes_before(r.bytes_before);
          out->set_bytes_after(r.bytes_after);
          for (const std::string& s : r.skipped) out->add_skipped(s);
          writer->Write(p);  // a client gone away ends nothing: each job is its own transaction
        });
    if (!report.ok()) return ToGrpcStatus(report.status());
    v1::CompactProgress last;
    last.set_done(true);
    last.set_keep_runs(q.keep_runs);
    last.set_bytes_before(report->bytes_before);
    last.set_bytes_after(report->bytes_after);
    last.set_database_bytes_before(report->file_before.total);
    last.set_database_bytes_after(report->file_after.total);
    last.set_free_bytes_after(report->file_after.free);
    last.set_reclaimed_bytes(report->reclaimed_bytes);
    last.set_seconds(
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    writer->Write(last);
    return grpc::Status::OK;
  }

 private:
  static absl::Status JobNotFound(absl::Status s, const std::string& id) {
    if (s.code() != absl::StatusCode::kNotFound) return s;
    return WithField(WithReason(s, kReasonJobNotFound, {{"job", JobName(id)}}), "job");
  }

  // Store::VerifyResults with a line on stderr every kCheckProgressInterval.
  absl::StatusOr<ResultsCheck> Verify(const std::string& job_id, const char* what) {
    const auto start = std::chrono::steady_clock::now();
    auto next = start + kCheckProgressInterval;
    return store_->VerifyResults(job_id, [&](const ResultsCheck& so_far) {
      const auto now = std::chrono::steady_clock::now();
      if (now < next) return;
      next = now + kCheckProgressInterval;
      std::fprintf(stderr,
                   "alicebench-server: %s: %lld results (%.1f MB) verified in %.0f s, %lld "
                   "damaged\n",
                   what, static_cast<long long>(so_far.blobs), so_far.bytes / 1e6,
                   std::chrono::duration<double>(now - start).count(),
                   static_cast<long long>(so_far.damaged_total));
    });
  }

  // The API form of a damaged trial: the job's name and the algorithm's label.
  void Describe(const DamagedTrial& d, v1::DamagedTrial* out) {
    out->set_job(JobName(d.job_id));
    out->set_algorithm_index(d.algorithm);
    out->set_trial(d.trial);
    out->set_problem(d.problem);
    absl::StatusOr<std::shared_ptr<const Experiment>> e = jobs_->ExperimentOf(d.job_id);
    const bool known = e.ok() && d.algorithm >= 0 &&
                       d.algorithm < static_cast<int>((*e)->algorithms().size());
    out->set_algorithm(known ? (*e)->algorithms()[d.algorithm].label
                             : absl::StrCat("#", d.algorithm));
  }

  Store* store_;
  std::string backup_dir_;
  JobManager* jobs_;
  std::string db_;
};

}  // namespace

class ServiceImpls {
 public:
  ServiceImpls(Store* store, JobManager* jobs, const std::string& db)
      : jobs(jobs),
        results(store, jobs),
        admin(store, jobs, db),
        regress(regress_api::MakeService(store, jobs)),
        workers(MakeWorkersService(jobs)) {}
  JobsImpl jobs;
  ResultsImpl results;
  AdminImpl admin;
  std::unique_ptr<grpc::Service> regress;
  std::unique_ptr<grpc::Service> workers;
};

absl::StatusOr<std::unique_ptr<ServiceServer>> ServiceServer::Start(const ServerConfig& config) {
  AB_RETURN_IF_ERROR(ValidateServerConfig(config));
  // Security (server/auth.h): refused before the store is opened, so nothing has started yet.
  AB_RETURN_IF_ERROR(CheckListenPolicy(config));
  std::optional<TokenTable> tokens;
  if (!config.tokens_file.empty()) {
    AB_ASSIGN_OR_RETURN(tokens, LoadTokenFile(config.tokens_file));
  }
  AB_ASSIGN_OR_RETURN(std::shared_ptr<grpc::ServerCredentials> credentials,
                      ServerCredentialsFor(config, std::move(tokens)));
  std::unique_ptr<ServiceServer> srv(new ServiceServer());
  srv->config_ = config;
  StoreOptions opts;
  opts.read_connections = config.read_connections;
  opts.sync_results = config.sync_results;
  AB_ASSIGN_OR_RETURN(std::unique_ptr<Store> store, Store::Open(config.db, opts));
  srv->store_ = std::move(store);
  AB_ASSIGN_OR_RETURN(std::unique_ptr<JobManager> jobs,
                      JobManager::Create(srv->store_.get(), config));
  srv->jobs_ = std::move(jobs);
  srv->services_ =
      std::make_unique<ServiceImpls>(srv->store_.get(), srv->jobs_.get(), config.db);
  srv->services_->admin.set_backup_dir(config.BackupDir());

  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(config.listen, credentials, &port);
  // gRPC sets SO_REUSEPORT by default: another socket may then bind the same port and serve
  // (an ephemeral 127.0.0.1:0 listener got a second, unannounced port serving the API). Only
  // the socket announced here may serve.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  // Requests are read whole before any handler runs: the cap is what bounds a hostile one.
  builder.SetMaxReceiveMessageSize(static_cast<int>(config.max_request_bytes));
  builder.SetMaxSendMessageSize(kMaxMessageBytes);
  builder.RegisterService(&srv->services_->jobs);
  builder.RegisterService(&srv->services_->results);
  builder.RegisterService(&srv->services_->admin);
  builder.RegisterService(srv->services_->regress.get());
  builder.RegisterService(srv->services_->workers.get());
  srv->server_ = builder.BuildAndStart();
  if (srv->server_ == nullptr || port == 0) {
    srv->jobs_->Shutdown();
    return absl::UnavailableError(absl::StrCat(
        "server.listen: cannot listen on \"", config.listen, "\"",
        config.tls_cert.empty() ? ""
                                : " (or server.tls.cert and server.tls.key are not a PEM "
                                  "certificate chain and its private key)"));
  }
  srv->port_ = port;
  srv->address_ = BoundAddress(config.listen, port);
  if (!IsLoopbackListen(config.listen) && (config.tls_cert.empty() || config.tokens_file.empty())) {
    // Allowed by server.insecure_allow_remote only (CheckListenPolicy).
    std::fprintf(stderr,
                 "alicebench-server: warning: listening on %s, which is not a loopback address, "
                 "without %s (--insecure-allow-remote): whoever reaches it can %s\n",
                 srv->address_.c_str(), config.tls_cert.empty() ? "TLS" : "bearer tokens",
                 config.tls_cert.empty() ? "read and forge its traffic, and submit, delete and "
                                           "back up jobs"
                                         : "submit, delete and back up jobs");
  }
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

std::string BoundAddress(const std::string& listen, int port) {
  const size_t colon = listen.rfind(':');
  std::string host = colon == std::string::npos ? listen : listen.substr(0, colon);
  // ":PORT" binds every interface, as "[::]" does (IPv4 too, on a dual-stack host).
  if (host.empty()) host = "[::]";
  return absl::StrCat(host, ":", port);
}

ServiceServer::~ServiceServer() {
  if (server_ != nullptr) Shutdown(absl::Milliseconds(config_.shutdown_grace_ms));
  server_.reset();
  jobs_.reset();
  services_.reset();
  store_.reset();
}

}  // namespace alicebench
