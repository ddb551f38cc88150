// alicebench-worker: runs tasks leased from an alicebench server (docs/scale-out.md).
//   alicebench-worker --server HOST:PORT [--threads N] [--exit-when-idle SECONDS]
//                     [--worker-id ID] [--ca FILE] [--token-file FILE] [--client-cert FILE
//                     --client-key FILE]
// The channel flags are the CLI's (client/channel.h): the token comes from a file, never a flag.
// SIGTERM or SIGINT: the running tasks stop between trials, their leases are released, exit 0.
#include <atomic>
#include <csignal>
#include <cstdio>
#include <string>

#include "CLI/CLI.hpp"
#include "server/job_manager.h"
#include "server/workers_agent.h"
#include "worker/solvers/sdp.h"

namespace {

std::atomic<bool> g_stop{false};

void OnSignal(int) { g_stop.store(true); }

}  // namespace

int main(int argc, char** argv) {
  alicebench::LimitBlasToOneThread();  // before any thread starts (worker/solvers/sdp.h)
  CLI::App app{"alicebench-worker: runs the tasks an alicebench server leases to it"};
  alicebench::WorkerOptions o;
  // Not CLI11-required: --version must work without it.
  app.add_option("--server", o.server, "host:port of the alicebench server (required)")
      ->envname("ALICEBENCH_SERVER");
  alicebench::AddChannelFlags(&app, &o.channel);  // --ca, --token-file, --client-cert/-key
  app.add_option("--threads", o.threads, "tasks run at once (a TBB arena of this many threads)")
      ->check(CLI::Range(1, 1024));
  app.add_option("--exit-when-idle", o.exit_when_idle_seconds,
                 "exit after this many seconds without a task (default 0: never)")
      ->check(CLI::NonNegativeNumber);
  app.add_option("--worker-id", o.worker_id, "unique name of this worker (default host:pid)");
  // Testing only: results whose series no longer match their digests.
  app.add_flag("--damage-results-for-testing", o.damage_results_for_testing)->group("");
  bool version = false;
  app.add_flag("--version", version, "print the code version and exit");
  CLI11_PARSE(app, argc, argv);
  if (version) {
    std::printf("%s\n", alicebench::CodeVersion());
    return 0;
  }
  if (o.server.empty()) {
    std::fprintf(stderr, "alicebench-worker: --server HOST:PORT (or ALICEBENCH_SERVER) is required\n");
    return 1;
  }
  std::signal(SIGTERM, OnSignal);
  std::signal(SIGINT, OnSignal);
  return alicebench::RunWorker(o, &g_stop);
}
