// The server's settings: defaults, a TOML config file (deploy/server.example.toml documents
// every key), then command-line flags, in that order of precedence.
#ifndef ALICEBENCH_SERVER_CONFIG_H_
#define ALICEBENCH_SERVER_CONFIG_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "worker/model/validate.h"

namespace alicebench {

struct ServerConfig {
  // host:port to bind; port 0 picks a free one (printed at start-up). Loopback by default; any
  // other address needs TLS and a token file, or insecure_allow_remote (CheckListenPolicy in
  // server/auth.h, docs/security.md).
  std::string listen = "127.0.0.1:0";
  // [server.tls]: PEM files. cert and key together turn TLS on; client_ca (needs them) makes
  // client certificates required, checked against that CA (mTLS).
  std::string tls_cert;
  std::string tls_key;
  std::string tls_client_ca;
  // [server.auth]: the bearer tokens and their roles, one "ROLES TOKEN" a line (server/auth.h).
  // Empty: every call is open, as on a loopback development server.
  std::string tokens_file;
  // Lets a listen address other than loopback start without TLS or tokens: whoever reaches
  // the port can then do everything (an authenticating proxy in front, a closed network).
  bool insecure_allow_remote = false;
  std::string db = "alicebench.db";
  // Admin.Backup writes only here (a plain file name in the request, no path): a client, even an
  // admin one, must not pick where on the host a file is written. Empty:
  // "backups" next to the database (BackupDir()). Created (mode 0700) by the first backup.
  std::string backup_dir;
  // Trials run on a TBB arena of this many threads. 0: none, the server only leases its tasks
  // to remote workers (docs/scale-out.md). kAutoThreads (the default, when the key is absent):
  // every core but one (at least one), so the gRPC threads stay responsive while the pool is busy.
  static constexpr int kAutoThreads = -1;
  int threads = kAutoThreads;
  int64_t block_size = 16;  // trials per task (algorithm, block of trial indices)
  // A remote worker's lease on a task lasts this long unless its heartbeats renew it; then the
  // task is issued again. Long enough for several missed heartbeats (a worker beats every
  // lease_ms / 4), short enough that a dead worker's tasks are re-run soon (docs/scale-out.md).
  int64_t lease_ms = 10'000;

  // Limits (RESOURCE_EXHAUSTED with the limit in the message).
  // trials x horizon x algorithms of one job: bounds one job's CPU and storage.
  int64_t max_trial_steps_per_job = kMaxTrialSteps;
  // Unfinished (queued or running) jobs; CreateJob beyond it is refused.
  int64_t max_queued_jobs = 64;
  // The largest request message the server reads (gRPC's max receive size; a larger one is
  // RESOURCE_EXHAUSTED before any of it is parsed). 4 MiB, gRPC's own default, holds any spec
  // the presets use; a spec with an explicit disturbance sequence is 8 bytes per step and
  // coordinate (10^6 steps x 3 is 24 MB) and needs this raised, which is why it is a key.
  int64_t max_request_bytes = int64_t{4} << 20;
  // CreateJob's spec_text (a TOML or JSON file's bytes, parsed on the server): parsing costs
  // tens of bytes of memory per byte of text (docs/cli.md, Limits and security), so the server
  // parses at most this much. A larger spec is parsed by the client (alicebench submit does) and
  // sent as `spec`, which max_request_bytes bounds.
  int64_t max_spec_text_bytes = int64_t{1} << 20;

  // WaitJob never blocks longer than this (a client asking for more gets this).
  int64_t max_wait_ms = 60'000;
  // WatchJob sends at most one message per interval (progress changes far more often).
  int64_t watch_interval_ms = 200;
  // WatchJob streams open at once, in all and from one client host (RESOURCE_EXHAUSTED beyond
  // either). An open stream holds no thread (one dispatcher thread drives them all), but it
  // holds its call's state and one pending message (docs/cli.md, Limits, has what that costs):
  // the total bounds that memory, and the per-peer share keeps one client from taking every
  // stream (all loopback clients count as one host).
  int64_t max_watch_streams = 1024;
  int64_t max_watch_streams_per_peer = 256;
  // SIGTERM: health NOT_SERVING at once, then in-flight calls get this long to finish.
  int64_t shutdown_grace_ms = 5'000;

  // Store.
  int read_connections = 4;
  bool sync_results = false;  // synchronous=FULL for result commits too (see docs/storage.md)
  // The results of recently finished jobs stay in memory, as their tasks computed and stored
  // them, up to this many MiB (least recently used dropped first; 0 = off): queries on a job
  // that just ended (alicebench run's table and figure) then skip reading and decoding every
  // blob. A job larger than this is not kept; the jobs running at once share the same budget.
  int64_t results_cache_mb = 256;

  // Regression runs (docs/regress.md, Retention): per suite the newest this many runs and
  // every blessed run keep their full series; Admin.Compact compacts the jobs of older ones.
  // 10 nightly runs are the last week and a half: the runs a regression found by CompareRuns
  // is investigated in (GetTrial, the localised first difference), at about 20 MB of file per
  // paper-suite run, 1.6 MB once compacted (docs/regress.md has the figures).
  int64_t regress_keep_runs = 10;

  // The effective thread count (resolves kAutoThreads; 0 stays 0: lease only).
  int EffectiveThreads() const;
  // backup_dir, or "backups" in the database's directory when it is empty.
  std::string BackupDir() const;
};

// Reads a TOML file over `base` (keys absent from the file keep base's values). Unknown keys,
// wrong types and out-of-range values are InvalidArgument naming the key ("server.threads: ...").
absl::StatusOr<ServerConfig> LoadServerConfig(const std::string& path, ServerConfig base = {});
// The same from text (for tests); `origin` names the source in messages.
absl::StatusOr<ServerConfig> ParseServerConfig(const std::string& text, const std::string& origin,
                                               ServerConfig base = {});
// Range checks shared by the file and the flags.
absl::Status ValidateServerConfig(const ServerConfig& c);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_CONFIG_H_
