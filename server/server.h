// The alicebench service as an object: the store, the job manager, the gRPC server with the
// health service and reflection. alicebench-server's main() and `alicebench run` (in process,
// on an ephemeral loopback port) both use it, and so do the end-to-end tests.
#ifndef ALICEBENCH_SERVER_SERVER_H_
#define ALICEBENCH_SERVER_SERVER_H_

#include <atomic>
#include <memory>
#include <mutex>
#include <string>

#include "absl/base/thread_annotations.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "server/config.h"
#include "server/job_manager.h"
#include "server/store.h"

namespace grpc {
class Server;
}

namespace alicebench {

class ServiceImpls;  // the gRPC service objects (server.cc)

class ServiceServer {
 public:
  // Refuses a listen address CheckListenPolicy (server/auth.h) refuses and a bad token file,
  // opens the store (migrating it; refuses a newer schema or a corrupt file), resumes the
  // unfinished jobs and starts serving on config.listen, with TLS and bearer tokens when the
  // config has them. Health is SERVING once this returns.
  static absl::StatusOr<std::unique_ptr<ServiceServer>> Start(const ServerConfig& config);
  ~ServiceServer();  // Shutdown(config.shutdown_grace_ms)

  int port() const { return port_; }
  // "host:port" with the bound port, for clients.
  const std::string& address() const { return address_; }

  // Graceful: health NOT_SERVING first, new jobs refused, watchers ended, running trials
  // interrupted (finished ones stored; their jobs resume at the next start), in-flight calls
  // get `grace` to finish before they are cancelled, then the store is flushed and closed.
  // Idempotent and thread-safe.
  void Shutdown(absl::Duration grace);
  // Blocks until Shutdown() has completed.
  void Wait();

  JobManager* jobs() { return jobs_.get(); }
  Store* store() { return store_.get(); }

 private:
  ServiceServer() = default;

  ServerConfig config_;
  std::unique_ptr<Store> store_;
  std::unique_ptr<JobManager> jobs_;
  std::unique_ptr<ServiceImpls> services_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  std::string address_;
  std::mutex shutdown_mu_;
  bool shut_down_ ABSL_GUARDED_BY(shutdown_mu_) = false;
};

// "host:port" as bound: the host of `listen` ("0.0.0.0", "[::]", a name) with the port gRPC
// chose; ":PORT" (every interface) gives "[::]:PORT".
std::string BoundAddress(const std::string& listen, int port);
}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_SERVER_H_
