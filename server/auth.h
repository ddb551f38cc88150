// Security of the service for remote use (docs/security.md): the bearer-token file and its roles,
// which role each method needs, the check of one call's token, and the TLS files of the config.
//
// The check runs in a grpc::AuthMetadataProcessor (MakeAuthProcessor), not in a server
// interceptor: the processor runs before any handler and its status (UNAUTHENTICATED,
// PERMISSION_DENIED) is the call's, while a server interceptor in gRPC 1.51 can neither fail a
// call with a status of its own nor keep the handler from running. The processor needs secure
// server credentials: TLS, or gRPC's local credentials on loopback (ServerCredentialsFor).
#ifndef ALICEBENCH_SERVER_AUTH_H_
#define ALICEBENCH_SERVER_AUTH_H_

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "server/config.h"

namespace grpc {
class AuthMetadataProcessor;
class ServerCredentials;
}  // namespace grpc

namespace alicebench {

// A token's roles, a bit set: a token may do what one of its roles allows and nothing else (an
// admin token does not submit unless its line also names submit).
enum Role : uint8_t { kRoleSubmit = 1, kRoleWork = 2, kRoleAdmin = 4 };
using RoleSet = uint8_t;

// "submit", "work", "admin"; "submit,admin" for a set (in that order); "none" for the empty set.
std::string RoleNames(RoleSet roles);

// A token shorter than this is refused: tokens are meant to be random (openssl rand -hex 32 is
// 64 characters); 16 characters of hex are still 64 bits, the least that is not guessable over
// the network.
inline constexpr size_t kMinTokenLength = 16;

// The tokens of a token file, as SHA-256 digests (the tokens themselves are not kept).
class TokenTable {
 public:
  using Digest = std::array<uint8_t, 32>;
  struct Entry {
    Digest digest;
    RoleSet roles;
  };

  // The token file's lines: "ROLES TOKEN", ROLES a comma-separated list of submit, work and
  // admin; blank lines and lines starting with '#' are skipped. An unknown role, a missing or
  // short token, a token with other than visible ASCII, or one given twice is InvalidArgument
  // naming `origin` and the line ("tokens.txt:3: ...").
  static absl::StatusOr<TokenTable> Parse(absl::string_view text, const std::string& origin);

  // The roles of `token`: the union over every entry whose digest equals the token's, each
  // compared in constant time, and every entry compared (no early exit), so the time taken says
  // nothing of which token, or which prefix of one, matched. 0 when none does.
  RoleSet RolesOf(absl::string_view token) const;

  size_t size() const { return entries_.size(); }

 private:
  std::vector<Entry> entries_;
};

// server.auth.tokens_file read and parsed. Errors name the key: unreadable, not a regular file,
// readable by others or writable by group or others (refused rather than warned: whoever can read
// the file holds every token, and `chmod 600` fixes it before the server starts), or a bad line.
absl::StatusOr<TokenTable> LoadTokenFile(const std::string& path);

// What a method needs, by its full name ("/alicebench.v1.Jobs/CreateJob").
enum class Access {
  kOpen,      // grpc.health.v1.Health: probes carry no token
  kAnyToken,  // server reflection: any valid token (the schema is public, the service is not)
  kRole,      // `role` below
  kNone,      // a method no role maps: refused (fail closed) once the token is valid
};
struct MethodAccess {
  Access access;
  Role role = kRoleSubmit;  // for kRole only
};
// Jobs, Results and Regress need submit, except Jobs.DeleteJob (admin); Admin needs admin;
// Workers needs work.
MethodAccess AccessOf(absl::string_view method);

// The check of one call: `authorization` is the value of its "authorization" metadata (nullopt
// when absent). OK, UNAUTHENTICATED (missing, not "Bearer TOKEN", or no such token) or
// PERMISSION_DENIED (the token lacks the role). Messages name the method and roles, never the
// token.
absl::Status Authorize(const TokenTable& tokens, absl::string_view method,
                       std::optional<absl::string_view> authorization);

// The processor that runs Authorize on each call and removes the authorization metadata from
// what the handlers see.
std::shared_ptr<grpc::AuthMetadataProcessor> MakeAuthProcessor(TokenTable tokens);

// The credentials config asks for: TLS from server.tls (client certificates required and checked
// against client_ca when it is set), else gRPC's local credentials when a token file is set (the
// listen address is loopback then: CheckListenPolicy), else plaintext. The token processor is
// installed when `tokens` is given. Errors name the key of a file that cannot be read.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentialsFor(
    const ServerConfig& config, std::optional<TokenTable> tokens);

// The start-up rule for the listen address (docs/security.md, "The start-up rule"): loopback
// (IsLoopbackListen, worker/common/loopback.h) is always allowed; any other address needs TLS and
// a token file, or server.insecure_allow_remote (--insecure-allow-remote). A token file without TLS
// is refused off loopback even then: its tokens would cross the network in clear text.
// FailedPrecondition naming the keys and the flag.
absl::Status CheckListenPolicy(const ServerConfig& config);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_AUTH_H_
