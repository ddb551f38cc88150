#include "server/config.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <sstream>
#include <string>
#include <thread>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "toml++/toml.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

// Upper bounds that keep a typo in a config file from asking for something absurd.
constexpr int kMaxThreads = 1024;
// A lease shorter than a few heartbeat round trips on a loaded machine would expire under a
// live worker; one longer than an hour keeps a dead worker's tasks from running for too long.
constexpr int64_t kMinLeaseMs = 400;
constexpr int64_t kMaxLeaseMs = 3'600'000;
constexpr int64_t kMaxBlockSize = 1'000'000;
constexpr int kMaxReadConnections = 64;
// 1 TiB: far beyond any machine this runs on; the bound keeps MiB -> bytes from overflowing.
constexpr int64_t kMaxResultsCacheMb = int64_t{1} << 20;
// regress.keep_runs: a run a day for ~27 years; beyond that the key is surely a mistake.
constexpr int64_t kMaxKeepRuns = 10000;
// Open WatchJob streams: each costs about 100 KiB (hostile_watch_test measures 106 KiB per stream
// for client and server in one process), so a million is already 100 GB; a typo should not
// allow more.
constexpr int64_t kMaxWatchStreams = 1'000'000;
// gRPC's message sizes are ints; 2 GiB - 1 is the most it can take.
constexpr int64_t kMaxRequestBytesLimit = (int64_t{1} << 31) - 1;
// A request must hold at least a small spec and its envelope.
constexpr int64_t kMinRequestBytes = 64 << 10;

using Setter = std::function<absl::Status(const toml::node&, const std::string&, ServerConfig*)>;

Setter IntSetter(int64_t ServerConfig::*field) {
  return [field](const toml::node& n, const std::string& key, ServerConfig* c) {
    const auto* v = n.as_integer();
    if (v == nullptr) return absl::InvalidArgumentError(absl::StrCat(key, ": expected an integer"));
    c->*field = v->get();
    return absl::OkStatus();
  };
}
Setter IntSetter(int ServerConfig::*field) {
  return [field](const toml::node& n, const std::string& key, ServerConfig* c) {
    const auto* v = n.as_integer();
    if (v == nullptr) return absl::InvalidArgumentError(absl::StrCat(key, ": expected an integer"));
    if (v->get() < -kMaxThreads * 1024 || v->get() > kMaxThreads * 1024) {
      return absl::InvalidArgumentError(absl::StrCat(key, ": out of range"));
    }
    c->*field = static_cast<int>(v->get());
    return absl::OkStatus();
  };
}
// server.threads: 0 (lease only) to kMaxThreads; the automatic count is the key's absence.
Setter ThreadsSetter() {
  return [](const toml::node& n, const std::string& key, ServerConfig* c) {
    AB_RETURN_IF_ERROR(IntSetter(&ServerConfig::threads)(n, key, c));
    if (c->threads < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(key, ": ", c->threads, " is outside [0, ", kMaxThreads, "]"));
    }
    return absl::OkStatus();
  };
}
Setter StringSetter(std::string ServerConfig::*field) {
  return [field](const toml::node& n, const std::string& key, ServerConfig* c) {
    const auto* v = n.as_string();
    if (v == nullptr) return absl::InvalidArgumentError(absl::StrCat(key, ": expected a string"));
    c->*field = v->get();
    return absl::OkStatus();
  };
}
Setter BoolSetter(bool ServerConfig::*field) {
  return [field](const toml::node& n, const std::string& key, ServerConfig* c) {
    const auto* v = n.as_boolean();
    if (v == nullptr) return absl::InvalidArgumentError(absl::StrCat(key, ": expected true or false"));
    c->*field = v->get();
    return absl::OkStatus();
  };
}

const std::map<std::string, std::map<std::string, Setter>>& Keys() {
  static const auto* keys = new std::map<std::string, std::map<std::string, Setter>>{
      {"server",
       {{"listen", StringSetter(&ServerConfig::listen)},
        {"db", StringSetter(&ServerConfig::db)},
        {"backup_dir", StringSetter(&ServerConfig::backup_dir)},
        {"threads", ThreadsSetter()},
        {"lease_ms", IntSetter(&ServerConfig::lease_ms)},
        {"block_size", IntSetter(&ServerConfig::block_size)},
        {"shutdown_grace_ms", IntSetter(&ServerConfig::shutdown_grace_ms)},
        {"insecure_allow_remote", BoolSetter(&ServerConfig::insecure_allow_remote)}}},
      {"server.tls",
       {{"cert", StringSetter(&ServerConfig::tls_cert)},
        {"key", StringSetter(&ServerConfig::tls_key)},
        {"client_ca", StringSetter(&ServerConfig::tls_client_ca)}}},
      {"server.auth", {{"tokens_file", StringSetter(&ServerConfig::tokens_file)}}},
      {"limits",
       {{"max_trial_steps_per_job", IntSetter(&ServerConfig::max_trial_steps_per_job)},
        {"max_queued_jobs", IntSetter(&ServerConfig::max_queued_jobs)},
        {"max_request_bytes", IntSetter(&ServerConfig::max_request_bytes)},
        {"max_spec_text_bytes", IntSetter(&ServerConfig::max_spec_text_bytes)},
        {"max_wait_ms", IntSetter(&ServerConfig::max_wait_ms)},
        {"watch_interval_ms", IntSetter(&ServerConfig::watch_interval_ms)},
        {"max_watch_streams", IntSetter(&ServerConfig::max_watch_streams)},
        {"max_watch_streams_per_peer", IntSetter(&ServerConfig::max_watch_streams_per_peer)}}},
      {"store",
       {{"read_connections", IntSetter(&ServerConfig::read_connections)},
        {"sync_results", BoolSetter(&ServerConfig::sync_results)},
        {"results_cache_mb", IntSetter(&ServerConfig::results_cache_mb)}}},
      {"regress", {{"keep_runs", IntSetter(&ServerConfig::regress_keep_runs)}}},
  };
  return *keys;
}

}  // namespace

int ServerConfig::EffectiveThreads() const {
  if (threads >= 0) return threads;
  const int hw = static_cast<int>(std::thread::hardware_concurrency());
  return std::max(1, hw - 1);
}

std::string ServerConfig::BackupDir() const {
  if (!backup_dir.empty()) return backup_dir;
  return (std::filesystem::path(db).parent_path() / "backups").string();
}

absl::Status ValidateServerConfig(const ServerConfig& c) {
  if (c.listen.empty()) return absl::InvalidArgumentError("server.listen: empty");
  if (c.db.empty()) return absl::InvalidArgumentError("server.db: empty");
  // kAutoThreads is the default only: a file or flag gives 0 (lease only) to kMaxThreads.
  if (c.threads < ServerConfig::kAutoThreads || c.threads > kMaxThreads) {
    return absl::InvalidArgumentError(
        absl::StrCat("server.threads: ", c.threads, " is outside [0, ", kMaxThreads, "]"));
  }
  if (c.lease_ms < kMinLeaseMs || c.lease_ms > kMaxLeaseMs) {
    return absl::InvalidArgumentError(absl::StrCat("server.lease_ms: ", c.lease_ms, " is outside [",
                                                   kMinLeaseMs, ", ", kMaxLeaseMs, "]"));
  }
  if (c.block_size < 1 || c.block_size > kMaxBlockSize) {
    return absl::InvalidArgumentError(
        absl::StrCat("server.block_size: ", c.block_size, " is outside [1, ", kMaxBlockSize, "]"));
  }
  if (c.tls_cert.empty() != c.tls_key.empty()) {
    return absl::InvalidArgumentError(
        c.tls_cert.empty() ? "server.tls.cert: empty, but server.tls.key is set (both or neither)"
                           : "server.tls.key: empty, but server.tls.cert is set (both or neither)");
  }
  if (!c.tls_client_ca.empty() && c.tls_cert.empty()) {
    return absl::InvalidArgumentError(
        "server.tls.client_ca: client certificates need TLS: set server.tls.cert and "
        "server.tls.key too");
  }
  if (c.shutdown_grace_ms < 0) {
    return absl::InvalidArgumentError("server.shutdown_grace_ms: negative");
  }
  if (c.max_trial_steps_per_job < 1) {
    return absl::InvalidArgumentError("limits.max_trial_steps_per_job: must be >= 1");
  }
  if (c.max_queued_jobs < 1) return absl::InvalidArgumentError("limits.max_queued_jobs: must be >= 1");
  if (c.max_request_bytes < kMinRequestBytes || c.max_request_bytes > kMaxRequestBytesLimit) {
    return absl::InvalidArgumentError(absl::StrCat("limits.max_request_bytes: ", c.max_request_bytes,
                                                   " is outside [", kMinRequestBytes, ", ",
                                                   kMaxRequestBytesLimit, "]"));
  }
  if (c.max_spec_text_bytes < 1 || c.max_spec_text_bytes > c.max_request_bytes) {
    return absl::InvalidArgumentError(absl::StrCat(
        "limits.max_spec_text_bytes: ", c.max_spec_text_bytes,
        " is outside [1, limits.max_request_bytes = ", c.max_request_bytes, "]"));
  }
  if (c.max_wait_ms < 0) return absl::InvalidArgumentError("limits.max_wait_ms: negative");
  if (c.watch_interval_ms < 0) return absl::InvalidArgumentError("limits.watch_interval_ms: negative");
  if (c.max_watch_streams < 1 || c.max_watch_streams > kMaxWatchStreams) {
    return absl::InvalidArgumentError(absl::StrCat("limits.max_watch_streams: ",
                                                   c.max_watch_streams, " is outside [1, ",
                                                   kMaxWatchStreams, "]"));
  }
  if (c.max_watch_streams_per_peer < 1 || c.max_watch_streams_per_peer > c.max_watch_streams) {
    return absl::InvalidArgumentError(absl::StrCat(
        "limits.max_watch_streams_per_peer: ", c.max_watch_streams_per_peer,
        " is outside [1, limits.max_watch_streams = ", c.max_watch_streams, "]"));
  }
  if (c.read_connections < 1 || c.read_connections > kMaxReadConnections) {
    return absl::InvalidArgumentError(absl::StrCat("store.read_connections: ", c.read_connections,
                                                   " is outside [1, ", kMaxReadConnections, "]"));
  }
  if (c.results_cache_mb < 0 || c.results_cache_mb > kMaxResultsCacheMb) {
    return absl::InvalidArgumentError(absl::StrCat("store.results_cache_mb: ", c.results_cache_mb,
                                                   " is outside [0, ", kMaxResultsCacheMb, "]"));
  }
  if (c.regress_keep_runs < 0 || c.regress_keep_runs > kMaxKeepRuns) {
    return absl::InvalidArgumentError(absl::StrCat("regress.keep_runs: ", c.regress_keep_runs,
                                                   " is outside [0, ", kMaxKeepRuns, "]"));
  }
  return absl::OkStatus();
}

absl::StatusOr<ServerConfig> ParseServerConfig(const std::string& text, const std::string& origin,
                                               ServerConfig base) {
  toml::table doc;
  try {
    doc = toml::parse(text, origin);
  } catch (const toml::parse_error& e) {
    std::ostringstream msg;
    msg << origin << ":" << e.source().begin.line << ":" << e.source().begin.column << ": "
        << e.description();
    return absl::InvalidArgumentError(msg.str());
  }
  ServerConfig c = std::move(base);
  // A section's keys; a key whose value is a table is a subsection ("server.tls").
  std::function<absl::Status(const std::string&, const toml::node&)> read_section =
      [&](const std::string& section, const toml::node& section_node) -> absl::Status {
    auto sit = Keys().find(section);
    if (sit == Keys().end()) {
      return absl::InvalidArgumentError(absl::StrCat(origin, ": ", section, ": unknown section"));
    }
    const toml::table* table = section_node.as_table();
    if (table == nullptr) {
      return absl::InvalidArgumentError(absl::StrCat(origin, ": ", section, ": expected a table"));
    }
    for (const auto& [key_key, node] : *table) {
      const std::string key = absl::StrCat(section, ".", std::string(key_key.str()));
      if (node.is_table() && Keys().count(key) != 0) {
        if (absl::Status s = read_section(key, node); !s.ok()) return s;
        continue;
      }
      auto kit = sit->second.find(std::string(key_key.str()));
      if (kit == sit->second.end()) {
        return absl::InvalidArgumentError(absl::StrCat(origin, ": ", key, ": unknown key"));
      }
      absl::Status s = kit->second(node, key, &c);
      if (!s.ok()) return absl::InvalidArgumentError(absl::StrCat(origin, ": ", s.message()));
    }
    return absl::OkStatus();
  };
  for (const auto& [section_key, section_node] : doc) {
    const std::string section(section_key.str());
    // Subsections are read with their section only.
    if (section.find('.') != std::string::npos) {
      return absl::InvalidArgumentError(absl::StrCat(origin, ": ", section, ": unknown section"));
    }
    if (absl::Status s = read_section(section, section_node); !s.ok()) return s;
  }
  absl::Status s = ValidateServerConfig(c);
  if (!s.ok()) return absl::InvalidArgumentError(absl::StrCat(origin, ": ", s.message()));
  return c;
}

absl::StatusOr<ServerConfig> LoadServerConfig(const std::string& path, ServerConfig base) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open the config file"));
  std::ostringstream text;
  text << in.rdbuf();
  return ParseServerConfig(text.str(), path, std::move(base));
}

}  // namespace alicebench
