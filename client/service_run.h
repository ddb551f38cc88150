// `alicebench run` through the API: with no server given, a ServiceServer is started in this
// process on an ephemeral 127.0.0.1 port; the spec is submitted and watched to its end, and
// the report's ReportInfo and curves come back through GetJob and GetCurves like any client's.
#ifndef ALICEBENCH_CLIENT_SERVICE_RUN_H_
#define ALICEBENCH_CLIENT_SERVICE_RUN_H_

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "alicebench/v1/service.pb.h"
#include "alicebench/v1/spec.pb.h"
#include "client/service_client.h"

namespace alicebench {

// With `server` empty, the in-process server uses the database `db`; progress goes to stderr
// unless `quiet`. The server stops with the ServiceRun.
struct ServiceRunOptions {
  std::string server;  // HOST:PORT of a running server; empty: in-process
  std::string db;      // the in-process server's database; empty: DefaultRunDatabase()
  int threads = 0;     // the in-process server's trial threads; 0: every core
  bool quiet = false;
  absl::Duration deadline = absl::Seconds(60);  // of each call
};

// $ALICEBENCH_DB, else $XDG_DATA_HOME/alicebench/alicebench.db (~/.local/share/...), else
// ./alicebench.db when no home is known.
std::string DefaultRunDatabase();

class ServiceServer;

class ServiceRun {
 public:
  // Error statuses come from the service (RPC) or from starting the in-process server.
  static absl::StatusOr<std::unique_ptr<ServiceRun>> Start(const v1::ExperimentSpec& spec,
                                                           const ServiceRunOptions& options);
  ~ServiceRun();

  // The finished job's ReportInfo (GetJob with view REPORT).
  absl::StatusOr<v1::ReportInfo> Report();
  // Curves of the finished job as report.h's writers take them: quantiles {0.25, 0.5, 0.75}
  // and the 95% binomial CI of the median, like local_report.h's ComputeReportCurves.
  absl::StatusOr<std::vector<v1::GetCurvesResponse>> Curves(const std::vector<v1::Metric>& metrics,
                                                            const std::vector<int64_t>& at);
  const std::string& job() const { return job_; }
  int64_t trials_done() const { return trials_done_; }
  const std::string& address() const { return address_; }

 private:
  ServiceRun() = default;
  std::unique_ptr<ServiceServer> server_;  // null when talking to a remote server
  std::unique_ptr<ServiceClient> client_;
  std::string address_, job_;
  int64_t trials_done_ = 0;
};

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_SERVICE_RUN_H_
