#include "client/service_run.h"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <system_error>
#include <thread>
#include <utility>

#include "absl/strings/str_cat.h"
#include "client/service_commands.h"
#include "server/server.h"

namespace alicebench {
namespace {

// `run`'s in-process server reads requests up to this size, as before limits.max_request_bytes
// existed: it serves only this process, and a spec with an explicit disturbance sequence (a CSV
// of 10^6 steps x 3 is 24 MB) must reach it. A shared server keeps its 4 MiB default.
constexpr int64_t kRunMaxRequestBytes = int64_t{256} << 20;

}  // namespace

std::string DefaultRunDatabase() {
  if (const char* db = std::getenv("ALICEBENCH_DB"); db != nullptr && *db != '\0') return db;
  std::filesystem::path dir;
  if (const char* xdg = std::getenv("XDG_DATA_HOME"); xdg != nullptr && *xdg != '\0') {
    dir = xdg;
  } else if (const char* home = std::getenv("HOME"); home != nullptr && *home != '\0') {
    dir = std::filesystem::path(home) / ".local" / "share";
  } else {
    return "alicebench.db";
  }
  return (dir / "alicebench" / "alicebench.db").string();
}

absl::StatusOr<std::unique_ptr<ServiceRun>> ServiceRun::Start(const v1::ExperimentSpec& spec,
                                                              const ServiceRunOptions& o) {
  std::unique_ptr<ServiceRun> run(new ServiceRun());
  std::string db_path;  // the in-process server's database; empty for a remote server
  if (o.server.empty()) {
    ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.max_request_bytes = kRunMaxRequestBytes;
    c.db = o.db.empty() ? DefaultRunDatabase() : o.db;
    db_path = c.db;
    const std::filesystem::path parent = std::filesystem::path(c.db).parent_path();
    if (!parent.empty()) {
      std::error_code ec;
      std::filesystem::create_directories(parent, ec);
      if (ec) {
        return absl::FailedPreconditionError(
            absl::StrCat("database directory ", parent.string(), ": ", ec.message()));
      }
    }
    // `run` uses every core by default, as the engine alone does (nothing else is served).
    c.threads = o.threads > 0 ? o.threads
                              : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
    absl::StatusOr<std::unique_ptr<ServiceServer>> server = ServiceServer::Start(c);
    if (!server.ok()) return server.status();
    run->server_ = std::move(*server);
    run->address_ = run->server_->address();
  } else {
    run->address_ = o.server;
  }
  run->client_ = ServiceClient::Connect(run->address_, o.deadline);
  v1::CreateJobRequest req;
  *req.mutable_spec() = spec;
  req.set_request_id(NewRequestId());
  (*req.mutable_labels())["via"] = "run";
  absl::StatusOr<v1::Job> job = run->client_->CreateJob(req);
  if (!job.ok()) return job.status();
  run->job_ = job->name();
  if (!o.quiet) {
    // Where the job is kept: an in-process run's database grows by every run (about 33 bytes
    // per trial-checkpoint for alice_exp1, docs/storage.md), and `alicebench-server --db` on it
    // serves the job later.
    std::cerr << "alicebench run: " << run->job_ << " on " << run->address_;
    if (!db_path.empty()) std::cerr << " (stored in " << db_path << ")";
    std::cerr << "\n";
  }
  absl::StatusOr<v1::JobProgress> last = WatchWithProgress(*run->client_, run->job_, o.quiet);
  if (!last.ok()) return last.status();
  if (last->state() != v1::Job::SUCCEEDED) {
    absl::StatusOr<v1::Job> j = run->client_->GetJob(run->job_);
    return absl::AbortedError(absl::StrCat(
        run->job_, " ended ", v1::Job::State_Name(last->state()),
        j.ok() && j->has_error() ? absl::StrCat(": ", j->error().message()) : std::string()));
  }
  run->trials_done_ = last->trials_done();
  return run;
}

ServiceRun::~ServiceRun() {
  client_.reset();
  if (server_) server_->Shutdown(absl::Seconds(5));
}

absl::StatusOr<v1::ReportInfo> ServiceRun::Report() { return FetchReportInfo(*client_, job_); }

absl::StatusOr<std::vector<v1::GetCurvesResponse>> ServiceRun::Curves(
    const std::vector<v1::Metric>& metrics, const std::vector<int64_t>& at) {
  return FetchCurves(*client_, job_, metrics, {0.25, 0.5, 0.75}, at, 0.95);
}

}  // namespace alicebench
