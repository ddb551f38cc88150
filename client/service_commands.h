// The service commands of the `alicebench` CLI (docs/cli.md): submit, jobs list|get|wait|
// cancel|watch, curves, compare, trials, plot, admin backup|check. Each talks to a server
// (--server HOST:PORT, or $ALICEBENCH_SERVER) with a deadline on every call (--deadline).
// Data goes to stdout, progress and logs to stderr; exit codes are client/exit_codes.h's.
// Everything they print comes from the API: a job's ReportInfo (GetJob with view REPORT)
// labels its curves, so this code needs protos and gRPC, not the engine.
#ifndef ALICEBENCH_CLIENT_SERVICE_COMMANDS_H_
#define ALICEBENCH_CLIENT_SERVICE_COMMANDS_H_

#include <CLI/CLI.hpp>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "alicebench/v1/service.pb.h"
#include "alicebench/v1/spec.pb.h"
#include "client/service_client.h"

namespace alicebench {

// Reads a spec file (TOML or JSON, files it names resolved): `submit` sends what it returns.
// The binary passes the engine's parser (worker/model/spec_io.h's ParseSpecFile); its errors name
// the file's field.
using SpecFileReader = std::function<absl::StatusOr<v1::ExperimentSpec>(const std::string& path)>;

// Adds every service subcommand to `app`; each callback stores its exit code in *exit_code.
void RegisterServiceCommands(CLI::App& app, int* exit_code, SpecFileReader read_spec);

// Shared with `alicebench run` (which goes through the same API).

// What a report needs to label the job's curves: GetJob with view REPORT.
absl::StatusOr<v1::ReportInfo> FetchReportInfo(ServiceClient& client, const std::string& job);
// GetCurves for each metric (of `algorithms`, exact labels; empty: all); the warnings of the first
// response go to stderr (the same trials are left out of every metric).
absl::StatusOr<std::vector<v1::GetCurvesResponse>> FetchCurves(
    ServiceClient& client, const std::string& job, const std::vector<v1::Metric>& metrics,
    const std::vector<double>& quantiles, const std::vector<int64_t>& at, double ci_level,
    const std::vector<std::string>& algorithms = {});
// Watches to the end with a progress bar (a terminal) or plain lines (otherwise) on stderr.
absl::StatusOr<v1::JobProgress> WatchWithProgress(ServiceClient& client, const std::string& job,
                                                  bool quiet);

// A fresh CreateJob request_id, "cli-" and 16 random hex digits.
std::string NewRequestId();

// Prints "alicebench CMD: CODE (REASON): message" (and the field) on stderr; returns kExitRpc.
int ReportRpcError(const std::string& cmd, const absl::Status& s);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_SERVICE_COMMANDS_H_
