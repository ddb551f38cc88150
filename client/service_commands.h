// The service commands of the `alicebench` CLI (docs/cli.md): submit, jobs list|get|wait|
// cancel|watch, curves, compare, trials, plot, admin backup|check. Each talks to a server
// (--server HOST:PORT, or $ALICEBENCH_SERVER) with a deadline on every call (--deadline).
// Data goes to stdout, progress and logs to stderr. Exit codes: kExitOk, kExitInput (bad
// flags or a local file), kExitRpc (an RPC failed: its code and reason are printed), and
// kExitJobUnsuccessful (a watched job ended FAILED or CANCELLED; `admin check` found damage).
#ifndef ALICEBENCH_CLIENT_SERVICE_COMMANDS_H_
#define ALICEBENCH_CLIENT_SERVICE_COMMANDS_H_

#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "alicebench/v1/service.pb.h"
#include "client/report.h"
#include "client/service_client.h"
#include "worker/experiment/experiment.h"

namespace alicebench {

inline constexpr int kExitJobUnsuccessful = 3;

// Adds every service subcommand to `app`; each callback stores its exit code in *exit_code.
void RegisterServiceCommands(CLI::App& app, int* exit_code);

// Shared with `alicebench run` (which goes through the same API).

// The job's experiment, rebuilt on the client from the stored spec (GetJob FULL), so the
// report writers (client/report.h) label the server's curves exactly as the local runner does.
// `title_suffix` is appended to the spec's name (figure titles name the job).
absl::StatusOr<std::shared_ptr<const Experiment>> FetchExperiment(ServiceClient& client,
                                                                  const std::string& job,
                                                                  const std::string& title_suffix);
// GetCurves for each metric, as report.h's MetricCurves.
absl::StatusOr<std::vector<MetricCurves>> FetchCurves(ServiceClient& client,
                                                      const std::string& job,
                                                      const std::vector<Metric>& metrics,
                                                      const std::vector<double>& quantiles,
                                                      const std::vector<int64_t>& at,
                                                      double ci_level);
// Watches to the end with a progress bar (a terminal) or plain lines (otherwise) on stderr.
absl::StatusOr<v1::JobProgress> WatchWithProgress(ServiceClient& client, const std::string& job,
                                                  bool quiet);

v1::Metric MetricProto(Metric m);

// Prints "alicebench CMD: CODE (REASON): message" (and the field) on stderr; returns kExitRpc.
int ReportRpcError(const std::string& cmd, const absl::Status& s);

// `alicebench run` through the API: with `server` empty, a ServiceServer is started in this
// process on an ephemeral 127.0.0.1 port with the database `db`; the spec is submitted and
// watched (progress on stderr unless `quiet`) to its end. The server stops with this object.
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

  // Curves of the finished job as report.h's writers take them: quantiles {0.25, 0.5, 0.75}
  // and the 95% binomial CI of the median, like ComputeReportCurves.
  absl::StatusOr<std::vector<MetricCurves>> Curves(const std::vector<Metric>& metrics,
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

#endif  // ALICEBENCH_CLIENT_SERVICE_COMMANDS_H_
