// alicebench-server: the gRPC service (jobs, results, admin, health, reflection).
//
//   alicebench-server [--config FILE] [--listen HOST:PORT] [--db PATH] [--threads N]
//                     [--tls-cert PEM --tls-key PEM [--tls-client-ca PEM]] [--tokens-file FILE]
//                     [--insecure-allow-remote]
//
// Flags override the config file, which overrides the defaults (server/config.h). Tokens come
// from the token file only, never from a flag (docs/security.md). The bound
// address is printed on stdout as "listening on HOST:PORT" once the server is SERVING (port 0
// picks a free one). SIGTERM or SIGINT shut it down gracefully (health NOT_SERVING first, then
// in-flight calls get server.shutdown_grace_ms); exit status 0 then, 1 when it cannot start.
#include <pthread.h>
#include <signal.h>

#include <cstdio>
#include <string>

#include "CLI/CLI.hpp"
#include "absl/time/time.h"
#include "server/config.h"
#include "server/job_manager.h"
#include "server/server.h"
#include "worker/solvers/sdp.h"

int main(int argc, char** argv) {
  alicebench::LimitBlasToOneThread();  // before any thread starts (worker/solvers/sdp.h)
  CLI::App app{"alicebench-server: runs alicebench experiments behind a gRPC API"};
  std::string config_file, listen, db, tls_cert, tls_key, tls_client_ca, tokens_file;
  bool insecure_allow_remote = false;
  int threads = -1;
  app.add_option("--config", config_file, "TOML config file (deploy/server.example.toml)");
  app.add_option("--listen", listen, "host:port to bind (default 127.0.0.1:0, a free port)");
  app.add_option("--db", db, "SQLite database file (default alicebench.db)");
  app.add_option("--threads", threads, "trial threads (default every core but one; 0: none)")
      ->check(CLI::Range(0, 1024));
  app.add_option("--tls-cert", tls_cert, "PEM certificate chain: serve TLS (server.tls.cert)");
  app.add_option("--tls-key", tls_key, "PEM private key of --tls-cert (server.tls.key)");
  app.add_option("--tls-client-ca", tls_client_ca,
                 "PEM CA: require client certificates it signed, mTLS (server.tls.client_ca)");
  app.add_option("--tokens-file", tokens_file,
                 "bearer tokens and their roles, \"ROLES TOKEN\" a line (server.auth.tokens_file)");
  app.add_flag("--insecure-allow-remote", insecure_allow_remote,
               "start on a non-loopback address without TLS and tokens "
               "(server.insecure_allow_remote)");
  bool version = false;
  app.add_flag("--version", version, "print the code version and exit");
  CLI11_PARSE(app, argc, argv);
  if (version) {
    std::printf("%s\n", alicebench::CodeVersion());
    return 0;
  }

  alicebench::ServerConfig config;
  if (!config_file.empty()) {
    absl::StatusOr<alicebench::ServerConfig> c = alicebench::LoadServerConfig(config_file);
    if (!c.ok()) {
      std::fprintf(stderr, "alicebench-server: %s\n", std::string(c.status().message()).c_str());
      return 1;
    }
    config = *c;
  }
  if (!listen.empty()) config.listen = listen;
  if (!db.empty()) config.db = db;
  if (threads >= 0) config.threads = threads;
  if (!tls_cert.empty()) config.tls_cert = tls_cert;
  if (!tls_key.empty()) config.tls_key = tls_key;
  if (!tls_client_ca.empty()) config.tls_client_ca = tls_client_ca;
  if (!tokens_file.empty()) config.tokens_file = tokens_file;
  if (insecure_allow_remote) config.insecure_allow_remote = true;
  if (absl::Status s = alicebench::ValidateServerConfig(config); !s.ok()) {
    std::fprintf(stderr, "alicebench-server: %s\n", std::string(s.message()).c_str());
    return 1;
  }

  // Every thread started from here on inherits the blocked mask; this thread takes the
  // signals with sigwait, so no handler runs inside gRPC, TBB or SQLite code.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  absl::StatusOr<std::unique_ptr<alicebench::ServiceServer>> server =
      alicebench::ServiceServer::Start(config);
  if (!server.ok()) {
    std::fprintf(stderr, "alicebench-server: %s\n", std::string(server.status().message()).c_str());
    return 1;
  }
  std::fprintf(stderr, "alicebench-server %s: database %s, %d trial threads\n",
               alicebench::CodeVersion(), config.db.c_str(), config.EffectiveThreads());
  if ((*server)->store()->QuickCheckedAtOpen()) {
    std::fprintf(stderr,
                 "alicebench-server: the store was not closed cleanly last time; its "
                 "quick_check passed\n");
  }
  std::printf("listening on %s\n", (*server)->address().c_str());
  std::fflush(stdout);

  int sig = 0;
  sigwait(&signals, &sig);
  std::fprintf(stderr, "alicebench-server: %s: shutting down (grace %lld ms)\n",
               sig == SIGTERM ? "SIGTERM" : "SIGINT",
               static_cast<long long>(config.shutdown_grace_ms));
  (*server)->Shutdown(absl::Milliseconds(config.shutdown_grace_ms));
  server->reset();
  std::fprintf(stderr, "alicebench-server: stopped\n");
  return 0;
}
