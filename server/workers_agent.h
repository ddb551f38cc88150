// A remote worker (the alicebench-worker binary, docs/scale-out.md): leases tasks from a
// server's Workers service, runs them with the engine on its own TBB arena and sends their
// results back in the store's exact encoding. It renews its leases by heartbeat, fetches each
// spec once by hash and keeps it, backs off with jitter while the server is away, and on stop
// (SIGTERM) interrupts its tasks between trials and releases their leases.
//
// It lives beside the service, not in worker/: worker/ knows no gRPC, and the worker shares the
// service's trial codec and code version.
#ifndef ALICEBENCH_SERVER_WORKERS_AGENT_H_
#define ALICEBENCH_SERVER_WORKERS_AGENT_H_

#include <atomic>
#include <memory>
#include <string>

#include "client/channel.h"
#include "grpcpp/grpcpp.h"

namespace alicebench {

struct WorkerOptions {
  std::string server;  // host:port of the server
  ChannelOptions channel;  // TLS and the `work` token, as the CLI's (client/channel.h)
  int threads = 1;     // tasks run at once, one TBB thread each
  // Exit once this long without a task (0: never), for batch allocations.
  double exit_when_idle_seconds = 0;
  std::string worker_id;  // empty: host:pid
  // Testing only (fault injection): every result's last cumulative cost has its lowest bit
  // flipped after its digest was computed, so the server's digest check must refuse it.
  bool damage_results_for_testing = false;
};

// Runs until *stop becomes true (then interrupts and releases its tasks) or it has been idle
// for options.exit_when_idle_seconds. Returns the process exit code: 0 after a clean stop, 1
// when options.channel is unusable (the message, naming the flag, on stderr).
int RunWorker(const WorkerOptions& options, const std::atomic<bool>* stop);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_WORKERS_AGENT_H_
