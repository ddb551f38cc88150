#include "client/channel.h"

#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "grpcpp/grpcpp.h"
#include "grpcpp/support/client_interceptor.h"
#include "worker/common/loopback.h"
#include "worker/common/secret_file.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

// Adds "authorization: Bearer TOKEN" to each call's initial metadata, so every stub on the
// channel (the CLI's, the worker's) sends it without touching its ClientContexts.
class BearerInterceptor final : public grpc::experimental::Interceptor {
 public:
  explicit BearerInterceptor(std::string value) : value_(std::move(value)) {}
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->emplace("authorization", value_);
    }
    methods->Proceed();
  }

 private:
  const std::string value_;
};

class BearerInterceptorFactory final
    : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit BearerInterceptorFactory(const std::string& token)
      : value_(absl::StrCat("Bearer ", token)) {}
  grpc::experimental::Interceptor* CreateClientInterceptor(
      grpc::experimental::ClientRpcInfo*) override {
    return new BearerInterceptor(value_);
  }

 private:
  const std::string value_;
};

// The token of a --token-file: the file's one word (a trailing newline is fine).
absl::StatusOr<std::string> ReadToken(const std::string& path) {
  constexpr char kFlag[] = "--token-file";
  AB_ASSIGN_OR_RETURN(std::string text, ReadSecretFile(path, kFlag));
  const std::string token(absl::StripAsciiWhitespace(text));
  if (token.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(kFlag, ": ", path,
                                                   ": empty; the file holds "
                                                   "the bearer token alone"));
  }
  for (char c : token) {
    if (c < 0x21 || c > 0x7e) {
      return absl::InvalidArgumentError(
          absl::StrCat(kFlag, ": ", path,
                       ": the file holds the bearer token alone, one word of visible ASCII "
                       "(not the server's \"ROLES TOKEN\" lines)"));
    }
  }
  return token;
}

}  // namespace

void AddChannelFlags(CLI::App* cmd, ChannelOptions* options) {
  cmd->add_option("--ca", options->ca_file, "PEM CA of the server's certificate: use TLS")
      ->envname("ALICEBENCH_CA");
  cmd->add_option("--token-file", options->token_file,
                  "File holding the bearer token (the token itself is never a flag)")
      ->envname("ALICEBENCH_TOKEN_FILE");
  cmd->add_option("--client-cert", options->client_cert, "PEM client certificate (mTLS)");
  cmd->add_option("--client-key", options->client_key, "PEM private key of --client-cert");
}

absl::StatusOr<std::shared_ptr<grpc::Channel>> MakeChannel(const std::string& address,
                                                           const ChannelOptions& options) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxChannelMessageBytes);
  args.SetMaxSendMessageSize(kMaxChannelMessageBytes);
  if (options.client_cert.empty() != options.client_key.empty()) {
    return absl::InvalidArgumentError(options.client_cert.empty()
                                          ? "--client-key: needs --client-cert (both or neither)"
                                          : "--client-cert: needs --client-key (both or neither)");
  }
  std::shared_ptr<grpc::ChannelCredentials> creds = grpc::InsecureChannelCredentials();
  const bool tls = !options.ca_file.empty() || !options.client_cert.empty();
  if (tls) {
    grpc::SslCredentialsOptions ssl;  // an empty CA: the system's roots
    if (!options.ca_file.empty()) {
      AB_ASSIGN_OR_RETURN(ssl.pem_root_certs, ReadPublicFile(options.ca_file, "--ca"));
    }
    if (!options.client_cert.empty()) {
      AB_ASSIGN_OR_RETURN(ssl.pem_cert_chain, ReadPublicFile(options.client_cert, "--client-cert"));
      AB_ASSIGN_OR_RETURN(ssl.pem_private_key, ReadSecretFile(options.client_key, "--client-key"));
    }
    creds = grpc::SslCredentials(ssl);
  }
  if (options.token_file.empty()) return grpc::CreateCustomChannel(address, creds, args);
  if (!tls && !IsLoopbackListen(address)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--token-file: ", address,
        " is not a loopback address, and without --ca the token would "
        "cross the network in clear text; give the server's CA with --ca (docs/security.md)"));
  }
  AB_ASSIGN_OR_RETURN(std::string token, ReadToken(options.token_file));
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> interceptors;
  interceptors.push_back(std::make_unique<BearerInterceptorFactory>(token));
  return grpc::experimental::CreateCustomChannelWithInterceptors(address, creds, args,
                                                                 std::move(interceptors));
}

std::shared_ptr<grpc::Channel> MakePlaintextChannel(const std::string& address) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxChannelMessageBytes);
  args.SetMaxSendMessageSize(kMaxChannelMessageBytes);
  return grpc::CreateCustomChannel(address, grpc::InsecureChannelCredentials(), args);
}

}  // namespace alicebench
