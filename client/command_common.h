// What every service command of the CLI shares (client/service_commands.cc,
// client/regress_commands.cc): the --server, --deadline and TLS/token flags, the connection they
// make, the input-error line and the JSON form of a message.
#ifndef ALICEBENCH_CLIENT_COMMAND_COMMON_H_
#define ALICEBENCH_CLIENT_COMMAND_COMMON_H_

#include <CLI/CLI.hpp>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "client/service_client.h"
#include "google/protobuf/message.h"

namespace alicebench {

// Every call has a deadline (docs/cli.md): long enough for GetCurves of a large job on a busy
// server, short enough that a dead server is reported promptly.
inline constexpr double kDefaultDeadlineSeconds = 30.0;

struct Common {
  std::string server;
  double deadline = kDefaultDeadlineSeconds;
  ChannelOptions channel;  // TLS and the bearer token (docs/security.md)
};

// --server HOST:PORT (or $ALICEBENCH_SERVER), --deadline SECONDS, and the channel's --ca FILE
// (or $ALICEBENCH_CA), --token-file FILE (or $ALICEBENCH_TOKEN_FILE), --client-cert FILE and
// --client-key FILE. A token is only ever read from a file, never given on the command line.
void AddCommon(CLI::App* cmd, Common* c);

// A client of c.server with c.deadline on every call; InvalidArgument when no server is given
// or a file of c.channel is unusable (naming the flag).
absl::StatusOr<std::unique_ptr<ServiceClient>> Connect(const Common& c);

// Prints "alicebench CMD: WHAT" on stderr; returns kExitInput (client/exit_codes.h).
int InputError(const std::string& cmd, const std::string& what);

// The message as indented JSON with the proto's field names (`-o json`).
std::string Json(const google::protobuf::Message& m);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_COMMAND_COMMON_H_
