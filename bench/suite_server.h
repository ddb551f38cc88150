// A regression suite on an embedded server, for the benchmarks that run suites
// (regress_overhead_bench, retention_bench): a fresh database in a temporary directory, a
// server on 127.0.0.1:0, a client, and the suite registered. Header only.
#ifndef ALICEBENCH_BENCH_SUITE_SERVER_H_
#define ALICEBENCH_BENCH_SUITE_SERVER_H_

#include <unistd.h>

#include <filesystem>
#include <memory>
#include <string>
#include <system_error>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/time/time.h"
#include "client/service_client.h"
#include "client/suite_file.h"
#include "server/server.h"
#include "worker/model/spec_io.h"

namespace alicebench::bench {

class SuiteServer {
 public:
  // Parses the suite file, starts the server with `threads` trial threads on a database under
  // a temporary directory named after `tag`, and registers the suite.
  static absl::StatusOr<std::unique_ptr<SuiteServer>> Start(const std::string& suite_path,
                                                            int threads, const std::string& tag) {
    absl::StatusOr<v1::Suite> suite = ParseSuiteFile(suite_path, ParseSpecFile);
    if (!suite.ok()) return suite.status();
    auto s = std::unique_ptr<SuiteServer>(new SuiteServer());
    s->suite_ = *std::move(suite);
    s->dir_ =
        std::filesystem::temp_directory_path() / absl::StrCat("alicebench-", tag, "-", getpid());
    std::filesystem::create_directories(s->dir_);
    ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.db = (s->dir_ / "bench.db").string();
    c.threads = threads;
    absl::StatusOr<std::unique_ptr<ServiceServer>> server = ServiceServer::Start(c);
    if (!server.ok()) return server.status();
    s->server_ = *std::move(server);
    s->client_ = ServiceClient::Connect(s->server_->address(), absl::Hours(1));
    v1::CreateSuiteRequest create;
    *create.mutable_suite() = s->suite_;
    if (absl::Status st = s->client_->CreateSuite(create).status(); !st.ok()) return st;
    return s;
  }

  // The client first, then the server (5 s grace), then the temporary directory.
  ~SuiteServer() {
    client_.reset();
    if (server_) server_->Shutdown(absl::Seconds(5));
    server_.reset();
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }

  const v1::Suite& suite() const { return suite_; }
  ServiceClient& client() { return *client_; }
  ServiceServer& server() { return *server_; }
  const std::filesystem::path& dir() const { return dir_; }

 private:
  SuiteServer() = default;
  v1::Suite suite_;
  std::filesystem::path dir_;
  std::unique_ptr<ServiceServer> server_;
  std::unique_ptr<ServiceClient> client_;
};

// Waits until every job has ended; an error unless all SUCCEEDED.
inline absl::Status WaitAll(ServiceClient& client, const std::vector<std::string>& jobs) {
  for (const std::string& id : jobs) {
    for (;;) {
      absl::StatusOr<v1::Job> job = client.WaitJob(id, absl::Minutes(1));
      if (!job.ok()) return job.status();
      if (job->state() == v1::Job::SUCCEEDED) break;
      if (job->state() == v1::Job::FAILED || job->state() == v1::Job::CANCELLED) {
        return absl::InternalError(absl::StrCat(id, " did not succeed"));
      }
    }
  }
  return absl::OkStatus();
}

}  // namespace alicebench::bench

#endif  // ALICEBENCH_BENCH_SUITE_SERVER_H_
