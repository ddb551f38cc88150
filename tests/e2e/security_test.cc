// Security for remote use (docs/security.md, server/auth.h): the token file, the role of each
// method, the start-up rule for the listen address, and servers with TLS, mTLS and tokens on
// 127.0.0.1:0 with certificates made by openssl at test time (a CA, a server certificate for
// 127.0.0.1 and localhost, an expired one, a client certificate, a second CA).
#include <sys/stat.h>
#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "client/service_client.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "server/auth.h"
#include "server/config.h"
#include "server/server.h"
#include "tests/e2e/e2e_util.h"
#include "worker/common/field_error.h"
#include "worker/common/loopback.h"

namespace alicebench {
namespace {

using testing::TempDir;

// Random-looking tokens of the three roles (64 hex characters, as openssl rand -hex 32 makes).
const std::string kSubmitToken(64, 's');
const std::string kWorkToken = "0123456789abcdef0123456789abcdef0123456789abcdef0123456789abcdef";
const std::string kAdminToken = "fedcba9876543210fedcba9876543210fedcba9876543210fedcba9876543210";
// A token that is none of them but shares kAdminToken's first 63 characters.
const std::string kNearAdminToken = kAdminToken.substr(0, 63) + "1";

void WriteFile(const std::string& path, const std::string& text, mode_t mode = 0600) {
  std::FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr) << path;
  std::fwrite(text.data(), 1, text.size(), f);
  std::fclose(f);
  ASSERT_EQ(::chmod(path.c_str(), mode), 0) << path;
}

// --- the token file -----------------------------------------------------------------------

TEST(TokenTableTest, ParsesRolesAndSkipsCommentsAndBlankLines) {
  absl::StatusOr<TokenTable> t =
      TokenTable::Parse(absl::StrCat("# the CI's token\n\nsubmit ", kSubmitToken, "\n  work\t",
                                     kWorkToken, "  \nsubmit,admin ", kAdminToken, "\n"),
                        "tokens.txt");
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->size(), 3u);
  EXPECT_EQ(t->RolesOf(kSubmitToken), kRoleSubmit);
  EXPECT_EQ(t->RolesOf(kWorkToken), kRoleWork);
  EXPECT_EQ(t->RolesOf(kAdminToken), kRoleSubmit | kRoleAdmin);
  // Nothing but the whole token matches: not a prefix, not a longer string, not a neighbour.
  EXPECT_EQ(t->RolesOf(kAdminToken.substr(0, 63)), 0);
  EXPECT_EQ(t->RolesOf(kAdminToken + "0"), 0);
  EXPECT_EQ(t->RolesOf(kNearAdminToken), 0);
  EXPECT_EQ(t->RolesOf(""), 0);
}

TEST(TokenTableTest, BadLinesAreRefusedNamingTheLine) {
  const struct {
    std::string text;
    std::string expected;  // in the message
  } cases[] = {
      {absl::StrCat("submit ", kSubmitToken, "\nroot ", kWorkToken), "tokens.txt:2: unknown role"},
      {absl::StrCat("submit,sudo ", kSubmitToken), "tokens.txt:1: unknown role \"sudo\""},
      {"admin\n", "tokens.txt:1: expected \"ROLES TOKEN\""},
      {absl::StrCat("admin ", kAdminToken, " extra"), "tokens.txt:1: expected \"ROLES TOKEN\""},
      {"admin short", "tokens.txt:1: the token has 5 characters; at least 16"},
      {absl::StrCat("submit ", kSubmitToken, "\n#\nadmin ", kSubmitToken),
       "tokens.txt:3: the same token as an earlier line"},
      {absl::StrCat("submit ", kSubmitToken, "\xc3\xa9"), "tokens.txt:1: the token may hold"},
      {"# only comments\n\n", "tokens.txt: no tokens"},
  };
  for (const auto& c : cases) {
    absl::StatusOr<TokenTable> t = TokenTable::Parse(c.text, "tokens.txt");
    ASSERT_FALSE(t.ok()) << c.text;
    EXPECT_EQ(t.status().code(), absl::StatusCode::kInvalidArgument) << c.text;
    EXPECT_TRUE(absl::StrContains(t.status().message(), c.expected))
        << t.status() << "\nexpected: " << c.expected;
    // A bad line's token is never echoed.
    EXPECT_FALSE(absl::StrContains(t.status().message(), kSubmitToken)) << t.status();
  }
}

TEST(TokenTableTest, TheFileMustBeReadableByItsOwnerOnly) {
  TempDir dir;
  const std::string path = dir.File("tokens.txt");
  const std::string text = absl::StrCat("admin ", kAdminToken, "\n");
  WriteFile(path, text, 0644);
  absl::StatusOr<TokenTable> t = LoadTokenFile(path);
  ASSERT_FALSE(t.ok());
  EXPECT_TRUE(absl::StartsWith(t.status().message(), "server.auth.tokens_file: ")) << t.status();
  EXPECT_TRUE(absl::StrContains(t.status().message(), "chmod 600")) << t.status();
  ASSERT_TRUE(GetFieldError(t.status()).has_value());
  EXPECT_EQ(GetFieldError(t.status())->path, "server.auth.tokens_file");
  WriteFile(path, text, 0620);  // group-writable: someone could add a token
  EXPECT_FALSE(LoadTokenFile(path).ok());
  WriteFile(path, text, 0640);  // group-readable: a deployment's own group
  EXPECT_TRUE(LoadTokenFile(path).ok());
  WriteFile(path, "admin x\n", 0600);
  t = LoadTokenFile(path);
  ASSERT_FALSE(t.ok());
  EXPECT_TRUE(absl::StrContains(t.status().message(), "server.auth.tokens_file: ")) << t.status();
  EXPECT_TRUE(absl::StrContains(t.status().message(), absl::StrCat(path, ":1:"))) << t.status();
  t = LoadTokenFile(dir.File("absent.txt"));
  ASSERT_FALSE(t.ok());
  EXPECT_TRUE(absl::StartsWith(t.status().message(), "server.auth.tokens_file: ")) << t.status();
  EXPECT_TRUE(absl::StrContains(t.status().message(), "cannot open")) << t.status();
  t = LoadTokenFile(dir.path().string());
  ASSERT_FALSE(t.ok());
  EXPECT_TRUE(absl::StrContains(t.status().message(), "not a regular file")) << t.status();
}

// --- roles ----------------------------------------------------------------------------------

TEST(AuthorizeTest, EachMethodNeedsItsRole) {
  const std::map<std::string, Role> role_of = {
      {"/alicebench.v1.Jobs/CreateJob", kRoleSubmit},
      {"/alicebench.v1.Jobs/WatchJob", kRoleSubmit},
      {"/alicebench.v1.Jobs/DeleteJob", kRoleAdmin},
      {"/alicebench.v1.Results/GetCurves", kRoleSubmit},
      {"/alicebench.v1.Regress/StartRun", kRoleSubmit},
      {"/alicebench.v1.Admin/Backup", kRoleAdmin},
      {"/alicebench.v1.Admin/Compact", kRoleAdmin},
      {"/alicebench.v1.Workers/LeaseTasks", kRoleWork},
  };
  for (const auto& [method, role] : role_of) {
    const MethodAccess a = AccessOf(method);
    EXPECT_EQ(a.access, Access::kRole) << method;
    EXPECT_EQ(a.role, role) << method;
  }
  EXPECT_EQ(AccessOf("/grpc.health.v1.Health/Check").access, Access::kOpen);
  EXPECT_EQ(AccessOf("/grpc.health.v1.Health/Watch").access, Access::kOpen);
  EXPECT_EQ(AccessOf("/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo").access,
            Access::kAnyToken);
  EXPECT_EQ(AccessOf("/alicebench.v1.Unknown/Call").access, Access::kNone);
  EXPECT_EQ(AccessOf("/alicebench.v1.JobsX/CreateJob").access, Access::kNone);
  EXPECT_EQ(AccessOf("").access, Access::kNone);

  absl::StatusOr<TokenTable> t = TokenTable::Parse(
      absl::StrCat("submit ", kSubmitToken, "\nwork ", kWorkToken, "\nadmin ", kAdminToken),
      "tokens");
  ASSERT_TRUE(t.ok()) << t.status();
  const std::map<std::string, RoleSet> roles_of = {
      {kSubmitToken, kRoleSubmit}, {kWorkToken, kRoleWork}, {kAdminToken, kRoleAdmin}};
  for (const auto& [method, role] : role_of) {
    for (const auto& [token, roles] : roles_of) {
      const absl::Status s = Authorize(*t, method, absl::StrCat("Bearer ", token));
      if (roles & role) {
        EXPECT_TRUE(s.ok()) << method << " " << RoleNames(roles) << ": " << s;
      } else {
        EXPECT_EQ(s.code(), absl::StatusCode::kPermissionDenied) << method << " " << s;
        EXPECT_TRUE(absl::StrContains(s.message(), absl::StrCat("needs role ", RoleNames(role))))
            << s;
      }
      EXPECT_FALSE(absl::StrContains(s.message(), token)) << s;
    }
  }
}

TEST(AuthorizeTest, MissingOrWrongTokensAreUnauthenticated) {
  absl::StatusOr<TokenTable> t = TokenTable::Parse(absl::StrCat("admin ", kAdminToken), "tokens");
  ASSERT_TRUE(t.ok()) << t.status();
  const std::string m = "/alicebench.v1.Admin/Check";
  EXPECT_TRUE(Authorize(*t, m, absl::StrCat("Bearer ", kAdminToken)).ok());
  EXPECT_TRUE(Authorize(*t, m, absl::StrCat("bearer ", kAdminToken)).ok());  // RFC 6750
  for (const std::optional<std::string>& a : std::vector<std::optional<std::string>>{
           std::nullopt, "", "Bearer", "Bearer ", kAdminToken, absl::StrCat("Basic ", kAdminToken),
           absl::StrCat("Bearer ", kNearAdminToken), absl::StrCat("Bearer  ", kAdminToken)}) {
    const absl::Status s =
        a.has_value() ? Authorize(*t, m, absl::string_view(*a)) : Authorize(*t, m, std::nullopt);
    EXPECT_EQ(s.code(), absl::StatusCode::kUnauthenticated) << a.value_or("(none)") << ": " << s;
    EXPECT_FALSE(absl::StrContains(s.message(), kNearAdminToken.substr(0, 16))) << s;
  }
  // Health needs nothing; reflection any valid token; a method no role maps, none.
  EXPECT_TRUE(Authorize(*t, "/grpc.health.v1.Health/Check", std::nullopt).ok());
  const std::string reflection = "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo";
  EXPECT_EQ(Authorize(*t, reflection, std::nullopt).code(), absl::StatusCode::kUnauthenticated);
  EXPECT_TRUE(Authorize(*t, reflection, absl::StrCat("Bearer ", kAdminToken)).ok());
  EXPECT_EQ(Authorize(*t, "/x.Y/Z", std::nullopt).code(), absl::StatusCode::kUnauthenticated);
  EXPECT_EQ(Authorize(*t, "/x.Y/Z", absl::StrCat("Bearer ", kAdminToken)).code(),
            absl::StatusCode::kPermissionDenied);
}

// --- the listen address and the config --------------------------------------------------------

TEST(ListenPolicyTest, OnlyLoopbackStartsWithoutTlsAndTokens) {
  ServerConfig c;
  for (const char* loopback : {"127.0.0.1:0", "localhost:7340", "[::1]:0", "unix:/tmp/ab.sock"}) {
    c.listen = loopback;
    EXPECT_TRUE(CheckListenPolicy(c).ok()) << loopback;
  }
  for (const char* exposed : {"0.0.0.0:0", "[::]:0", ":7340", "10.0.0.1:7340"}) {
    c = ServerConfig();
    c.listen = exposed;
    absl::Status s = CheckListenPolicy(c);
    EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << exposed;
    EXPECT_TRUE(absl::StrContains(s.message(), "--insecure-allow-remote")) << s;
    EXPECT_TRUE(absl::StrContains(s.message(), "server.insecure_allow_remote")) << s;
    c.tls_cert = "server.pem";
    c.tls_key = "server.key";
    s = CheckListenPolicy(c);  // TLS alone: anyone may still call
    EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << exposed;
    EXPECT_TRUE(absl::StrContains(s.message(), "no bearer tokens")) << s;
    c.tokens_file = "tokens.txt";
    EXPECT_TRUE(CheckListenPolicy(c).ok()) << exposed;
    c.tls_cert.clear();
    c.tls_key.clear();
    c.insecure_allow_remote = true;  // tokens in clear text: refused even so
    s = CheckListenPolicy(c);
    EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << exposed;
    EXPECT_TRUE(absl::StrContains(s.message(), "clear text")) << s;
    c.tokens_file.clear();
    EXPECT_TRUE(CheckListenPolicy(c).ok()) << exposed;
  }
}

TEST(SecurityConfigTest, TlsAndAuthSectionsAreReadAndChecked) {
  absl::StatusOr<ServerConfig> c = ParseServerConfig(R"(
[server]
listen = "0.0.0.0:7340"
insecure_allow_remote = true
[server.tls]
cert = "/etc/alicebench/server.pem"
key = "/etc/alicebench/server.key"
client_ca = "/etc/alicebench/clients.pem"
[server.auth]
tokens_file = "/etc/alicebench/tokens"
)",
                                                     "server.toml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->tls_cert, "/etc/alicebench/server.pem");
  EXPECT_EQ(c->tls_key, "/etc/alicebench/server.key");
  EXPECT_EQ(c->tls_client_ca, "/etc/alicebench/clients.pem");
  EXPECT_EQ(c->tokens_file, "/etc/alicebench/tokens");
  EXPECT_TRUE(c->insecure_allow_remote);
  const struct {
    std::string text;
    std::string expected;
  } bad[] = {
      {"[server.tls]\ncert = \"a.pem\"\n", "server.tls.key: empty, but server.tls.cert is set"},
      {"[server.tls]\nkey = \"a.key\"\n", "server.tls.cert: empty, but server.tls.key is set"},
      {"[server.tls]\nclient_ca = \"ca.pem\"\n", "server.tls.client_ca: client certificates"},
      {"[server.tls]\ncrt = \"a.pem\"\n", "server.tls.crt: unknown key"},
      {"[server.auth]\ntokens = \"t\"\n", "server.auth.tokens: unknown key"},
      {"[server.auth]\ntokens_file = 3\n", "server.auth.tokens_file: expected a string"},
      {"[server]\ninsecure_allow_remote = \"yes\"\n", "server.insecure_allow_remote: expected"},
      {"[limits.tls]\ncert = \"a\"\n", "limits.tls: unknown key"},
  };
  for (const auto& b : bad) {
    absl::StatusOr<ServerConfig> r = ParseServerConfig(b.text, "server.toml");
    ASSERT_FALSE(r.ok()) << b.text;
    EXPECT_TRUE(absl::StrContains(r.status().message(), b.expected))
        << r.status() << "\nexpected: " << b.expected;
  }
}

TEST(SecurityConfigTest, TheExampleConfigReadsAndStartsOnLoopbackWithoutTls) {
  absl::StatusOr<ServerConfig> c =
      LoadServerConfig(absl::StrCat(ALICEBENCH_SOURCE_DIR, "/deploy/server.example.toml"));
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_TRUE(IsLoopbackListen(c->listen)) << c->listen;
  EXPECT_TRUE(CheckListenPolicy(*c).ok());
  EXPECT_TRUE(c->tls_cert.empty() && c->tls_key.empty() && c->tls_client_ca.empty());
  EXPECT_TRUE(c->tokens_file.empty());
  EXPECT_FALSE(c->insecure_allow_remote);
}

// The override itself is CheckListenPolicy's (above): no test binds beyond loopback, not even
// briefly, so Start is checked on the refusal only.
TEST(ListenPolicyTest, StartRefusesAnExposedPlaintextServerBeforeOpeningTheStore) {
  TempDir dir;
  ServerConfig c;
  c.listen = "0.0.0.0:0";
  c.db = dir.File("exposed.db");
  c.threads = 1;
  absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_TRUE(absl::StrContains(s.status().message(), "--insecure-allow-remote")) << s.status();
  EXPECT_FALSE(std::filesystem::exists(c.db)) << "refused before the store was opened";
}

#ifdef ALICEBENCH_SERVER_BIN
TEST(ListenPolicyTest, TheServerBinaryExitsOneNamingTheFlag) {
  TempDir dir;
  const std::string err = dir.File("stderr.txt");
  const std::string cmd = absl::StrCat(ALICEBENCH_SERVER_BIN, " --listen 0.0.0.0:0 --db ",
                                       dir.File("x.db"), " 2>", err, " >/dev/null");
  const int rc = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(rc)) << cmd;
  EXPECT_EQ(WEXITSTATUS(rc), 1);
  const std::string text = testing::ReadFile(err);
  EXPECT_TRUE(absl::StrContains(text, "--insecure-allow-remote")) << text;
  EXPECT_TRUE(absl::StrContains(text, "0.0.0.0:0")) << text;
}
#endif

// --- servers with TLS and tokens ------------------------------------------------------------

// The certificates, made once for the suite by openssl in a temporary directory.
class Certs {
 public:
  // Empty when openssl is missing or failed (the message then says why).
  static const Certs& Get() {
    static const Certs* certs = new Certs();
    return *certs;
  }
  bool ok() const { return error_.empty(); }
  const std::string& error() const { return error_; }
  std::string File(const std::string& name) const { return dir_.File(name); }

 private:
  Certs() {
    if (std::system("command -v openssl >/dev/null 2>&1") != 0) {
      error_ = "openssl is not installed (deploy/install-deps.sh installs it)";
      return;
    }
    const std::string d = dir_.path().string();
    // EC keys: fast to make. -days -1 makes a certificate whose notAfter is a day before now
    // (OpenSSL 3.0's x509 has no -not_after; a negative -days is what it takes).
    const std::string script = absl::StrCat(R"(set -e
cd ')",
                                            d, R"('
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }
ca() { key "$1.key"; openssl req -x509 -new -key "$1.key" -out "$1.pem" -days 2 -subj "/CN=$2"; }
ca ca "alicebench test CA"
ca other_ca "another CA"
printf 'subjectAltName=DNS:localhost,IP:127.0.0.1\n' > server.ext
printf 'extendedKeyUsage=clientAuth\n' > client.ext
key server.key
openssl req -new -key server.key -out server.csr -subj /CN=localhost
openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out server.pem \
  -days 2 -extfile server.ext 2>/dev/null
openssl x509 -req -in server.csr -CA ca.pem -CAkey ca.key -CAcreateserial -out expired.pem \
  -days -1 -extfile server.ext 2>/dev/null
for who in client:ca stranger:other_ca; do
  name=${who%%:*}; signer=${who##*:}
  key $name.key
  openssl req -new -key $name.key -out $name.csr -subj /CN=$name
  openssl x509 -req -in $name.csr -CA $signer.pem -CAkey $signer.key -CAcreateserial \
    -out $name.pem -days 2 -extfile client.ext 2>/dev/null
done
chmod 600 *.key
)");
    const std::string script_file = dir_.File("make.sh");
    WriteFile(script_file, script);
    const std::string cmd = absl::StrCat("bash '", script_file, "' >'", d, "/make.log' 2>&1");
    if (std::system(cmd.c_str()) != 0) {
      error_ = absl::StrCat("openssl failed: ", testing::ReadFile(dir_.File("make.log")));
    }
  }
  TempDir dir_;
  std::string error_;
};

// One call of `method` with an empty request on `channel` (and `authorization` metadata added
// to the channel's own, if any): its status only.
grpc::Status RawCall(const std::shared_ptr<grpc::Channel>& channel, const std::string& method,
                     const std::string& authorization = "") {
  grpc::GenericStub stub(channel);
  grpc::ClientContext ctx;
  if (!authorization.empty()) ctx.AddMetadata("authorization", authorization);
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  grpc::Slice empty;
  grpc::ByteBuffer request(&empty, 1), response;
  grpc::CompletionQueue cq;
  std::unique_ptr<grpc::GenericClientAsyncResponseReader> call =
      stub.PrepareUnaryCall(&ctx, method, request, &cq);
  call->StartCall();
  grpc::Status s;
  call->Finish(&response, &s, call.get());
  void* tag = nullptr;
  bool ok = false;
  cq.Next(&tag, &ok);
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  return s;
}

class SecureServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!Certs::Get().ok()) GTEST_SKIP() << Certs::Get().error();
    WriteFile(dir_.File("tokens.txt"), absl::StrCat("submit ", kSubmitToken, "\nwork ", kWorkToken,
                                                    "\nadmin ", kAdminToken, "\n"));
    for (const auto& [name, token] :
         std::map<std::string, std::string>{{"submit", kSubmitToken},
                                            {"work", kWorkToken},
                                            {"admin", kAdminToken},
                                            {"wrong", kNearAdminToken}}) {
      WriteFile(dir_.File(name + ".token"), token + "\n");
    }
  }

  // A server on 127.0.0.1:0 with the tokens and, unless `cert` is empty, TLS from Certs.
  std::unique_ptr<ServiceServer> StartServer(const std::string& cert, bool mtls = false,
                                             bool tokens = true) {
    ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.db = dir_.File(absl::StrCat("db", ++servers_, ".db"));
    c.threads = 1;
    if (!cert.empty()) {
      c.tls_cert = Certs::Get().File(cert);
      c.tls_key = Certs::Get().File("server.key");
    }
    if (mtls) c.tls_client_ca = Certs::Get().File("ca.pem");
    if (tokens) c.tokens_file = dir_.File("tokens.txt");
    absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
    EXPECT_TRUE(s.ok()) << s.status();
    return s.ok() ? std::move(*s) : nullptr;
  }

  // Options with the test CA (or `ca`), and the token file of `role` unless it is empty.
  ChannelOptions Options(const std::string& role, const std::string& ca = "ca.pem") {
    ChannelOptions o;
    if (!ca.empty()) o.ca_file = Certs::Get().File(ca);
    if (!role.empty()) o.token_file = dir_.File(role + ".token");
    return o;
  }
  std::shared_ptr<grpc::Channel> Channel(const ServiceServer& s, const ChannelOptions& o) {
    absl::StatusOr<std::shared_ptr<grpc::Channel>> ch = MakeChannel(s.address(), o);
    EXPECT_TRUE(ch.ok()) << ch.status();
    return ch.ok() ? *ch : nullptr;
  }
  grpc::StatusCode Code(const ServiceServer& s, const ChannelOptions& o,
                        const std::string& method) {
    return RawCall(Channel(s, o), method).error_code();
  }

  TempDir dir_;
  int servers_ = 0;
};

// Past authentication and authorisation: whatever the handler (or the absent Workers service)
// answers an empty request.
bool Admitted(grpc::StatusCode c) {
  return c != grpc::StatusCode::UNAUTHENTICATED && c != grpc::StatusCode::PERMISSION_DENIED &&
         c != grpc::StatusCode::UNAVAILABLE;
}

TEST_F(SecureServerTest, EachRoleMayCallItsMethodsAndNoOthers) {
  std::unique_ptr<ServiceServer> server = StartServer("server.pem");
  ASSERT_NE(server, nullptr);
  const std::vector<std::string> submit = {
      "/alicebench.v1.Jobs/ListJobs", "/alicebench.v1.Jobs/GetJob",
      "/alicebench.v1.Results/GetCurves", "/alicebench.v1.Regress/ListSuites"};
  const std::vector<std::string> admin = {
      "/alicebench.v1.Admin/Check", "/alicebench.v1.Admin/Backup", "/alicebench.v1.Jobs/DeleteJob"};
  // The Workers service is not registered here: admitted, its calls are UNIMPLEMENTED.
  const std::vector<std::string> work = {"/alicebench.v1.Workers/LeaseTasks"};
  const std::map<std::string, const std::vector<std::string>*> allowed = {
      {"submit", &submit}, {"admin", &admin}, {"work", &work}};
  for (const auto& [role, mine] : allowed) {
    const ChannelOptions o = Options(role);
    for (const auto& [other, theirs] : allowed) {
      for (const std::string& m : *theirs) {
        const grpc::StatusCode c = Code(*server, o, m);
        if (other == role) {
          EXPECT_TRUE(Admitted(c)) << role << " calling " << m << ": " << c;
        } else {
          EXPECT_EQ(c, grpc::StatusCode::PERMISSION_DENIED) << role << " calling " << m;
        }
      }
    }
  }
  EXPECT_EQ(Code(*server, Options("work"), "/alicebench.v1.Workers/LeaseTasks"),
            grpc::StatusCode::UNIMPLEMENTED);

  // Typed calls through the CLI's client: submit lists jobs, admin checks the store.
  absl::StatusOr<std::unique_ptr<ServiceClient>> submitter =
      ServiceClient::Connect(server->address(), absl::Seconds(10), Options("submit"));
  ASSERT_TRUE(submitter.ok()) << submitter.status();
  EXPECT_TRUE((*submitter)->ListJobs({}).ok());
  const absl::Status denied = (*submitter)->Check().status();
  EXPECT_EQ(denied.code(), absl::StatusCode::kPermissionDenied) << denied;
  EXPECT_TRUE(absl::StrContains(denied.message(), "needs role admin; this token has submit"))
      << denied;
  absl::StatusOr<std::unique_ptr<ServiceClient>> admin_client =
      ServiceClient::Connect(server->address(), absl::Seconds(10), Options("admin"));
  ASSERT_TRUE(admin_client.ok()) << admin_client.status();
  absl::StatusOr<v1::CheckResponse> check = (*admin_client)->Check();
  ASSERT_TRUE(check.ok()) << check.status();
  EXPECT_TRUE(check->ok());
  EXPECT_EQ((*admin_client)->DeleteJob("jobs/absent").code(), absl::StatusCode::kNotFound);
}

TEST_F(SecureServerTest, NoTokenOrAWrongOneIsUnauthenticatedAndHealthIsOpen) {
  std::unique_ptr<ServiceServer> server = StartServer("server.pem");
  ASSERT_NE(server, nullptr);
  for (const char* m : {"/alicebench.v1.Jobs/ListJobs", "/alicebench.v1.Admin/Check",
                        "/alicebench.v1.Workers/LeaseTasks"}) {
    EXPECT_EQ(Code(*server, Options(""), m), grpc::StatusCode::UNAUTHENTICATED) << m;
    const grpc::Status s = RawCall(Channel(*server, Options("wrong")), m);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::UNAUTHENTICATED) << m;
    EXPECT_FALSE(absl::StrContains(s.error_message(), kNearAdminToken)) << s.error_message();
  }
  // A second authorization beside a valid one is not left for the handlers to see.
  EXPECT_EQ(RawCall(Channel(*server, Options("submit")), "/alicebench.v1.Jobs/ListJobs",
                    absl::StrCat("Bearer ", kAdminToken))
                .error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(Code(*server, Options(""), "/grpc.health.v1.Health/Check"), grpc::StatusCode::OK);
  // Reflection: any valid token.
  EXPECT_EQ(Code(*server, Options(""),
                 "/grpc.reflection.v1alpha.ServerReflection/"
                 "ServerReflectionInfo"),
            grpc::StatusCode::UNAUTHENTICATED);
}

TEST_F(SecureServerTest, TheRightCaConnectsAWrongCaAnExpiredCertificateOrPlaintextDoNot) {
  std::unique_ptr<ServiceServer> server = StartServer("server.pem");
  ASSERT_NE(server, nullptr);
  const std::string list = "/alicebench.v1.Jobs/ListJobs";
  EXPECT_EQ(Code(*server, Options("submit"), list), grpc::StatusCode::OK);
  // localhost is in the certificate too.
  absl::StatusOr<std::shared_ptr<grpc::Channel>> by_name =
      MakeChannel(absl::StrCat("localhost:", server->port()), Options("submit"));
  ASSERT_TRUE(by_name.ok()) << by_name.status();
  EXPECT_EQ(RawCall(*by_name, list).error_code(), grpc::StatusCode::OK);
  EXPECT_EQ(Code(*server, Options("submit", "other_ca.pem"), list), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(Code(*server, Options("submit", ""), list), grpc::StatusCode::UNAVAILABLE)
      << "a plaintext client must not reach a TLS server";
  EXPECT_EQ(testing::HealthStatus(server->address()), -1);

  std::unique_ptr<ServiceServer> expired = StartServer("expired.pem");
  ASSERT_NE(expired, nullptr);
  EXPECT_EQ(Code(*expired, Options("submit"), list), grpc::StatusCode::UNAVAILABLE);
  EXPECT_EQ(Code(*expired, Options(""), "/grpc.health.v1.Health/Check"),
            grpc::StatusCode::UNAVAILABLE);
}

TEST_F(SecureServerTest, MutualTlsNeedsAClientCertificateOfItsCa) {
  std::unique_ptr<ServiceServer> server = StartServer("server.pem", /*mtls=*/true);
  ASSERT_NE(server, nullptr);
  const std::string list = "/alicebench.v1.Jobs/ListJobs";
  EXPECT_EQ(Code(*server, Options("submit"), list), grpc::StatusCode::UNAVAILABLE);
  ChannelOptions o = Options("submit");
  o.client_cert = Certs::Get().File("client.pem");
  o.client_key = Certs::Get().File("client.key");
  EXPECT_EQ(Code(*server, o, list), grpc::StatusCode::OK);
  o.token_file.clear();  // the certificate does not replace the token
  EXPECT_EQ(Code(*server, o, list), grpc::StatusCode::UNAUTHENTICATED);
  ChannelOptions stranger = Options("submit");
  stranger.client_cert = Certs::Get().File("stranger.pem");
  stranger.client_key = Certs::Get().File("stranger.key");
  EXPECT_EQ(Code(*server, stranger, list), grpc::StatusCode::UNAVAILABLE);
}

TEST_F(SecureServerTest, TokensWithoutTlsOnLoopback) {
  std::unique_ptr<ServiceServer> server = StartServer("");
  ASSERT_NE(server, nullptr);
  const std::string list = "/alicebench.v1.Jobs/ListJobs";
  EXPECT_EQ(Code(*server, Options("submit", ""), list), grpc::StatusCode::OK);
  EXPECT_EQ(Code(*server, Options("admin", ""), list), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(Code(*server, Options("", ""), list), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(testing::HealthStatus(server->address()), 1);
}

TEST_F(SecureServerTest, BadFilesAreRefusedNamingTheKeyOrFlag) {
  // Server: a key others can read, a certificate that is not there.
  ServerConfig c;
  c.db = dir_.File("bad.db");
  c.tls_cert = Certs::Get().File("server.pem");
  c.tls_key = dir_.File("open.key");
  WriteFile(c.tls_key, testing::ReadFile(Certs::Get().File("server.key")), 0644);
  absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(absl::StartsWith(s.status().message(), "server.tls.key: ")) << s.status();
  c.tls_key = Certs::Get().File("server.key");
  c.tls_cert = dir_.File("absent.pem");
  s = ServiceServer::Start(c);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(absl::StartsWith(s.status().message(), "server.tls.cert: ")) << s.status();
  c.tls_cert = dir_.File("garbage.pem");  // not PEM: gRPC cannot listen with it
  WriteFile(c.tls_cert, "not a certificate\n");
  s = ServiceServer::Start(c);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(absl::StrContains(s.status().message(), "server.tls.cert and server.tls.key are not"))
      << s.status();
  c.tls_cert = Certs::Get().File("server.pem");
  c.tokens_file = dir_.File("absent-tokens.txt");
  s = ServiceServer::Start(c);
  ASSERT_FALSE(s.ok());
  EXPECT_TRUE(absl::StartsWith(s.status().message(), "server.auth.tokens_file: ")) << s.status();

  // Client: each flag named.
  const auto client_error = [&](const ChannelOptions& o) {
    absl::StatusOr<std::shared_ptr<grpc::Channel>> ch = MakeChannel("127.0.0.1:1", o);
    return ch.ok() ? std::string("(ok)") : std::string(ch.status().message());
  };
  ChannelOptions o;
  o.ca_file = dir_.File("absent.pem");
  EXPECT_TRUE(absl::StartsWith(client_error(o), "--ca: ")) << client_error(o);
  o = ChannelOptions();
  o.token_file = dir_.File("open.token");
  WriteFile(o.token_file, kSubmitToken, 0644);
  EXPECT_TRUE(absl::StartsWith(client_error(o), "--token-file: ")) << client_error(o);
  EXPECT_TRUE(absl::StrContains(client_error(o), "chmod 600")) << client_error(o);
  WriteFile(o.token_file, "\n", 0600);
  EXPECT_TRUE(absl::StrContains(client_error(o), "--token-file: ")) << client_error(o);
  WriteFile(o.token_file, absl::StrCat("submit ", kSubmitToken, "\n"), 0600);
  EXPECT_TRUE(absl::StrContains(client_error(o), "the bearer token alone")) << client_error(o);
  EXPECT_FALSE(absl::StrContains(client_error(o), kSubmitToken)) << client_error(o);
  // A token in clear text goes to loopback only.
  WriteFile(o.token_file, kSubmitToken, 0600);
  EXPECT_EQ(client_error(o), "(ok)");
  const absl::StatusOr<std::shared_ptr<grpc::Channel>> remote = MakeChannel("192.0.2.1:7340", o);
  ASSERT_FALSE(remote.ok());
  EXPECT_TRUE(absl::StartsWith(remote.status().message(), "--token-file: ")) << remote.status();
  EXPECT_TRUE(absl::StrContains(remote.status().message(), "--ca")) << remote.status();
  o = ChannelOptions();
  o.client_cert = Certs::Get().File("client.pem");
  EXPECT_TRUE(absl::StartsWith(client_error(o), "--client-cert: needs --client-key"))
      << client_error(o);
  o.client_key = dir_.File("absent.key");
  EXPECT_TRUE(absl::StartsWith(client_error(o), "--client-key: ")) << client_error(o);
}

}  // namespace
}  // namespace alicebench
