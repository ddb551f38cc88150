// How a client reaches the service (docs/security.md): the one place channels are made, for the
// CLI (client/command_common.h) and the remote worker (server/workers_agent.h). Its own small
// target, alicebench_channel (gRPC and worker/common only), so the worker binary takes the
// CLI's credentials and flags without the CLI.
#ifndef ALICEBENCH_CLIENT_CHANNEL_H_
#define ALICEBENCH_CLIENT_CHANNEL_H_

#include <memory>
#include <string>

#include "CLI/CLI.hpp"
#include "absl/status/statusor.h"

namespace grpc {
class Channel;
}  // namespace grpc

namespace alicebench {

// All empty is a plaintext channel, as to a loopback development server.
struct ChannelOptions {
  std::string ca_file;      // --ca: PEM CA of the server's certificate; TLS when set
  std::string token_file;   // --token-file (ALICEBENCH_TOKEN_FILE): the bearer token, alone
  std::string client_cert;  // --client-cert: PEM certificate for mTLS (TLS even without --ca)
  std::string client_key;   // --client-key: its private key
};

// Large messages (GetTrial of a long trial, GetCurves of many checkpoints, a task's results)
// exceed gRPC's 4 MB default; a channel sends and receives up to this much.
inline constexpr int kMaxChannelMessageBytes = 256 << 20;

// Registers --ca (or $ALICEBENCH_CA), --token-file (or $ALICEBENCH_TOKEN_FILE), --client-cert
// and --client-key on `cmd`, filling *options. The token itself is never a flag.
void AddChannelFlags(CLI::App* cmd, ChannelOptions* options);

// A channel to host:port with TLS when ca_file or client_cert is set (server name checked
// against the certificate), and "authorization: Bearer TOKEN" on every call when token_file is
// set. A file that cannot be read, a token file that is empty, holds more than one word or is
// readable by others, a token for an address other than loopback without TLS (it would cross the
// network in clear text), or a client certificate without its key is InvalidArgument naming the
// flag.
absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& address,
                                                           const ChannelOptions& options);

// A plaintext channel with the same message limits (tests, and `alicebench run`'s own loopback
// server).
std::shared_ptr<grpc::Channel> MakePlaintextChannel(const std::string& address);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_CHANNEL_H_
