#include "server/auth.h"

#include <openssl/crypto.h>
#include <openssl/evp.h>

#include <utility>

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "grpcpp/security/auth_metadata_processor.h"
#include "grpcpp/security/server_credentials.h"
#include "worker/common/field_error.h"
#include "worker/common/loopback.h"
#include "worker/common/secret_file.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

constexpr char kTokensFileKey[] = "server.auth.tokens_file";
constexpr char kAuthorizationKey[] = "authorization";

// The service prefixes of the full method names, and the role each needs.
constexpr char kJobsPrefix[] = "/alicebench.v1.Jobs/";
constexpr char kDeleteJob[] = "/alicebench.v1.Jobs/DeleteJob";
constexpr char kResultsPrefix[] = "/alicebench.v1.Results/";
constexpr char kRegressPrefix[] = "/alicebench.v1.Regress/";
constexpr char kAdminPrefix[] = "/alicebench.v1.Admin/";
constexpr char kWorkersPrefix[] = "/alicebench.v1.Workers/";
constexpr char kHealthPrefix[] = "/grpc.health.v1.Health/";
// v1alpha is what Debian's grpc++_reflection serves; v1 is the newer name of the same service.
constexpr char kReflectionAlphaPrefix[] = "/grpc.reflection.v1alpha.ServerReflection/";
constexpr char kReflectionPrefix[] = "/grpc.reflection.v1.ServerReflection/";

// nullopt when OpenSSL fails (out of memory): no digest then, so nothing can match by accident.
std::optional<TokenTable::Digest> Sha256(absl::string_view data) {
  TokenTable::Digest d{};
  unsigned int n = 0;
  if (EVP_Digest(data.data(), data.size(), d.data(), &n, EVP_sha256(), nullptr) != 1 ||
      n != d.size()) {
    return std::nullopt;
  }
  return d;
}

absl::StatusOr<RoleSet> ParseRoles(absl::string_view text, const std::string& where) {
  RoleSet roles = 0;
  for (absl::string_view name : absl::StrSplit(text, ',')) {
    if (name == "submit") {
      roles |= kRoleSubmit;
    } else if (name == "work") {
      roles |= kRoleWork;
    } else if (name == "admin") {
      roles |= kRoleAdmin;
    } else {
      return absl::InvalidArgumentError(absl::StrCat(
          where, ": unknown role \"", absl::CEscape(name), "\" (roles: submit, work, admin)"));
    }
  }
  return roles;
}

bool VisibleAscii(absl::string_view s) {
  for (char c : s) {
    if (c < 0x21 || c > 0x7e) return false;
  }
  return true;
}

class TokenProcessor final : public grpc::AuthMetadataProcessor {
 public:
  explicit TokenProcessor(TokenTable tokens) : tokens_(std::move(tokens)) {}

  // A few digests and comparisons: cheap enough for gRPC's own thread.
  bool IsBlocking() const override { return false; }

  grpc::Status Process(const InputMetadata& md, grpc::AuthContext*, OutputMetadata* consumed,
                       OutputMetadata*) override {
    const auto path = md.find(":path");
    const absl::string_view method =
        path == md.end() ? absl::string_view()
                         : absl::string_view(path->second.data(), path->second.size());
    // Two would leave the one not checked to the handlers: refused.
    if (md.count(kAuthorizationKey) > 1) {
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                          absl::StrCat(method, ": more than one authorization metadata"));
    }
    std::optional<absl::string_view> authorization;
    if (const auto a = md.find(kAuthorizationKey); a != md.end()) {
      authorization = absl::string_view(a->second.data(), a->second.size());
      consumed->emplace(kAuthorizationKey, std::string(*authorization));
    }
    const absl::Status s = Authorize(tokens_, method, authorization);
    if (s.ok()) return grpc::Status::OK;
    return grpc::Status(static_cast<grpc::StatusCode>(s.code()), std::string(s.message()));
  }

 private:
  const TokenTable tokens_;
};

}  // namespace

std::string RoleNames(RoleSet roles) {
  std::vector<const char*> names;
  if (roles & kRoleSubmit) names.push_back("submit");
  if (roles & kRoleWork) names.push_back("work");
  if (roles & kRoleAdmin) names.push_back("admin");
  return names.empty() ? "none" : absl::StrJoin(names, ",");
}

absl::StatusOr<TokenTable> TokenTable::Parse(absl::string_view text, const std::string& origin) {
  TokenTable table;
  int line_number = 0;
  for (absl::string_view line : absl::StrSplit(text, '\n')) {
    ++line_number;
    line = absl::StripAsciiWhitespace(line);
    if (line.empty() || line[0] == '#') continue;
    const std::string where = absl::StrCat(origin, ":", line_number);
    std::vector<absl::string_view> fields =
        absl::StrSplit(line, absl::ByAnyChar(" \t"), absl::SkipEmpty());
    if (fields.size() != 2) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": expected \"ROLES TOKEN\" (e.g. \"submit,admin ",
                       "<the output of openssl rand -hex 32>\"), got ", fields.size(),
                       fields.size() == 1 ? " field (an empty token?)" : " fields"));
    }
    AB_ASSIGN_OR_RETURN(RoleSet roles, ParseRoles(fields[0], where));
    const absl::string_view token = fields[1];
    if (!VisibleAscii(token)) {
      return absl::InvalidArgumentError(
          absl::StrCat(where, ": the token may hold visible ASCII characters only"));
    }
    if (token.size() < kMinTokenLength) {
      return absl::InvalidArgumentError(absl::StrCat(where, ": the token has ", token.size(),
                                                     " characters; at least ", kMinTokenLength,
                                                     " (openssl rand -hex 32 makes one)"));
    }
    const std::optional<Digest> digest = Sha256(token);
    if (!digest.has_value()) {
      return absl::InternalError(absl::StrCat(where, ": SHA-256 of the token failed"));
    }
    for (size_t i = 0; i < table.entries_.size(); ++i) {
      if (table.entries_[i].digest == *digest) {
        return absl::InvalidArgumentError(
            absl::StrCat(where,
                         ": the same token as an earlier line; give one token one line, with all "
                         "its roles (\"submit,admin TOKEN\")"));
      }
    }
    table.entries_.push_back({*digest, roles});
  }
  if (table.entries_.empty()) {
    return absl::InvalidArgumentError(
        absl::StrCat(origin, ": no tokens (each line is \"ROLES TOKEN\")"));
  }
  return table;
}

RoleSet TokenTable::RolesOf(absl::string_view token) const {
  const std::optional<Digest> digest = Sha256(token);
  if (!digest.has_value()) return 0;
  RoleSet roles = 0;
  for (const Entry& e : entries_) {
    // CRYPTO_memcmp takes the same time whatever the bytes; the mask keeps the match out of
    // the control flow (0xff when equal, 0 when not).
    const int differs = CRYPTO_memcmp(e.digest.data(), digest->data(), digest->size()) != 0;
    roles |= static_cast<RoleSet>(e.roles & static_cast<RoleSet>(differs - 1));
  }
  return roles;
}

absl::StatusOr<TokenTable> LoadTokenFile(const std::string& path) {
  AB_ASSIGN_OR_RETURN(std::string text, ReadSecretFile(path, kTokensFileKey));
  absl::StatusOr<TokenTable> table = TokenTable::Parse(text, path);
  if (!table.ok()) {
    return FieldError(table.status().code(), kTokensFileKey, std::string(table.status().message()));
  }
  return table;
}

MethodAccess AccessOf(absl::string_view method) {
  if (absl::StartsWith(method, kHealthPrefix)) return {Access::kOpen};
  if (absl::StartsWith(method, kReflectionAlphaPrefix) ||
      absl::StartsWith(method, kReflectionPrefix)) {
    return {Access::kAnyToken};
  }
  if (method == kDeleteJob) return {Access::kRole, kRoleAdmin};
  if (absl::StartsWith(method, kJobsPrefix) || absl::StartsWith(method, kResultsPrefix) ||
      absl::StartsWith(method, kRegressPrefix)) {
    return {Access::kRole, kRoleSubmit};
  }
  if (absl::StartsWith(method, kAdminPrefix)) return {Access::kRole, kRoleAdmin};
  if (absl::StartsWith(method, kWorkersPrefix)) return {Access::kRole, kRoleWork};
  return {Access::kNone};
}

absl::Status Authorize(const TokenTable& tokens, absl::string_view method,
                       std::optional<absl::string_view> authorization) {
  const MethodAccess access = AccessOf(method);
  if (access.access == Access::kOpen) return absl::OkStatus();
  if (!authorization.has_value()) {
    return absl::UnauthenticatedError(
        absl::StrCat(method,
                     ": no bearer token; this server needs \"authorization: Bearer "
                     "TOKEN\" (alicebench --token-file FILE)"));
  }
  // RFC 6750: the scheme is case-insensitive, one space before the token.
  constexpr absl::string_view kScheme = "bearer ";
  if (authorization->size() <= kScheme.size() ||
      !absl::EqualsIgnoreCase(authorization->substr(0, kScheme.size()), kScheme)) {
    return absl::UnauthenticatedError(
        absl::StrCat(method, ": the authorization metadata is not \"Bearer TOKEN\""));
  }
  const RoleSet roles = tokens.RolesOf(authorization->substr(kScheme.size()));
  if (roles == 0) {
    return absl::UnauthenticatedError(absl::StrCat(method, ": the bearer token is not valid"));
  }
  switch (access.access) {
    case Access::kAnyToken:
      return absl::OkStatus();
    case Access::kRole:
      if ((roles & access.role) != 0) return absl::OkStatus();
      return absl::PermissionDeniedError(absl::StrCat(
          method, " needs role ", RoleNames(access.role), "; this token has ", RoleNames(roles)));
    default:
      return absl::PermissionDeniedError(absl::StrCat(method, ": no role may call this method"));
  }
}

std::shared_ptr<grpc::AuthMetadataProcessor> MakeAuthProcessor(TokenTable tokens) {
  return std::make_shared<TokenProcessor>(std::move(tokens));
}

absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> ServerCredentialsFor(
    const ServerConfig& config, std::optional<TokenTable> tokens) {
  std::shared_ptr<grpc::ServerCredentials> creds;
  if (!config.tls_cert.empty()) {
    AB_ASSIGN_OR_RETURN(std::string cert, ReadPublicFile(config.tls_cert, "server.tls.cert"));
    AB_ASSIGN_OR_RETURN(std::string key, ReadSecretFile(config.tls_key, "server.tls.key"));
    grpc::SslServerCredentialsOptions opts;
    if (!config.tls_client_ca.empty()) {
      AB_ASSIGN_OR_RETURN(opts.pem_root_certs,
                          ReadPublicFile(config.tls_client_ca, "server.tls.client_ca"));
      opts.client_certificate_request = GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY;
    }
    opts.pem_key_cert_pairs.push_back({std::move(key), std::move(cert)});
    creds = grpc::SslServerCredentials(opts);
  } else if (tokens.has_value()) {
    creds = grpc::experimental::LocalServerCredentials(
        absl::StartsWith(config.listen, "unix:") ? UDS : LOCAL_TCP);
  } else {
    return grpc::InsecureServerCredentials();
  }
  if (tokens.has_value()) creds->SetAuthMetadataProcessor(MakeAuthProcessor(std::move(*tokens)));
  return creds;
}

absl::Status CheckListenPolicy(const ServerConfig& config) {
  if (IsLoopbackListen(config.listen)) return absl::OkStatus();
  const bool tls = !config.tls_cert.empty();
  const bool tokens = !config.tokens_file.empty();
  if (tokens && !tls) {
    return absl::FailedPreconditionError(absl::StrCat(
        "server.listen: \"", config.listen,
        "\" is not a loopback address and server.auth.tokens_file is set without TLS: the "
        "tokens would cross the network in clear text. Set server.tls.cert and server.tls.key "
        "(--tls-cert, --tls-key; docs/security.md)"));
  }
  if ((tls && tokens) || config.insecure_allow_remote) return absl::OkStatus();
  return absl::FailedPreconditionError(absl::StrCat(
      "server.listen: \"", config.listen, "\" is not a loopback address, and the server has no ",
      tls ? "bearer tokens" : "TLS and no bearer tokens",
      ": whoever reaches the port could do everything. Set server.tls.cert, server.tls.key and "
      "server.auth.tokens_file (--tls-cert, --tls-key, --tokens-file; docs/security.md), or pass "
      "--insecure-allow-remote (server.insecure_allow_remote = true) to expose it anyway"));
}

}  // namespace alicebench
