#include "server/store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <filesystem>
#include <limits>
#include <memory>
#include <mutex>
#include <optional>
#include <random>
#include <string_view>
#include <utility>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "server/page_token.h"
#include "server/sqlite.h"
#include "server/store_writer.h"
#include "server/trial_codec.h"
#include "worker/common/clock.h"
#include "worker/common/field_error.h"
#include "worker/common/fnv.h"
#include "worker/common/status_macros.h"

namespace alicebench {

using sqlite::Conn;
using sqlite::SqlError;
using sqlite::Stmt;

const char* JobStateName(JobState state) {
  switch (state) {
    case JobState::kQueued:
      return "QUEUED";
    case JobState::kRunning:
      return "RUNNING";
    case JobState::kSucceeded:
      return "SUCCEEDED";
    case JobState::kFailed:
      return "FAILED";
    case JobState::kCancelled:
      return "CANCELLED";
  }
  return nullptr;
}

std::optional<JobState> JobStateFromName(std::string_view name) {
  for (JobState s : {JobState::kQueued, JobState::kRunning, JobState::kSucceeded, JobState::kFailed,
                     JobState::kCancelled}) {
    if (name == JobStateName(s)) return s;
  }
  return std::nullopt;
}

bool IsTerminal(JobState state) {
  return state == JobState::kSucceeded || state == JobState::kFailed ||
         state == JobState::kCancelled;
}

std::string NewRandomId(const char* prefix) {
  static std::mutex mu;
  static std::mt19937_64 gen([] {
    std::random_device rd;
    return (static_cast<uint64_t>(rd()) << 32) ^ rd() ^
           static_cast<uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count());
  }());
  std::lock_guard<std::mutex> lock(mu);
  return absl::StrFormat("%s-%016x", prefix, gen());
}

std::string NewJobId() { return NewRandomId("job"); }

namespace {

// InvalidArgument("<field>: <what>") naming the field in its payload (worker/common/field_error.h).
absl::Status Invalid(const std::string& field, const std::string& what) {
  return FieldError(absl::StatusCode::kInvalidArgument, field, what);
}

// A value outside the enum (a cast) is refused: its name could not be stored.
absl::Status CheckState(JobState state) {
  if (JobStateName(state) == nullptr) {
    return Invalid("state", absl::StrCat("unknown state ", static_cast<int>(state)));
  }
  return absl::OkStatus();
}

// "ABCH" in PRAGMA application_id marks a file as an alicebench store.
constexpr int32_t kApplicationId = 0x41424348;

// Migration i takes the schema from user_version i to i + 1. Append only: a released migration
// is never edited.
constexpr const char* kMigrations[] = {
    // 0 -> 1: jobs, their labels, results, digest conflicts.
    R"sql(
CREATE TABLE jobs (
  seq INTEGER PRIMARY KEY AUTOINCREMENT,  -- creation order: list order and page cursor
  id TEXT NOT NULL UNIQUE,
  request_id TEXT UNIQUE,                 -- NULL when the client gave none
  name TEXT NOT NULL,
  labels TEXT NOT NULL,                   -- comma-joined, in the client's order
  spec BLOB NOT NULL,                     -- canonical ExperimentSpec bytes
  spec_hash INTEGER NOT NULL,             -- uint64 bit pattern
  code_version TEXT NOT NULL,
  state TEXT NOT NULL
    CHECK (state IN ('QUEUED', 'RUNNING', 'SUCCEEDED', 'FAILED', 'CANCELLED')),
  error TEXT NOT NULL,
  create_time_ms INTEGER NOT NULL,
  update_time_ms INTEGER NOT NULL,
  trials_total INTEGER NOT NULL,
  nondeterministic INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX jobs_by_state ON jobs (state, seq);
CREATE TABLE job_labels (
  label TEXT NOT NULL,
  job_seq INTEGER NOT NULL REFERENCES jobs (seq) ON DELETE CASCADE,
  PRIMARY KEY (label, job_seq)
) WITHOUT ROWID;
CREATE INDEX job_labels_by_job ON job_labels (job_seq);
CREATE TABLE results (
  job_seq INTEGER NOT NULL REFERENCES jobs (seq) ON DELETE CASCADE,
  algorithm INTEGER NOT NULL,
  trial INTEGER NOT NULL,
  outcome INTEGER NOT NULL,
  failure_step INTEGER NOT NULL,
  checkpoints INTEGER NOT NULL,
  final_cost REAL,             -- display copies of the last checkpoint; the blob is exact
  final_comparator_cost REAL,
  final_x_norm2 REAL,
  digest INTEGER NOT NULL,     -- uint64 bit pattern
  series BLOB NOT NULL,        -- server/trial_codec.h
  PRIMARY KEY (job_seq, algorithm, trial)
);
CREATE TABLE digest_conflicts (
  job_seq INTEGER NOT NULL REFERENCES jobs (seq) ON DELETE CASCADE,
  algorithm INTEGER NOT NULL,
  trial INTEGER NOT NULL,
  stored_digest INTEGER NOT NULL,
  new_digest INTEGER NOT NULL,
  time_ms INTEGER NOT NULL
);
CREATE INDEX digest_conflicts_by_job ON digest_conflicts (job_seq);
)sql",
    // 1 -> 2: regression suites (their specs and cells), runs (one job per spec, unique per
    // (suite, slot)) and the log of blessings (server/regress_store.h).
    R"sql(
CREATE TABLE suites (
  seq INTEGER PRIMARY KEY AUTOINCREMENT,  -- registration order: list order and page cursor
  name TEXT NOT NULL UNIQUE,
  description TEXT NOT NULL,
  reference_arms TEXT NOT NULL,           -- comma-joined algorithm labels
  digest INTEGER NOT NULL,                -- uint64 bit pattern, over the suite's content
  create_time_ms INTEGER NOT NULL
);
CREATE TABLE suite_specs (
  suite_seq INTEGER NOT NULL REFERENCES suites (seq) ON DELETE CASCADE,
  idx INTEGER NOT NULL,
  name TEXT NOT NULL,
  spec BLOB NOT NULL,                     -- canonical ExperimentSpec bytes
  spec_hash INTEGER NOT NULL,             -- uint64 bit pattern
  PRIMARY KEY (suite_seq, idx),
  UNIQUE (suite_seq, name)
);
CREATE TABLE suite_cells (
  suite_seq INTEGER NOT NULL REFERENCES suites (seq) ON DELETE CASCADE,
  idx INTEGER NOT NULL,
  spec TEXT NOT NULL,
  algorithm TEXT NOT NULL,
  metric TEXT NOT NULL,                   -- MetricName (worker/analysis/curves.h)
  checkpoint INTEGER NOT NULL,
  delta REAL NOT NULL,
  alpha REAL NOT NULL,
  PRIMARY KEY (suite_seq, idx)
);
CREATE TABLE runs (
  seq INTEGER PRIMARY KEY AUTOINCREMENT,  -- creation order: list order and page cursor
  id TEXT NOT NULL UNIQUE,
  suite_seq INTEGER NOT NULL REFERENCES suites (seq),
  slot TEXT NOT NULL,
  code_version TEXT NOT NULL,
  platform TEXT NOT NULL,                 -- "key=value" lines, sorted by key
  platform_digest INTEGER NOT NULL,       -- uint64 bit pattern
  create_time_ms INTEGER NOT NULL,
  UNIQUE (suite_seq, slot)
);
CREATE INDEX runs_by_suite ON runs (suite_seq, seq);
CREATE TABLE run_jobs (
  run_seq INTEGER NOT NULL REFERENCES runs (seq) ON DELETE CASCADE,
  spec_idx INTEGER NOT NULL,
  job_id TEXT NOT NULL,                   -- no foreign key: a job may be deleted
  PRIMARY KEY (run_seq, spec_idx)
);
CREATE TABLE blessings (
  seq INTEGER PRIMARY KEY AUTOINCREMENT,  -- the log's order
  run_seq INTEGER NOT NULL REFERENCES runs (seq),
  reason TEXT NOT NULL,
  who TEXT NOT NULL,
  time_ms INTEGER NOT NULL
);
CREATE INDEX blessings_by_run ON blessings (run_seq);
)sql",
    // 2 -> 3: the engine's time per task (block of trials of one algorithm), for the speed tier
    // of a regression comparison. A block run again (a resumed job) replaces its row.
    R"sql(
CREATE TABLE task_times (
  job_seq INTEGER NOT NULL REFERENCES jobs (seq) ON DELETE CASCADE,
  algorithm INTEGER NOT NULL,
  first_trial INTEGER NOT NULL,
  trials INTEGER NOT NULL,     -- the trials the task ran (fewer than the block's if it stopped)
  cpu_ns INTEGER NOT NULL,     -- CLOCK_THREAD_CPUTIME_ID of the task's thread
  wall_ns INTEGER NOT NULL,    -- steady clock
  PRIMARY KEY (job_seq, algorithm, first_trial)
) WITHOUT ROWID;
)sql",
    // 3 -> 4: retention (docs/regress.md, Retention). A job with a compacted_jobs row is
    // compacted: its results rows keep their columns but their series blobs are empty, and
    // its materialised curves (one per algorithm and metric) and the per-trial values at its
    // suite's cells (one blob per algorithm and checkpoint) are kept instead
    // (server/compacted.h).
    R"sql(
CREATE TABLE compacted_jobs (
  job_seq INTEGER PRIMARY KEY REFERENCES jobs (seq) ON DELETE CASCADE,
  time_ms INTEGER NOT NULL,
  bytes_before INTEGER NOT NULL,  -- Store::JobBytes before and after the compaction
  bytes_after INTEGER NOT NULL
);
CREATE TABLE compacted_curves (
  job_seq INTEGER NOT NULL REFERENCES jobs (seq) ON DELETE CASCADE,
  algorithm INTEGER NOT NULL,
  metric TEXT NOT NULL,                   -- MetricName (worker/analysis/curves.h)
  curve BLOB NOT NULL,
  PRIMARY KEY (job_seq, algorithm, metric)
);
CREATE TABLE compacted_cells (
  job_seq INTEGER NOT NULL REFERENCES jobs (seq) ON DELETE CASCADE,
  algorithm INTEGER NOT NULL,
  step INTEGER NOT NULL,
  trial_values BLOB NOT NULL,
  PRIMARY KEY (job_seq, algorithm, step)
);
)sql",
    // 4 -> 5: the comparator series stored once per trial (and distinct comparator), not in
    // each arm's blob (docs/storage.md, Comparators). A results row whose blob (format 3)
    // refers to one names it in `comparator`; rows written before keep theirs in the blob
    // (NULL). Keyed by the comparator blob's checksum, so arms with different comparators (an
    // algorithm with its own `system`) each find theirs.
    R"sql(
CREATE TABLE comparators (
  job_seq INTEGER NOT NULL REFERENCES jobs (seq) ON DELETE CASCADE,
  trial INTEGER NOT NULL,
  comparator INTEGER NOT NULL,  -- ComparatorKey of the blob (server/trial_codec.h), uint64 bits
  series BLOB NOT NULL,         -- EncodeComparatorSeries
  PRIMARY KEY (job_seq, trial, comparator)
);
ALTER TABLE results ADD COLUMN comparator INTEGER;  -- NULL: the blob holds its comparator
)sql",
};
constexpr int kSchemaVersion = static_cast<int>(std::size(kMigrations));

// Page size of a new file. Result blobs are tens of kB, so they live in overflow pages; 16 kB
// pages quarter the overflow chain length of 4 kB ones, which makes LoadResults faster
// (bench/store_bench.cc: without mmap a 4 kB-page file loaded 1.9x slower). The file is ~2%
// larger than the blobs for 4-32 kB pages, 63% at 64 kB (each blob's last overflow page).
constexpr int kNewFilePageSize = 16384;
// The WAL is truncated back to this size after a checkpoint, so one large batch does not leave a
// large file behind.
constexpr int64_t kJournalSizeLimit = int64_t{64} << 20;
// Each results row `r` with the comparators row `c` its blob refers to (none: c.series NULL).
#define COMPARATOR_JOIN                                                         \
  "LEFT JOIN comparators c ON c.job_seq = r.job_seq AND c.trial = r.trial AND " \
  "c.comparator = r.comparator"
constexpr char kJobColumns[] =
    "id, request_id, name, labels, spec, spec_hash, code_version, state, error, "
    "create_time_ms, update_time_ms, trials_total, nondeterministic";

absl::StatusOr<int> EffectivePageSize(int page_size) {
  if (page_size < 0) {
    return Invalid("page_size", absl::StrCat(page_size, " is negative"));
  }
  if (page_size == 0) return Store::kDefaultPageSize;
  return std::min(page_size, Store::kMaxPageSize);
}

absl::Status ValidateLabel(const std::string& label, size_t index) {
  const std::string field = absl::StrCat("labels[", index, "]");
  if (label.empty()) return Invalid(field, "empty");
  if (label.size() > kMaxStoredLabelBytes) {
    return Invalid(field, absl::StrCat(label.size(), " bytes, at most ", kMaxStoredLabelBytes));
  }
  for (unsigned char c : label) {
    if (c == ',') return Invalid(field, "contains ','");
    if (c < 0x20 || c == 0x7f) return Invalid(field, "contains a control character");
  }
  return absl::OkStatus();
}

// Reads a row selected with kJobColumns (columns 0..12).
absl::StatusOr<JobRecord> ReadJob(const Stmt& s) {
  JobRecord j;
  j.id = s.Text(0);
  j.request_id = s.Text(1);
  j.name = s.Text(2);
  const std::string labels = s.Text(3);
  if (!labels.empty()) j.labels = absl::StrSplit(labels, ',');
  const std::string_view spec = s.Blob(4);
  j.spec_bytes.assign(spec.data(), spec.size());
  j.spec_hash = s.U64(5);
  j.code_version = s.Text(6);
  const std::string state = s.Text(7);
  const std::optional<JobState> parsed = JobStateFromName(state);
  // The column's CHECK constraint allows only the five names.
  if (!parsed) {
    return absl::DataLossError(
        absl::StrCat("store: job ", j.id, ": unknown stored state '", state, "'"));
  }
  j.state = *parsed;
  j.error = s.Text(8);
  j.create_time_ms = s.Int(9);
  j.update_time_ms = s.Int(10);
  j.trials_total = s.Int(11);
  j.nondeterministic = s.Int(12) != 0;
  return j;
}

}  // namespace

class Store::Impl {
 public:
  Impl(std::string path, StoreOptions opts) : path_(std::move(path)), opts_(opts) {}
  ~Impl();

  absl::Status Init();

  // Validates and encodes `results` on the caller's thread, then queues them for the writer.
  void Submit(const std::string& job_id, const std::vector<TrialResult>& results,
              std::function<void(absl::Status)> done, bool deferred, DigestCheck check);

  // A read-only connection of the pool, for the duration of one query.
  class Lease {
   public:
    explicit Lease(Impl* impl) : impl_(impl) {
      std::unique_lock lk(impl_->pool_mu_);
      impl_->pool_cv_.wait(lk, [this] { return !impl_->pool_.empty(); });
      conn_ = impl_->pool_.back();
      impl_->pool_.pop_back();
    }
    ~Lease() {
      {
        std::lock_guard lk(impl_->pool_mu_);
        impl_->pool_.push_back(conn_);
      }
      impl_->pool_cv_.notify_one();
    }
    Conn& conn() { return *conn_; }

   private:
    Impl* impl_;
    Conn* conn_ = nullptr;
  };

  const std::string path_;
  const StoreOptions opts_;
  std::vector<std::unique_ptr<Conn>> readers_;

  std::mutex pool_mu_;
  std::condition_variable pool_cv_;
  std::vector<Conn*> pool_ ABSL_GUARDED_BY(pool_mu_);  // readers_ not leased

  // Every write goes through it (set once Init has succeeded).
  std::unique_ptr<StoreWriter> writer_;

  // Held (try_lock) by Store::Backup: one backup at a time.
  std::mutex backup_mu_;
  // Init created the database file (it did not exist): an empty file is then this call's own.
  bool created_file_ = false;
  // Init ran PRAGMA quick_check (Store::QuickCheckedAtOpen).
  bool quick_checked_ = false;
};

Store::Impl::~Impl() {
  if (writer_ != nullptr) writer_->Stop();  // drains the queue and every callback
  {
    std::lock_guard lk(pool_mu_);
    pool_.clear();
  }
  readers_.clear();
  writer_.reset();  // the last connection: SQLite checkpoints and removes the WAL
}

absl::Status Store::Impl::Init() {
  // SQLite treats an empty file as a new database; a store never is empty once opened (the
  // schema is written at once), so an empty file that this call did not create is a truncated
  // store or the wrong file: refuse it instead of initialising it silently. O_EXCL tells the two
  // apart without a race: only the call that creates the file gets it.
  if (path_ != ":memory:" && path_.rfind("file:", 0) != 0) {
    const int fd = ::open(path_.c_str(), O_RDWR | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
    if (fd >= 0) {
      created_file_ = true;
      ::close(fd);
    } else if (errno == EEXIST) {
      struct stat st;
      if (::stat(path_.c_str(), &st) == 0 && S_ISREG(st.st_mode) && st.st_size == 0) {
        return absl::DataLossError(absl::StrCat(
            "store ", path_, ": the file is empty (0 bytes) but exists; an alicebench store is "
            "never empty, so this is a truncated database or the wrong file. Restore a backup, "
            "or delete the file to start a new store"));
      }
    }  // any other error: SQLite's open below reports it
  }
  // A store closed cleanly leaves no WAL file: its last connection checkpoints the WAL and
  // deletes it. Any process that dies with the file open (kill -9, a crash, a power loss)
  // leaves path-wal behind, even one that only read. So a WAL file before this call's first
  // connection means the last session did not end cleanly (or another process has the file
  // open now), and only then is the O(size) quick_check worth its time at start-up.
  bool unclean = false;
  if (path_ != ":memory:" && path_.rfind("file:", 0) != 0) {
    struct stat wal;
    unclean = ::stat(absl::StrCat(path_, "-wal").c_str(), &wal) == 0;
  }
  AB_ASSIGN_OR_RETURN(
      std::unique_ptr<Conn> writer_conn,
      Conn::Open(path_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, opts_.busy_timeout_ms));
  Conn& w = *writer_conn;
  // The first read of the file: a non-database fails here (SQLITE_NOTADB -> DataLoss).
  absl::StatusOr<int64_t> version = w.QueryInt("PRAGMA user_version");
  if (!version.ok()) {
    return absl::Status(version.status().code(),
                        absl::StrCat("store ", path_, ": cannot read the schema version: ",
                                     version.status().message()));
  }
  if (*version > kSchemaVersion) {
    return absl::FailedPreconditionError(absl::StrCat(
        "store ", path_, ": schema version ", *version, " is newer than this binary's (",
        kSchemaVersion, "); upgrade alicebench or restore an older backup"));
  }
  AB_ASSIGN_OR_RETURN(const int64_t app_id, w.QueryInt("PRAGMA application_id"));
  AB_ASSIGN_OR_RETURN(const int64_t tables, w.QueryInt("SELECT count(*) FROM sqlite_schema"));
  if (*version > 0 && app_id != kApplicationId) {
    return absl::FailedPreconditionError(
        absl::StrCat("store ", path_, ": not an alicebench store (application_id ", app_id, ")"));
  }
  if (*version == 0 && tables > 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "store ", path_, ": not an alicebench store (has tables but no schema version)"));
  }
  if (*version > 0 && (unclean || opts_.quick_check == StoreOptions::QuickCheck::kAlways)) {
    quick_checked_ = true;
    absl::StatusOr<std::vector<std::string>> check = w.QueryColumn("PRAGMA quick_check");
    if (!check.ok()) {
      return absl::DataLossError(absl::StrCat("store ", path_, ": quick_check failed: ",
                                              check.status().message()));
    }
    if (check->size() != 1 || (*check)[0] != "ok") {
      return absl::DataLossError(absl::StrCat("store ", path_, ": quick_check: ",
                                              absl::StrJoin(*check, "; ")));
    }
  } else {
    AB_ASSIGN_OR_RETURN(const int64_t pages, w.QueryInt("PRAGMA page_count"));
    if (pages == 0) {
      AB_RETURN_IF_ERROR(w.Exec(absl::StrCat("PRAGMA page_size = ", kNewFilePageSize)));
      // Before the first table: a free-page map, so that the pages a compaction frees can be
      // given back to the file system (Store::ReclaimFreePages; docs/regress.md, Retention).
      AB_RETURN_IF_ERROR(w.Exec("PRAGMA auto_vacuum = INCREMENTAL"));
    }
  }
  AB_ASSIGN_OR_RETURN(std::vector<std::string> mode, w.QueryColumn("PRAGMA journal_mode = WAL"));
  if (mode.empty() || mode[0] != "wal") {
    return absl::FailedPreconditionError(absl::StrCat(
        "store ", path_, ": cannot switch to WAL (journal_mode is ",
        mode.empty() ? "?" : mode[0], "); is it on a network file system?"));
  }
  AB_RETURN_IF_ERROR(w.Exec("PRAGMA synchronous = NORMAL"));
  AB_RETURN_IF_ERROR(w.Exec("PRAGMA foreign_keys = ON"));
  // Statement journals (one per SAVEPOINT'd operation) and sorts stay in memory instead of
  // spilling to a temp file in /var/tmp (strace of alicebench run showed etilqs_* files).
  AB_RETURN_IF_ERROR(w.Exec("PRAGMA temp_store = MEMORY"));
  AB_RETURN_IF_ERROR(w.Exec(absl::StrCat("PRAGMA journal_size_limit = ", kJournalSizeLimit)));

  for (int64_t v = *version; v < kSchemaVersion; ++v) {
    AB_RETURN_IF_ERROR(w.Exec("BEGIN IMMEDIATE"));
    absl::Status s = w.Exec(kMigrations[v]);
    if (s.ok()) s = w.Exec(absl::StrCat("PRAGMA user_version = ", v + 1));
    if (s.ok() && v == 0) s = w.Exec(absl::StrCat("PRAGMA application_id = ", kApplicationId));
    if (s.ok()) s = w.Exec("COMMIT");
    if (!s.ok()) {
      (void)w.Exec("ROLLBACK");
      return absl::Status(s.code(), absl::StrCat("store ", path_, ": migration to version ",
                                                 v + 1, " failed: ", s.message()));
    }
  }

  if (opts_.max_page_count > 0) {
    AB_RETURN_IF_ERROR(w.Exec(absl::StrCat("PRAGMA max_page_count = ", opts_.max_page_count)));
  }

  const int readers = std::max(1, opts_.read_connections);
  for (int i = 0; i < readers; ++i) {
    AB_ASSIGN_OR_RETURN(std::unique_ptr<Conn> r,
                        Conn::Open(path_, SQLITE_OPEN_READONLY, opts_.busy_timeout_ms));
    if (opts_.mmap_size > 0) {
      AB_RETURN_IF_ERROR(r->Exec(absl::StrCat("PRAGMA mmap_size = ", opts_.mmap_size)));
    }
    {
      std::lock_guard lk(pool_mu_);
      pool_.push_back(r.get());
    }
    readers_.push_back(std::move(r));
  }
  AB_ASSIGN_OR_RETURN(std::unique_ptr<Conn> checkpoint_conn,
                      Conn::Open(path_, SQLITE_OPEN_READWRITE, opts_.busy_timeout_ms));
  AB_RETURN_IF_ERROR(checkpoint_conn->Exec("PRAGMA synchronous = NORMAL"));
  AB_RETURN_IF_ERROR(
      checkpoint_conn->Exec(absl::StrCat("PRAGMA journal_size_limit = ", kJournalSizeLimit)));
  writer_ = std::make_unique<StoreWriter>(path_, opts_, std::move(writer_conn),
                                          std::move(checkpoint_conn));
  return absl::OkStatus();
}

// ---------------------------------------------------------------------------------------------

Store::Store(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Store::~Store() = default;

int Store::SchemaVersion() { return kSchemaVersion; }

bool Store::QuickCheckedAtOpen() const { return impl_->quick_checked_; }

absl::StatusOr<std::unique_ptr<Store>> Store::Open(const std::string& path, StoreOptions opts) {
  auto impl = std::make_unique<Impl>(path, opts);
  absl::Status s = impl->Init();
  if (!s.ok()) {
    // A file this call created and left empty would be refused by the next Open: remove it.
    const bool created = impl->created_file_;
    impl.reset();
    struct stat st;
    if (created && ::stat(path.c_str(), &st) == 0 && st.st_size == 0) ::unlink(path.c_str());
    return s;
  }
  return std::unique_ptr<Store>(new Store(std::move(impl)));
}

absl::StatusOr<JobRecord> Store::CreateJob(const JobRecord& job) {
  for (size_t i = 0; i < job.labels.size(); ++i) {
    AB_RETURN_IF_ERROR(ValidateLabel(job.labels[i], i));
  }
  AB_RETURN_IF_ERROR(CheckState(job.state));
  if (job.trials_total < 0) {
    return Invalid("trials_total", absl::StrCat(job.trials_total, " is negative"));
  }
  if (job.id.size() > kMaxJobIdBytes) return Invalid("id", "too long");
  JobRecord row = job;
  if (row.id.empty()) row.id = NewJobId();
  const int64_t now = NowMs();
  if (row.create_time_ms == 0) row.create_time_ms = now;
  if (row.update_time_ms == 0) row.update_time_ms = row.create_time_ms;
  row.nondeterministic = false;

  JobRecord out;
  absl::Status s = impl_->writer_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kByRequest[] =
        "SELECT id, request_id, name, labels, spec, spec_hash, code_version, state, error, "
        "create_time_ms, update_time_ms, trials_total, nondeterministic "
        "FROM jobs WHERE request_id = ?1";
    static_assert(std::string_view(kByRequest).find(kJobColumns) != std::string_view::npos);
    static constexpr char kInsert[] =
        "INSERT INTO jobs (id, request_id, name, labels, spec, spec_hash, code_version, state, "
        "error, create_time_ms, update_time_ms, trials_total) "
        "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)";
    static constexpr char kLabel[] = "INSERT OR IGNORE INTO job_labels (label, job_seq) VALUES (?1, ?2)";
    static constexpr char kIdTaken[] = "SELECT 1 FROM jobs WHERE id = ?1";
    if (!row.request_id.empty()) {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kByRequest));
      st.Bind(1, row.request_id);
      AB_ASSIGN_OR_RETURN(const bool found, st.Step());
      if (found) {
        AB_ASSIGN_OR_RETURN(JobRecord existing, ReadJob(st));
        if (existing.spec_hash != row.spec_hash) {
          return Invalid("request_id", "reused with a different spec");
        }
        out = std::move(existing);
        return absl::OkStatus();
      }
    }
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kIdTaken));
      st.Bind(1, row.id);
      AB_ASSIGN_OR_RETURN(const bool taken, st.Step());
      if (taken) return absl::AlreadyExistsError(absl::StrCat("id: job ", row.id, " exists"));
    }
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kInsert));
      st.Bind(1, row.id);
      if (row.request_id.empty()) {
        st.BindNull(2);
      } else {
        st.Bind(2, row.request_id);
      }
      st.Bind(3, row.name).Bind(4, absl::StrJoin(row.labels, ",")).BindBlob(5, row.spec_bytes);
      st.BindU64(6, row.spec_hash).Bind(7, row.code_version).Bind(8, JobStateName(row.state));
      st.Bind(9, row.error).Bind(10, row.create_time_ms).Bind(11, row.update_time_ms);
      st.Bind(12, row.trials_total);
      AB_RETURN_IF_ERROR(st.Run());
    }
    const int64_t seq = sqlite3_last_insert_rowid(c.db());
    for (const std::string& label : row.labels) {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kLabel));
      st.Bind(1, label).Bind(2, seq);
      AB_RETURN_IF_ERROR(st.Run());
    }
    out = row;
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return out;
}

absl::StatusOr<JobRecord> Store::GetJob(const std::string& id) {
  static constexpr char kSql[] =
      "SELECT id, request_id, name, labels, spec, spec_hash, code_version, state, error, "
      "create_time_ms, update_time_ms, trials_total, nondeterministic FROM jobs WHERE id = ?1";
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, id);
  AB_ASSIGN_OR_RETURN(const bool row, st.Step());
  if (!row) return absl::NotFoundError(absl::StrCat("job ", id, ": not found"));
  return ReadJob(st);
}

absl::StatusOr<JobPage> Store::ListJobs(std::optional<JobState> state, const std::string& label,
                                        int page_size, const std::string& page_token) {
  JobQuery q;
  q.state = state;
  q.label = label;
  q.page_size = page_size;
  q.page_token = page_token;
  return ListJobs(q);
}

absl::StatusOr<JobPage> Store::ListJobs(const JobQuery& q) {
  if (q.state) AB_RETURN_IF_ERROR(CheckState(*q.state));
  if (q.label_key.find_first_of("=,") != std::string::npos) {
    return Invalid("label_key", "contains '=' or ','");
  }
  // The filter as the token fingerprints it: "" for any state, as before the enum.
  const std::string state = q.state ? JobStateName(*q.state) : "";
  AB_ASSIGN_OR_RETURN(const int size, EffectivePageSize(q.page_size));
  uint64_t filter = FnvBytes(q.label, FnvBytes(absl::StrCat("jobs\x1f", state, "\x1f")));
  // Only a has-key filter changes the fingerprint, so tokens of the other filters stay valid.
  if (!q.label_key.empty()) filter = FnvBytes(absl::StrCat("\x1fhas\x1f", q.label_key), filter);
  std::vector<int64_t> cursor = {std::numeric_limits<int64_t>::max()};
  if (!q.page_token.empty()) {
    AB_RETURN_IF_ERROR(DecodePageToken(q.page_token, 'J', filter, &cursor));
  }
  // Labels are stored "key=value", so the labels of one key are the range ["key=", "key>")
  // ('>' follows '='): a prefix scan of job_labels' primary key.
  static constexpr char kSql[] =
      "SELECT id, request_id, name, labels, spec, spec_hash, code_version, state, error, "
      "create_time_ms, update_time_ms, trials_total, nondeterministic, seq FROM jobs "
      "WHERE seq < ?1 AND (?2 = '' OR state = ?2) "
      "AND (?3 = '' OR seq IN (SELECT job_seq FROM job_labels WHERE label = ?3)) "
      "AND (?5 = '' OR seq IN (SELECT job_seq FROM job_labels WHERE label >= ?5 AND label < ?6)) "
      "ORDER BY seq DESC LIMIT ?4";
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  const std::string key_lo = q.label_key.empty() ? "" : absl::StrCat(q.label_key, "=");
  const std::string key_hi = q.label_key.empty() ? "" : absl::StrCat(q.label_key, ">");
  st.Bind(1, cursor[0]).Bind(2, state).Bind(3, q.label).Bind(4, int64_t{size} + 1);
  st.Bind(5, key_lo).Bind(6, key_hi);
  JobPage page;
  int64_t last_seq = 0;
  int64_t bytes = 0;
  for (;;) {
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    // One more row exists: there is a next page.
    if (static_cast<int>(page.jobs.size()) == size || (q.max_bytes > 0 && bytes >= q.max_bytes)) {
      page.next_page_token = page.tokens_after.back();
      break;
    }
    AB_ASSIGN_OR_RETURN(JobRecord job, ReadJob(st));
    page.jobs.push_back(std::move(job));
    const JobRecord& j = page.jobs.back();
    bytes += static_cast<int64_t>(j.name.size() + j.request_id.size() + j.error.size() +
                                  (q.count_spec_bytes ? j.spec_bytes.size() : 0));
    for (const std::string& l : j.labels) bytes += static_cast<int64_t>(l.size());
    last_seq = st.Int(13);
    page.tokens_after.push_back(EncodePageToken('J', filter, {last_seq}));
  }
  return page;
}

absl::Status Store::DeleteJob(const std::string& id) {
  return impl_->writer_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kState[] = "SELECT seq, state FROM jobs WHERE id = ?1";
    // ON DELETE CASCADE (foreign_keys=ON) removes its labels, results, conflicts and times.
    static constexpr char kDelete[] = "DELETE FROM jobs WHERE seq = ?1";
    int64_t seq = 0;
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kState));
      st.Bind(1, id);
      AB_ASSIGN_OR_RETURN(const bool row, st.Step());
      if (!row) return absl::NotFoundError(absl::StrCat("job ", id, ": not found"));
      const std::string state = st.Text(1);
      const std::optional<JobState> parsed = JobStateFromName(state);
      if (!parsed || !IsTerminal(*parsed)) {
        return absl::FailedPreconditionError(absl::StrCat(
            "job ", id, ": is ", state, "; cancel it and let it end before deleting it"));
      }
      seq = st.Int(0);
    }
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kDelete));
    st.Bind(1, seq);
    AB_RETURN_IF_ERROR(st.Run());
    impl_->writer_->ForgetJob(id);
    return absl::OkStatus();
  });
}

absl::Status Store::RunWrite(std::function<absl::Status(Conn&)> fn, Durability durability) {
  return impl_->writer_->RunWrite(std::move(fn), durability == Durability::kPowerLoss);
}

absl::Status Store::RunRead(const std::function<absl::Status(Conn&)>& fn) {
  Impl::Lease lease(impl_.get());
  return fn(lease.conn());
}

absl::Status Store::SetMaxPageCountForTesting(int64_t extra_pages) {
  // SQLite's largest page count (SQLITE_MAX_PAGE_COUNT of 3.40) stands for "no limit".
  constexpr int64_t kSqliteMaxPageCount = 1073741823;
  return impl_->writer_->RunWrite([extra_pages](Conn& c) -> absl::Status {
    AB_ASSIGN_OR_RETURN(const int64_t pages, c.QueryInt("PRAGMA page_count"));
    return c.Exec(absl::StrCat("PRAGMA max_page_count = ",
                               extra_pages < 0 ? kSqliteMaxPageCount : pages + extra_pages));
  });
}

absl::Status Store::SetJobState(const std::string& id, JobState state, const std::string& error,
                                Durability durability) {
  AB_RETURN_IF_ERROR(CheckState(state));
  return impl_->writer_->RunWrite(
      [&](Conn& c) -> absl::Status {
        static constexpr char kSql[] =
            "UPDATE jobs SET state = ?2, error = ?3, update_time_ms = ?4 WHERE id = ?1";
        AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
        st.Bind(1, id).Bind(2, JobStateName(state)).Bind(3, error).Bind(4, NowMs());
        AB_RETURN_IF_ERROR(st.Run());
        if (sqlite3_changes(c.db()) == 0) {
          return absl::NotFoundError(absl::StrCat("job ", id, ": not found"));
        }
        return absl::OkStatus();
      },
      durability == Durability::kPowerLoss);
}

absl::Status Store::SetTrialsTotal(const std::string& id, int64_t trials_total) {
  if (trials_total < 0) {
    return Invalid("trials_total", absl::StrCat(trials_total, " is negative"));
  }
  return impl_->writer_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kSql[] =
        "UPDATE jobs SET trials_total = ?2, update_time_ms = ?3 WHERE id = ?1";
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
    st.Bind(1, id).Bind(2, trials_total).Bind(3, NowMs());
    AB_RETURN_IF_ERROR(st.Run());
    if (sqlite3_changes(c.db()) == 0) {
      return absl::NotFoundError(absl::StrCat("job ", id, ": not found"));
    }
    return absl::OkStatus();
  });
}

absl::StatusOr<std::vector<JobRecord>> Store::ListUnfinishedJobs() {
  static constexpr char kSql[] =
      "SELECT id, request_id, name, labels, spec, spec_hash, code_version, state, error, "
      "create_time_ms, update_time_ms, trials_total, nondeterministic FROM jobs "
      "WHERE state IN ('QUEUED', 'RUNNING') ORDER BY seq ASC";
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  std::vector<JobRecord> jobs;
  for (;;) {
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    AB_ASSIGN_OR_RETURN(JobRecord job, ReadJob(st));
    jobs.push_back(std::move(job));
  }
  return jobs;
}

// ---- Results

void Store::Impl::Submit(const std::string& job_id, const std::vector<TrialResult>& results,
                         std::function<void(absl::Status)> done, bool deferred, DigestCheck check) {
  const bool verify = opts_.verify_digests && check == DigestCheck::kVerify;
  WriteOp op;
  op.job_id = job_id;
  op.done = std::move(done);
  op.deferred = deferred;
  op.results.reserve(results.size());
  for (size_t i = 0; i < results.size(); ++i) {
    const TrialResult& r = results[i];
    const std::string field = absl::StrCat("results[", i, "]");
    absl::Status bad;
    std::string blob = writer_->TakeBuffer(StoreWriter::Buffer::kTrialBlob);
    std::string comparator = writer_->TakeBuffer(StoreWriter::Buffer::kComparatorBlob);
    absl::Status encoded;
    if (r.algorithm < 0) {
      bad = Invalid(absl::StrCat(field, ".algorithm"), absl::StrCat(r.algorithm, " is negative"));
    } else if (r.trial < 0) {
      bad = Invalid(absl::StrCat(field, ".trial"), absl::StrCat(r.trial, " is negative"));
    } else if (verify && ComputeDigest(r) != r.digest) {
      bad = Invalid(absl::StrCat(field, ".digest"),
                    absl::StrCat("does not match the series (algorithm ", r.algorithm, ", trial ",
                                 r.trial, ")"));
    } else if (encoded = EncodeTrialSeriesInto(r, &blob, &comparator); !encoded.ok()) {
      // The codec names the series ("cum_cost"); the result's index goes in front.
      const std::optional<FieldErrorInfo> f = GetFieldError(encoded);
      bad = f ? Invalid(absl::StrCat(field, ".", f->path), f->description) : encoded;
    }
    if (!bad.ok()) {  // the whole call is rejected: nothing of it is stored
      writer_->Complete(std::move(op.done), std::move(bad), op.deferred);
      return;
    }
    EncodedResult e;
    e.algorithm = r.algorithm;
    e.trial = r.trial;
    e.outcome = static_cast<int>(r.outcome);
    e.failure_step = r.failure_step;
    e.checkpoints = static_cast<int64_t>(r.cum_cost.size());
    const double nan = std::numeric_limits<double>::quiet_NaN();
    e.final_cost = r.cum_cost.empty() ? nan : r.cum_cost.back();
    e.final_comparator_cost = r.cum_comparator_cost.empty() ? nan : r.cum_comparator_cost.back();
    e.final_x_norm2 = r.x_norm2.empty() ? nan : r.x_norm2.back();
    e.digest = r.digest;
    e.blob = std::move(blob);
    e.comparator_key = ComparatorKey(comparator);
    e.comparator = std::move(comparator);
    op.bytes += static_cast<int64_t>(e.blob.size() + e.comparator.size());
    op.results.push_back(std::move(e));
  }
  if (op.results.empty()) {  // nothing to store, but the job must exist
    Lease lease(this);
    absl::StatusOr<int64_t> seq = JobSeq(lease.conn(), job_id);
    writer_->Complete(std::move(op.done), seq.ok() ? absl::OkStatus() : seq.status(), op.deferred);
    return;
  }
  writer_->Enqueue(std::move(op));
}

void Store::PutResultsAsync(const std::string& job_id, const std::vector<TrialResult>& results,
                            std::function<void(absl::Status)> done, DigestCheck check) {
  impl_->Submit(job_id, results, std::move(done), /*deferred=*/true, check);
}

std::future<absl::Status> Store::PutResults(const std::string& job_id,
                                            std::vector<TrialResult> results) {
  auto p = std::make_shared<std::promise<absl::Status>>();
  std::future<absl::Status> f = p->get_future();
  impl_->Submit(
      job_id, std::move(results), [p](absl::Status s) { p->set_value(std::move(s)); },
      /*deferred=*/false, DigestCheck::kVerify);
  return f;
}

absl::Status Store::Flush() {
  std::promise<absl::Status> p;
  std::future<absl::Status> f = p.get_future();
  WriteOp op;  // a barrier: completes after everything queued before it, callbacks included
  op.done = [&p](absl::Status s) { p.set_value(std::move(s)); };
  op.deferred = true;
  impl_->writer_->Enqueue(std::move(op));
  return f.get();
}

// ---- Task times

void Store::PutTaskTimeAsync(const std::string& job_id, const TaskTime& time,
                             std::function<void(absl::Status)> done) {
  absl::Status bad;
  if (time.algorithm < 0) {
    bad = Invalid("time.algorithm", absl::StrCat(time.algorithm, " is negative"));
  } else if (time.first_trial < 0) {
    bad = Invalid("time.first_trial", absl::StrCat(time.first_trial, " is negative"));
  } else if (time.trials <= 0) {
    bad = Invalid("time.trials", absl::StrCat(time.trials, " is not positive"));
  } else if (time.cpu_ns < 0) {
    bad = Invalid("time.cpu_ns", absl::StrCat(time.cpu_ns, " is negative"));
  } else if (time.wall_ns < 0) {
    bad = Invalid("time.wall_ns", absl::StrCat(time.wall_ns, " is negative"));
  }
  if (!bad.ok()) {
    impl_->writer_->Complete(std::move(done), std::move(bad), /*deferred=*/true);
    return;
  }
  WriteOp op;
  op.fn = [job_id, time](Conn& c) -> absl::Status {
    static constexpr char kSql[] =
        "INSERT OR REPLACE INTO task_times (job_seq, algorithm, first_trial, trials, cpu_ns, "
        "wall_ns) VALUES (?1, ?2, ?3, ?4, ?5, ?6)";
    AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(c, job_id));
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
    st.Bind(1, seq).Bind(2, int64_t{time.algorithm}).Bind(3, time.first_trial);
    st.Bind(4, time.trials).Bind(5, time.cpu_ns).Bind(6, time.wall_ns);
    return st.Run();
  };
  // A measurement, durable as results are (synchronous=NORMAL): an fsync per task would cost
  // more than the rows are worth, and a time lost to a power loss only leaves its block out of
  // a speed comparison.
  op.fn_full_sync = false;
  op.done = std::move(done);
  op.deferred = true;
  impl_->writer_->Enqueue(std::move(op));
}

absl::StatusOr<std::vector<TaskTime>> Store::LoadTaskTimes(const std::string& job_id,
                                                           int algorithm) {
  if (algorithm < 0) {
    return Invalid("algorithm", absl::StrCat(algorithm, " is negative"));
  }
  static constexpr char kSql[] =
      "SELECT first_trial, trials, cpu_ns, wall_ns FROM task_times "
      "WHERE job_seq = ?1 AND algorithm = ?2 ORDER BY first_trial";
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(lease.conn(), job_id));
  AB_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq).Bind(2, int64_t{algorithm});
  std::vector<TaskTime> out;
  for (;;) {
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    TaskTime t;
    t.algorithm = algorithm;
    t.first_trial = st.Int(0);
    t.trials = st.Int(1);
    t.cpu_ns = st.Int(2);
    t.wall_ns = st.Int(3);
    out.push_back(t);
  }
  return out;
}

namespace {

// Rows (algorithm, trial, series, the series of its comparators row or NULL): decoded into
// *out. A blob that does not decode (its comparator included) fails the whole load with
// DataLoss naming the trial, or, with `damaged`, is listed there and skipped.
absl::Status LoadInto(Stmt& st, std::vector<TrialResult>* out, const std::string& job_id,
                      uint32_t fields = kAllTrialFields,
                      std::vector<DamagedTrial>* damaged = nullptr) {
  for (;;) {
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) return absl::OkStatus();
    TrialResult r;
    r.algorithm = static_cast<int>(st.Int(0));
    r.trial = st.Int(1);
    absl::Status s = DecodeTrialSeries(st.Blob(2), &r, fields, st.Blob(3));
    if (!s.ok() && damaged != nullptr) {
      damaged->push_back({job_id, r.algorithm, r.trial, std::string(s.message())});
      continue;
    }
    if (!s.ok()) {
      return absl::DataLossError(absl::StrCat("store: job ", job_id, " algorithm ", r.algorithm,
                                              " trial ", r.trial, ": ", s.message(),
                                              " (admin repair recomputes it)"));
    }
    out->push_back(std::move(r));
  }
}

// Empty when the stored row is sound; otherwise what is wrong with it. The blob is checked as
// a decode checks it (length, checksum, then structure; a decode that fills nothing allocates
// nothing), with the comparator blob it refers to (`comparator_blob`, the series of the
// comparators row that the row's `comparator` column names), and the row's own columns against
// the blob's header: ListTrials shows those columns, so a damaged digest or outcome there is
// damage too.
std::string RowProblem(std::string_view blob, int64_t outcome, int64_t failure_step,
                       int64_t checkpoints, uint64_t digest, uint64_t comparator_column,
                       std::string_view comparator_blob) {
  TrialResult header;
  if (absl::Status s = DecodeTrialSeries(blob, &header, /*fields=*/0, comparator_blob); !s.ok()) {
    return std::string(s.message());
  }
  absl::StatusOr<std::optional<uint64_t>> key = PeekTrialComparator(blob);
  const uint64_t blob_key = key.ok() && key->has_value() ? **key : 0;
  if (blob_key != comparator_column) {
    return absl::StrFormat("row comparator %016x differs from the blob's %016x", comparator_column,
                           blob_key);
  }
  absl::StatusOr<int64_t> n = PeekTrialCheckpoints(blob);
  if (header.digest != digest) {
    return absl::StrFormat("row digest %016x differs from the blob's %016x", digest,
                           header.digest);
  }
  if (static_cast<int64_t>(header.outcome) != outcome) {
    return absl::StrCat("row outcome ", outcome, " differs from the blob's ",
                        static_cast<int>(header.outcome));
  }
  if (header.failure_step != failure_step) {
    return absl::StrCat("row failure_step ", failure_step, " differs from the blob's ",
                        header.failure_step);
  }
  if (!n.ok() || *n != checkpoints) {
    return absl::StrCat("row checkpoints ", checkpoints, " differs from the blob's ",
                        n.ok() ? *n : -1);
  }
  return "";
}

absl::StatusOr<bool> IsCompacted(Conn& c, int64_t seq) {
  AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare("SELECT 1 FROM compacted_jobs WHERE job_seq = ?1"));
  st.Bind(1, seq);
  return st.Step();
}

// FailedPrecondition when the job is compacted: `what` needs the series it no longer has.
absl::Status RefuseCompacted(Conn& c, int64_t seq, const std::string& job_id, const char* what) {
  AB_ASSIGN_OR_RETURN(const bool compacted, IsCompacted(c, seq));
  if (!compacted) return absl::OkStatus();
  return absl::FailedPreconditionError(
      absl::StrCat("job ", job_id,
                   " is compacted (retention, docs/regress.md): its per-trial series are gone, "
                   "so ",
                   what, " cannot be read; its curves, trial summaries and cell values remain"));
}

}  // namespace

absl::StatusOr<std::vector<TrialResult>> Store::LoadResults(const std::string& job_id) {
  return LoadResults(job_id, -1, kAllTrialFields);
}

absl::StatusOr<std::vector<TrialResult>> Store::LoadResults(const std::string& job_id,
                                                            int algorithm) {
  if (algorithm < 0) {
    return Invalid("algorithm", absl::StrCat(algorithm, " is negative"));
  }
  return LoadResults(job_id, algorithm, kAllTrialFields);
}

absl::StatusOr<std::vector<TrialResult>> Store::LoadResults(const std::string& job_id,
                                                            int algorithm, uint32_t fields) {
  return LoadResults(job_id, algorithm, fields, nullptr);
}

absl::StatusOr<std::vector<TrialResult>> Store::LoadResults(const std::string& job_id,
                                                            int algorithm, uint32_t fields,
                                                            std::vector<DamagedTrial>* damaged) {
  static constexpr char kAll[] =
      "SELECT r.algorithm, r.trial, r.series, c.series FROM results r " COMPARATOR_JOIN
      " WHERE r.job_seq = ?1 ORDER BY r.algorithm, r.trial";
  static constexpr char kOne[] =
      "SELECT r.algorithm, r.trial, r.series, c.series FROM results r " COMPARATOR_JOIN
      " WHERE r.job_seq = ?1 AND r.algorithm = ?2 ORDER BY r.trial";
  static constexpr char kCount[] =
      "SELECT count(*) FROM results WHERE job_seq = ?1 AND (?2 < 0 OR algorithm = ?2)";
  Impl::Lease lease(impl_.get());
  Conn& c = lease.conn();
  // One read transaction: the count and the rows see the same snapshot.
  AB_RETURN_IF_ERROR(c.Exec("BEGIN"));
  absl::Cleanup end = [&c] { (void)c.Exec("COMMIT"); };
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(c, job_id));
  AB_RETURN_IF_ERROR(RefuseCompacted(c, seq, job_id, "its trials' series"));
  std::vector<TrialResult> out;
  {
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kCount));
    st.Bind(1, seq).Bind(2, int64_t{algorithm < 0 ? -1 : algorithm});
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (row) out.reserve(static_cast<size_t>(st.Int(0)));
  }
  AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(algorithm < 0 ? kAll : kOne));
  st.Bind(1, seq);
  if (algorithm >= 0) st.Bind(2, int64_t{algorithm});
  AB_RETURN_IF_ERROR(LoadInto(st, &out, job_id, fields, damaged));
  return out;
}

absl::StatusOr<std::map<int, int64_t>> Store::CountResults(const std::string& job_id) {
  static constexpr char kSql[] =
      "SELECT algorithm, count(*) FROM results WHERE job_seq = ?1 GROUP BY algorithm";
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(lease.conn(), job_id));
  AB_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq);
  std::map<int, int64_t> counts;
  for (;;) {
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    counts[static_cast<int>(st.Int(0))] = st.Int(1);
  }
  return counts;
}

absl::StatusOr<std::vector<int64_t>> Store::DoneTrials(const std::string& job_id, int algorithm) {
  static constexpr char kSql[] =
      "SELECT trial FROM results WHERE job_seq = ?1 AND algorithm = ?2 ORDER BY trial";
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(lease.conn(), job_id));
  AB_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq).Bind(2, int64_t{algorithm});
  std::vector<int64_t> trials;
  for (;;) {
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    trials.push_back(st.Int(0));
  }
  return trials;
}

absl::StatusOr<TrialPage> Store::ListTrials(const std::string& job_id, int algorithm,
                                            int page_size, const std::string& page_token) {
  AB_ASSIGN_OR_RETURN(const int size, EffectivePageSize(page_size));
  const int64_t alg = algorithm < 0 ? -1 : algorithm;
  const uint64_t filter = FnvBytes(absl::StrCat("trials\x1f", job_id, "\x1f", alg));
  std::vector<int64_t> cursor = {-1, -1};  // (algorithm, trial) of the last row returned
  if (!page_token.empty()) {
    AB_RETURN_IF_ERROR(DecodePageToken(page_token, 'T', filter, &cursor));
  }
  static constexpr char kSql[] =
      "SELECT r.algorithm, r.trial, r.outcome, r.failure_step, r.checkpoints, r.final_cost, "
      "r.final_comparator_cost, r.final_x_norm2, r.digest, r.series, "
      "ifnull(r.comparator, 0), c.series FROM results r " COMPARATOR_JOIN
      " WHERE r.job_seq = ?1 AND (?2 < 0 OR r.algorithm = ?2) "
      "AND (r.algorithm, r.trial) > (?3, ?4) ORDER BY r.algorithm, r.trial LIMIT ?5";
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(lease.conn(), job_id));
  // A compacted job's rows have no blob to verify them against (Retention above).
  AB_ASSIGN_OR_RETURN(const bool compacted, IsCompacted(lease.conn(), seq));
  AB_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq).Bind(2, alg).Bind(3, cursor[0]).Bind(4, cursor[1]).Bind(5, int64_t{size} + 1);
  TrialPage page;
  // Blob bytes this page has verified; past the budget the page ends short (AIP-158 allows it)
  // and its token continues the list.
  const int64_t budget = std::max<int64_t>(1, impl_->opts_.list_trials_verify_bytes);
  int64_t verified_bytes = 0;
  for (;;) {
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    if (static_cast<int>(page.trials.size()) == size || verified_bytes >= budget) {
      const TrialSummary& last = page.trials.back();
      page.next_page_token = EncodePageToken('T', filter, {last.algorithm, last.trial});
      break;
    }
    TrialSummary t;
    t.algorithm = static_cast<int>(st.Int(0));
    t.trial = st.Int(1);
    t.outcome = static_cast<Outcome>(st.Int(2));
    t.failure_step = st.Int(3);
    t.checkpoints = st.Int(4);
    t.final_cost = st.Real(5);
    t.final_comparator_cost = st.Real(6);
    t.final_x_norm2 = st.Real(7);
    t.digest = st.U64(8);
    const std::string_view blob = st.Blob(9);
    const std::string_view comparator = st.Blob(11);
    verified_bytes += static_cast<int64_t>(blob.size() + comparator.size());
    if (!compacted) {
      t.problem = RowProblem(blob, st.Int(2), t.failure_step, t.checkpoints, t.digest, st.U64(10),
                             comparator);
    }
    page.trials.push_back(std::move(t));
  }
  return page;
}

absl::StatusOr<TrialResult> Store::GetTrial(const std::string& job_id, int algorithm,
                                            int64_t trial) {
  static constexpr char kSql[] =
      "SELECT r.algorithm, r.trial, r.series, c.series FROM results r " COMPARATOR_JOIN
      " WHERE r.job_seq = ?1 AND r.algorithm = ?2 AND r.trial = ?3";
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(lease.conn(), job_id));
  AB_RETURN_IF_ERROR(RefuseCompacted(lease.conn(), seq, job_id, "a trial's series"));
  AB_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq).Bind(2, int64_t{algorithm}).Bind(3, trial);
  std::vector<TrialResult> out;
  AB_RETURN_IF_ERROR(LoadInto(st, &out, job_id));
  if (out.empty()) {
    return absl::NotFoundError(absl::StrCat("job ", job_id, " algorithm ", algorithm, " trial ",
                                            trial, ": not found"));
  }
  return std::move(out[0]);
}

absl::StatusOr<std::vector<Store::DigestConflict>> Store::ListDigestConflicts(
    const std::string& job_id) {
  static constexpr char kSql[] =
      "SELECT algorithm, trial, stored_digest, new_digest, time_ms FROM digest_conflicts "
      "WHERE job_seq = ?1 ORDER BY rowid";
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(lease.conn(), job_id));
  AB_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq);
  std::vector<DigestConflict> out;
  for (;;) {
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    DigestConflict d;
    d.algorithm = static_cast<int>(st.Int(0));
    d.trial = st.Int(1);
    d.stored_digest = st.U64(2);
    d.new_digest = st.U64(3);
    d.time_ms = st.Int(4);
    out.push_back(d);
  }
  return out;
}

// ---- Maintenance

namespace {

// fsync a file or directory by path (the backup must be on disk before it is renamed in).
absl::Status SyncPath(const std::string& path, bool directory) {
  const int fd = ::open(path.c_str(), directory ? (O_RDONLY | O_DIRECTORY) : O_RDONLY);
  if (fd < 0) return absl::UnavailableError(absl::StrCat("store: open ", path, " for fsync"));
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) return absl::UnavailableError(absl::StrCat("store: fsync ", path));
  return absl::OkStatus();
}

}  // namespace

absl::Status Store::Backup(const std::string& dest_path) {
  namespace fs = std::filesystem;
  if (dest_path.empty()) return Invalid("dest_path", "empty");
  std::error_code ec;
  if (fs::exists(dest_path, ec) && fs::equivalent(dest_path, impl_->path_, ec)) {
    return Invalid("dest_path", "is the live database");
  }
  // One at a time: concurrent backups would each copy the whole file for nothing, and a second
  // one is better refused with a clear answer than queued behind a long copy.
  std::unique_lock<std::mutex> one_backup(impl_->backup_mu_, std::try_to_lock);
  if (!one_backup.owns_lock()) {
    return absl::AbortedError("backup: a backup is running; retry when it has finished");
  }
  if (fs::exists(dest_path, ec)) {
    return absl::AlreadyExistsError(
        absl::StrCat("destination: ", dest_path, " exists; a backup never overwrites"));
  }
  // The temporary file is created exclusively with a unique name, so no other file (another
  // backup's, or one planted there) is ever opened, truncated or removed: only this call's own
  // temporary file is, on failure.
  std::string tmp = dest_path + ".tmp-XXXXXX";
  const int fd = ::mkstemp(tmp.data());
  if (fd < 0) {
    return absl::UnavailableError(
        absl::StrCat("store: backup: cannot create a file next to ", dest_path, ": ",
                     std::strerror(errno)));
  }
  ::close(fd);
  absl::Cleanup remove_tmp = [&tmp] { ::unlink(tmp.c_str()); };
  absl::Status s;
  {
    AB_ASSIGN_OR_RETURN(std::unique_ptr<Conn> dest,
                        Conn::Open(tmp, SQLITE_OPEN_READWRITE, impl_->opts_.busy_timeout_ms));
    // The copy's journal stays in memory: no "-journal" file next to it to create or remove (a
    // crash mid-copy leaves only the temporary file, which is never linked into place).
    AB_RETURN_IF_ERROR(dest->Exec("PRAGMA journal_mode = MEMORY"));
    Impl::Lease lease(impl_.get());
    sqlite3_backup* b = sqlite3_backup_init(dest->db(), "main", lease.conn().db(), "main");
    if (b == nullptr) {
      return SqlError(dest->db(), sqlite3_errcode(dest->db()), "backup init");
    }
    // One step copies every page inside one read transaction of the source: a consistent
    // snapshot, and WAL writers keep going meanwhile.
    const int rc = sqlite3_backup_step(b, -1);
    sqlite3_backup_finish(b);
    if (rc != SQLITE_DONE) {
      s = SqlError(dest->db(), rc, absl::StrCat("backup to ", tmp));
    }
  }
  if (s.ok()) s = SyncPath(tmp, false);
  // link() never replaces an existing file (rename() would): a destination created meanwhile
  // is AlreadyExists, not overwritten.
  if (s.ok() && ::link(tmp.c_str(), dest_path.c_str()) != 0) {
    s = errno == EEXIST
            ? absl::AlreadyExistsError(
                  absl::StrCat("destination: ", dest_path, " exists; a backup never overwrites"))
            : absl::UnavailableError(absl::StrCat("store: backup: link ", tmp, " -> ", dest_path,
                                                  ": ", std::strerror(errno)));
  }
  std::move(remove_tmp).Invoke();  // linked or failed: the temporary name goes either way
  if (s.ok()) {
    const fs::path parent = fs::absolute(fs::path(dest_path)).parent_path();
    s = SyncPath(parent.string(), true);
  }
  return s;
}

absl::StatusOr<std::string> Store::IntegrityCheck() {
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(std::vector<std::string> rows,
                      lease.conn().QueryColumn("PRAGMA integrity_check"));
  return absl::StrJoin(rows, "\n");
}

absl::StatusOr<ResultsCheck> Store::VerifyResults(
    const std::string& job_id, const std::function<void(const ResultsCheck&)>& progress) {
  // Keyed on the primary key (job_seq, algorithm, trial), so each chunk starts where the last
  // one ended without an OFFSET scan, and rows stored meanwhile are neither missed before the
  // cursor nor read twice.
  static constexpr char kAll[] =
      "SELECT r.job_seq, j.id, r.algorithm, r.trial, r.outcome, r.failure_step, r.checkpoints, "
      "r.digest, r.series, ifnull(r.comparator, 0), c.series FROM results r "
      "JOIN jobs j ON j.seq = r.job_seq " COMPARATOR_JOIN
      " WHERE (r.job_seq, r.algorithm, r.trial) > (?1, ?2, ?3) "
      "AND r.job_seq NOT IN (SELECT job_seq FROM compacted_jobs) "
      "ORDER BY r.job_seq, r.algorithm, r.trial LIMIT ?4";
  static constexpr char kOne[] =
      "SELECT r.job_seq, j.id, r.algorithm, r.trial, r.outcome, r.failure_step, r.checkpoints, "
      "r.digest, r.series, ifnull(r.comparator, 0), c.series FROM results r "
      "JOIN jobs j ON j.seq = r.job_seq " COMPARATOR_JOIN
      " WHERE r.job_seq = ?1 AND (r.algorithm, r.trial) > (?2, ?3) "
      "AND r.job_seq NOT IN (SELECT job_seq FROM compacted_jobs) "
      "ORDER BY r.algorithm, r.trial LIMIT ?4";
  int64_t seq = -1;
  if (!job_id.empty()) {
    Impl::Lease lease(impl_.get());
    AB_ASSIGN_OR_RETURN(seq, JobSeq(lease.conn(), job_id));
  }
  ResultsCheck out;
  int64_t cursor_seq = seq, cursor_alg = -1, cursor_trial = -1;
  for (;;) {
    int64_t rows = 0;
    {
      // One chunk: one statement, so one short read transaction, on a leased connection that
      // goes back to the pool before the next chunk (queries are not starved meanwhile).
      Impl::Lease lease(impl_.get());
      AB_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(seq < 0 ? kAll : kOne));
      if (seq < 0) {
        st.Bind(1, cursor_seq).Bind(2, cursor_alg).Bind(3, cursor_trial);
      } else {
        st.Bind(1, seq).Bind(2, cursor_alg).Bind(3, cursor_trial);
      }
      st.Bind(4, int64_t{kVerifyChunkRows});
      for (;;) {
        absl::StatusOr<bool> row = st.Step();
        if (!row.ok()) {
          return absl::Status(row.status().code(),
                              absl::StrCat("store: reading the results after job seq ",
                                           cursor_seq, " algorithm ", cursor_alg, " trial ",
                                           cursor_trial, ": ", row.status().message()));
        }
        if (!*row) break;
        ++rows;
        cursor_seq = st.Int(0);
        cursor_alg = st.Int(2);
        cursor_trial = st.Int(3);
        const std::string_view blob = st.Blob(8);
        const std::string_view comparator = st.Blob(10);
        ++out.blobs;
        out.bytes += static_cast<int64_t>(blob.size() + comparator.size());
        std::string problem =
            RowProblem(blob, st.Int(4), st.Int(5), st.Int(6), st.U64(7), st.U64(9), comparator);
        if (problem.empty()) continue;
        ++out.damaged_total;
        if (static_cast<int64_t>(out.damaged.size()) < kMaxReportedDamage) {
          out.damaged.push_back({st.Text(1), static_cast<int>(cursor_alg), cursor_trial,
                                 std::move(problem)});
        }
      }
    }
    if (progress) progress(out);
    if (rows < kVerifyChunkRows) return out;
  }
}

absl::StatusOr<std::string> Store::Check() {
  AB_ASSIGN_OR_RETURN(const std::string integrity, IntegrityCheck());
  AB_ASSIGN_OR_RETURN(const ResultsCheck results, VerifyResults());
  if (integrity == "ok" && results.damaged_total == 0) return std::string("ok");
  std::vector<std::string> lines;
  if (integrity != "ok") lines.push_back(integrity);
  for (const DamagedTrial& d : results.damaged) {
    lines.push_back(absl::StrCat("job ", d.job_id, " algorithm ", d.algorithm, " trial ", d.trial,
                                 ": ", d.problem));
  }
  if (results.damaged_total > static_cast<int64_t>(results.damaged.size())) {
    lines.push_back(absl::StrCat(results.damaged_total - results.damaged.size(),
                                 " more damaged trials not listed"));
  }
  return absl::StrJoin(lines, "\n");
}

absl::StatusOr<int64_t> Store::ReopenForRepair(
    const std::string& job_id, const std::vector<std::pair<int, int64_t>>& trials) {
  int64_t deleted = 0;
  absl::Status s = impl_->writer_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kDelete[] =
        "DELETE FROM results WHERE job_seq = ?1 AND algorithm = ?2 AND trial = ?3";
    // A comparator no row of its trial refers to any more (all its arms were damaged, which is
    // what a damaged comparator makes them) goes too: the recomputed arms store it afresh.
    static constexpr char kOrphans[] =
        "DELETE FROM comparators WHERE job_seq = ?1 AND trial = ?2 AND comparator NOT IN "
        "(SELECT comparator FROM results WHERE job_seq = ?1 AND trial = ?2 "
        "AND comparator IS NOT NULL)";
    static constexpr char kState[] =
        "UPDATE jobs SET state = 'RUNNING', error = '', update_time_ms = ?2 WHERE seq = ?1";
    deleted = 0;
    AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(c, job_id));
    // Recomputing a compacted job's trials would leave it half whole: refused.
    AB_RETURN_IF_ERROR(RefuseCompacted(c, seq, job_id, "its damaged trials"));
    for (const auto& [algorithm, trial] : trials) {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kDelete));
      st.Bind(1, seq).Bind(2, int64_t{algorithm}).Bind(3, trial);
      AB_RETURN_IF_ERROR(st.Run());
      deleted += sqlite3_changes(c.db());
      AB_ASSIGN_OR_RETURN(Stmt orphans, c.Prepare(kOrphans));
      orphans.Bind(1, seq).Bind(2, trial);
      AB_RETURN_IF_ERROR(orphans.Run());
    }
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kState));
    st.Bind(1, seq).Bind(2, NowMs());
    return st.Run();
  });
  if (!s.ok()) return s;
  return deleted;
}

// ---- Retention

namespace {

// Store::JobBytes of the job `seq` on connection `c`.
absl::StatusOr<int64_t> BytesOf(Conn& c, int64_t seq) {
  // length() of a blob column reads the row's header, not the blob's overflow pages.
  static constexpr char kSql[] =
      "SELECT (SELECT coalesce(sum(length(series)), 0) + count(*) * ?2 FROM results "
      "WHERE job_seq = ?1) + "
      "(SELECT coalesce(sum(length(series)), 0) FROM comparators WHERE job_seq = ?1) + "
      "(SELECT coalesce(sum(length(curve)), 0) FROM compacted_curves WHERE job_seq = ?1) + "
      "(SELECT coalesce(sum(length(trial_values)), 0) FROM compacted_cells WHERE job_seq = ?1)";
  AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
  st.Bind(1, seq).Bind(2, Store::kResultRowBytes);
  AB_ASSIGN_OR_RETURN(const bool row, st.Step());
  return row ? st.Int(0) : 0;
}

absl::StatusOr<std::optional<Store::CompactionInfo>> CompactionOf(Conn& c, int64_t seq) {
  AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare("SELECT time_ms, bytes_before, bytes_after FROM "
                                         "compacted_jobs WHERE job_seq = ?1"));
  st.Bind(1, seq);
  AB_ASSIGN_OR_RETURN(const bool row, st.Step());
  if (!row) return std::nullopt;
  return Store::CompactionInfo{st.Int(0), st.Int(1), st.Int(2)};
}

// The one blob of `sql` (bound to seq, algorithm, key), or NotFound saying `what`.
absl::StatusOr<std::string> OneBlob(Conn& c, const char* sql, int64_t seq, int algorithm,
                                    const std::function<void(Stmt&)>& bind_key,
                                    const std::string& what) {
  AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(sql));
  st.Bind(1, seq).Bind(2, int64_t{algorithm});
  bind_key(st);
  AB_ASSIGN_OR_RETURN(const bool row, st.Step());
  if (!row) return absl::NotFoundError(what);
  const std::string_view blob = st.Blob(0);
  return std::string(blob);
}

}  // namespace

absl::StatusOr<int64_t> Store::JobBytes(const std::string& job_id) {
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(lease.conn(), job_id));
  return BytesOf(lease.conn(), seq);
}

absl::StatusOr<std::optional<Store::CompactionInfo>> Store::GetCompaction(
    const std::string& job_id) {
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(lease.conn(), job_id));
  return CompactionOf(lease.conn(), seq);
}

absl::StatusOr<Store::CompactionInfo> Store::CompactJob(const std::string& job_id,
                                                        const JobCompaction& compaction,
                                                        bool* compacted) {
  CompactionInfo info;
  bool did = false;
  absl::Status s = impl_->writer_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kState[] = "SELECT state FROM jobs WHERE seq = ?1";
    static constexpr char kCurve[] =
        "INSERT INTO compacted_curves (job_seq, algorithm, metric, curve) VALUES (?1, ?2, ?3, ?4)";
    static constexpr char kCell[] =
        "INSERT INTO compacted_cells (job_seq, algorithm, step, trial_values) "
        "VALUES (?1, ?2, ?3, ?4)";
    // The rows are deleted and inserted again with an empty series rather than updated in
    // place: an update leaves each row in its old, now nearly empty, b-tree page (the file of a
    // paper-suite run shrank by 7 of the 17 MB its rows lost that way), while new rows are
    // packed densely at the table's end and the emptied pages become free
    // (bench/retention_bench.cc).
    static constexpr char kRows[] =
        "SELECT algorithm, trial, outcome, failure_step, checkpoints, final_cost, "
        "final_comparator_cost, final_x_norm2, digest FROM results WHERE job_seq = ?1 "
        "ORDER BY algorithm, trial";
    static constexpr char kDelete[] = "DELETE FROM results WHERE job_seq = ?1";
    static constexpr char kDeleteComparators[] = "DELETE FROM comparators WHERE job_seq = ?1";
    static constexpr char kInsert[] =
        "INSERT INTO results (job_seq, algorithm, trial, outcome, failure_step, checkpoints, "
        "final_cost, final_comparator_cost, final_x_norm2, digest, series) "
        "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, X'')";
    static constexpr char kMark[] =
        "INSERT INTO compacted_jobs (job_seq, time_ms, bytes_before, bytes_after) "
        "VALUES (?1, ?2, ?3, ?4)";
    did = false;
    AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(c, job_id));
    AB_ASSIGN_OR_RETURN(const std::optional<CompactionInfo> done, CompactionOf(c, seq));
    if (done) {
      info = *done;
      return absl::OkStatus();
    }
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kState));
      st.Bind(1, seq);
      AB_ASSIGN_OR_RETURN(const bool row, st.Step());
      const std::string state = row ? st.Text(0) : "";
      if (state != JobStateName(JobState::kSucceeded)) {
        return absl::FailedPreconditionError(
            absl::StrCat("job ", job_id, " is ", state, "; only a SUCCEEDED job is compacted"));
      }
    }
    AB_ASSIGN_OR_RETURN(info.bytes_before, BytesOf(c, seq));
    for (const JobCompaction::Curve& curve : compaction.curves) {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kCurve));
      st.Bind(1, seq).Bind(2, int64_t{curve.algorithm}).Bind(3, curve.metric);
      st.BindBlob(4, curve.blob);
      AB_RETURN_IF_ERROR(st.Run());
    }
    for (const JobCompaction::Cell& cell : compaction.cells) {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kCell));
      st.Bind(1, seq).Bind(2, int64_t{cell.algorithm}).Bind(3, cell.step).BindBlob(4, cell.blob);
      AB_RETURN_IF_ERROR(st.Run());
    }
    std::vector<TrialSummary> rows;
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kRows));
      st.Bind(1, seq);
      for (;;) {
        AB_ASSIGN_OR_RETURN(const bool row, st.Step());
        if (!row) break;
        TrialSummary& t = rows.emplace_back();
        t.algorithm = static_cast<int>(st.Int(0));
        t.trial = st.Int(1);
        t.outcome = static_cast<Outcome>(st.Int(2));
        t.failure_step = st.Int(3);
        t.checkpoints = st.Int(4);
        t.final_cost = st.Real(5);
        t.final_comparator_cost = st.Real(6);
        t.final_x_norm2 = st.Real(7);
        t.digest = st.U64(8);
      }
    }
    for (const char* sql : {kDelete, kDeleteComparators}) {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(sql));
      st.Bind(1, seq);
      AB_RETURN_IF_ERROR(st.Run());
    }
    for (const TrialSummary& t : rows) {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kInsert));
      st.Bind(1, seq).Bind(2, int64_t{t.algorithm}).Bind(3, t.trial);
      st.Bind(4, int64_t{static_cast<int>(t.outcome)}).Bind(5, t.failure_step);
      st.Bind(6, t.checkpoints).Bind(7, t.final_cost).Bind(8, t.final_comparator_cost);
      st.Bind(9, t.final_x_norm2).BindU64(10, t.digest);
      AB_RETURN_IF_ERROR(st.Run());
    }
    AB_ASSIGN_OR_RETURN(info.bytes_after, BytesOf(c, seq));
    info.time_ms = NowMs();
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kMark));
    st.Bind(1, seq).Bind(2, info.time_ms).Bind(3, info.bytes_before).Bind(4, info.bytes_after);
    AB_RETURN_IF_ERROR(st.Run());
    did = true;
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  if (compacted != nullptr) *compacted = did;
  return info;
}

absl::StatusOr<std::string> Store::CompactedCurve(const std::string& job_id, int algorithm,
                                                  const std::string& metric) {
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(lease.conn(), job_id));
  return OneBlob(
      lease.conn(),
      "SELECT curve FROM compacted_curves WHERE job_seq = ?1 AND algorithm = ?2 AND metric = ?3",
      seq, algorithm, [&](Stmt& st) { st.Bind(3, metric); },
      absl::StrCat("job ", job_id, " algorithm ", algorithm, ": no compacted curve of ", metric));
}

absl::StatusOr<std::string> Store::CompactedCell(const std::string& job_id, int algorithm,
                                                 int64_t step) {
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(lease.conn(), job_id));
  return OneBlob(
      lease.conn(),
      "SELECT trial_values FROM compacted_cells WHERE job_seq = ?1 AND algorithm = ?2 "
      "AND step = ?3",
      seq, algorithm, [&](Stmt& st) { st.Bind(3, step); },
      absl::StrCat("job ", job_id, " algorithm ", algorithm, ": no compacted values at step ",
                   step));
}

absl::StatusOr<std::vector<TrialSummary>> Store::ResultRows(const std::string& job_id,
                                                            int algorithm) {
  static constexpr char kSql[] =
      "SELECT trial, outcome, failure_step, checkpoints, final_cost, final_comparator_cost, "
      "final_x_norm2, digest FROM results WHERE job_seq = ?1 AND algorithm = ?2 ORDER BY trial";
  Impl::Lease lease(impl_.get());
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(lease.conn(), job_id));
  AB_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq).Bind(2, int64_t{algorithm});
  std::vector<TrialSummary> out;
  for (;;) {
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) return out;
    TrialSummary& t = out.emplace_back();
    t.algorithm = algorithm;
    t.trial = st.Int(0);
    t.outcome = static_cast<Outcome>(st.Int(1));
    t.failure_step = st.Int(2);
    t.checkpoints = st.Int(3);
    t.final_cost = st.Real(4);
    t.final_comparator_cost = st.Real(5);
    t.final_x_norm2 = st.Real(6);
    t.digest = st.U64(7);
  }
}

absl::StatusOr<int64_t> Store::ReclaimFreePages() {
  int64_t freed = 0;
  absl::Status s = impl_->writer_->RunWrite([&](Conn& c) -> absl::Status {
    AB_ASSIGN_OR_RETURN(const int64_t mode, c.QueryInt("PRAGMA auto_vacuum"));
    constexpr int64_t kIncremental = 2;  // PRAGMA auto_vacuum's value for INCREMENTAL
    if (mode != kIncremental) return absl::OkStatus();
    AB_ASSIGN_OR_RETURN(const int64_t before, c.QueryInt("PRAGMA page_count"));
    AB_RETURN_IF_ERROR(c.Exec("PRAGMA incremental_vacuum"));
    AB_ASSIGN_OR_RETURN(const int64_t after, c.QueryInt("PRAGMA page_count"));
    AB_ASSIGN_OR_RETURN(const int64_t page_size, c.QueryInt("PRAGMA page_size"));
    freed = (before - after) * page_size;
    return absl::OkStatus();
  });
  if (!s.ok()) return s;
  return freed;
}

absl::StatusOr<Store::FileBytes> Store::DatabaseBytes() {
  Impl::Lease lease(impl_.get());
  Conn& c = lease.conn();
  AB_ASSIGN_OR_RETURN(const int64_t pages, c.QueryInt("PRAGMA page_count"));
  AB_ASSIGN_OR_RETURN(const int64_t free_pages, c.QueryInt("PRAGMA freelist_count"));
  AB_ASSIGN_OR_RETURN(const int64_t page_size, c.QueryInt("PRAGMA page_size"));
  return FileBytes{pages * page_size, free_pages * page_size};
}

}  // namespace alicebench
