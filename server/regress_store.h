// The regression tables of the store (schema version 2, server/store.cc; docs/storage.md):
// suites with their specs' canonical bytes and their cells, runs (unique per (suite, slot))
// with the job of each spec, and the log of blessings. Every write goes through the store's
// one writer (Store::RunWrite) and is committed with synchronous=FULL before it returns, as job
// rows are: a run that StartRun returned survives kill -9 and a power loss.
//
// Thread-safe (the store is). Internal types only; server/regress_api.h maps the v1 API.
#ifndef ALICEBENCH_SERVER_REGRESS_STORE_H_
#define ALICEBENCH_SERVER_REGRESS_STORE_H_

#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/store.h"
#include "worker/analysis/curves.h"

namespace alicebench {

struct SuiteSpecRecord {
  std::string name;
  std::string spec_bytes;  // canonical ExperimentSpec bytes (worker/model/spec_io.h)
  uint64_t spec_hash = 0;
};

struct CellRecord {
  std::string spec;  // a SuiteSpecRecord::name
  std::string algorithm;
  Metric metric = Metric::kRegretPath;
  int64_t checkpoint = 0;  // a stored step (the API edge resolves "the horizon")
  double delta = 0.0;
  double alpha = 0.0;
};

struct SuiteRecord {
  std::string name;
  std::string description;
  std::vector<SuiteSpecRecord> specs;
  std::vector<CellRecord> cells;
  std::vector<std::string> reference_arms;
  uint64_t digest = 0;         // SuiteDigest of the above
  int64_t create_time_ms = 0;  // CreateSuite sets it to now when 0
};

// A new run id, "run-<16 hex>" (random).
std::string NewRunId();

// FNV-1a 64 over every field of the suite but its digest and time, each length-prefixed: what
// tells a repeated CreateSuite from a different suite under the same name.
uint64_t SuiteDigest(const SuiteRecord& suite);

struct RunRecord {
  std::string id;  // CreateRun assigns "run-<16 hex>" when empty
  std::string suite;
  std::string slot;
  std::string code_version;
  std::map<std::string, std::string> platform;
  uint64_t platform_digest = 0;
  int64_t create_time_ms = 0;  // CreateRun sets it to now when 0
  // The job of each suite spec, by spec index; "" for a spec whose job is not recorded yet (a
  // StartRun interrupted between the run row and its jobs: the next StartRun of the slot adds
  // them).
  std::vector<std::string> job_ids;
};

struct BlessingRecord {
  std::string run_id;
  std::string reason;
  std::string who;
  int64_t time_ms = 0;  // Bless sets it to now when 0
};

struct SuitePage {
  std::vector<SuiteRecord> suites;  // without specs' bytes (names and hashes only)
  std::string next_page_token;
};

struct RunPage {
  std::vector<RunRecord> runs;
  std::string next_page_token;
};

class RegressStore {
 public:
  explicit RegressStore(Store* store) : store_(store) {}  // `store` must outlive this

  // Stores the suite (its digest computed here). The same name with the same digest returns
  // the stored suite and sets *created false; another digest is AlreadyExists naming `name`.
  absl::StatusOr<SuiteRecord> CreateSuite(const SuiteRecord& suite, bool* created = nullptr);
  absl::StatusOr<SuiteRecord> GetSuite(const std::string& name);  // NotFound naming the suite
  // In registration order. Paging as Store::ListJobs (token kind 'S').
  absl::StatusOr<SuitePage> ListSuites(int page_size, const std::string& page_token);

  // Inserts the run unless its suite already has a run of `run.slot`: either way the stored
  // run (*created says which). The writer serialises the check and the insert, so two racing
  // calls get the same run. NotFound for an unknown suite.
  absl::StatusOr<RunRecord> CreateRun(const RunRecord& run, bool* created = nullptr);
  // Records the job of spec `spec_index` unless one is recorded; returns the recorded job id.
  absl::StatusOr<std::string> SetRunJob(const std::string& run_id, int spec_index,
                                        const std::string& job_id);
  absl::StatusOr<RunRecord> GetRun(const std::string& id);  // NotFound naming the run
  // Newest first, of `suite` (empty: every suite); the token is bound to `suite` (kind 'R').
  absl::StatusOr<RunPage> ListRuns(const std::string& suite, int page_size,
                                   const std::string& page_token);
  // The newest `max_runs` runs of `suite`, oldest first.
  absl::StatusOr<std::vector<RunRecord>> RecentRuns(const std::string& suite, int max_runs);
  // The ids of `suite`'s runs built from `code_version` (RunRecord.code_version), in the order
  // a pinned code-version baseline prefers them: the blessed ones first, the latest blessing
  // first, then the others, newest first. NotFound for an unknown suite.
  absl::StatusOr<std::vector<std::string>> CodeVersionRuns(const std::string& suite,
                                                           const std::string& code_version);

  // Appends a blessing of an existing run (NotFound otherwise) and returns it as stored.
  absl::StatusOr<BlessingRecord> Bless(const BlessingRecord& blessing);
  absl::StatusOr<std::vector<BlessingRecord>> Blessings(const std::string& run_id);
  // The run of the suite's latest blessing, or "" when none was blessed.
  absl::StatusOr<std::string> LatestBlessedRun(const std::string& suite);

 private:
  Store* store_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_REGRESS_STORE_H_
