#include "server/store.h"

#include <fcntl.h>
#include <sqlite3.h>
#include <sys/stat.h>
#include <unistd.h>

#include <bit>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <condition_variable>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <limits>
#include <mutex>
#include <random>
#include <string_view>
#include <thread>
#include <unordered_map>
#include <utility>

#include "absl/cleanup/cleanup.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "server/trial_codec.h"

namespace alicebench {

bool IsValidJobState(const std::string& state) {
  return state == kJobQueued || state == kJobRunning || state == kJobSucceeded ||
         state == kJobFailed || state == kJobCancelled;
}

bool IsTerminalJobState(const std::string& state) {
  return state == kJobSucceeded || state == kJobFailed || state == kJobCancelled;
}

namespace {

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
// Checkpoints run on their own thread and connection (StoreOptions::checkpoint_frames), not in
// the writer's commits: a checkpoint ends in two fsyncs (WAL, then database), 20-30 ms each on
// the build machine's disk, which in a commit stalled the writer and so the whole job
// (store_bench: a 1000-trial write took 194 ms with them in the writer, 97 ms without).
//
// A PASSIVE checkpoint never waits for the writer, so under a steady stream of commits the WAL
// may never be fully copied back, and then it never restarts from its beginning. Past
// checkpoint_frames_limit the writer pauses after its commit until a pass that started after
// the pause has finished; with no commit in between, that pass copies every frame and the next
// commit restarts the WAL. The pause is bounded: a reader holding an old snapshot can keep a
// pass from copying everything, and results must keep flowing; the writer then carries on and
// tries again after its next commit.
constexpr auto kCheckpointPauseLimit = std::chrono::seconds(2);

constexpr char kJobColumns[] =
    "id, request_id, name, labels, spec, spec_hash, code_version, state, error, "
    "create_time_ms, update_time_ms, trials_total, nondeterministic";

int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

absl::Status SqlError(sqlite3* db, int rc, const std::string& context) {
  const std::string msg = absl::StrCat("store: ", context, ": ",
                                       db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc),
                                       " (", sqlite3_errstr(rc), ")");
  switch (rc & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_CANTOPEN:
    case SQLITE_IOERR:
      return absl::UnavailableError(msg);
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return absl::DataLossError(msg);
    case SQLITE_FULL:
      return absl::ResourceExhaustedError(msg);
    case SQLITE_READONLY:
    case SQLITE_PERM:
      return absl::FailedPreconditionError(msg);
    default:
      return absl::InternalError(msg);
  }
}

// A cached prepared statement in use; resets it (and drops its bindings) when it goes away.
class Stmt {
 public:
  explicit Stmt(sqlite3_stmt* s) : s_(s) {}
  Stmt(Stmt&& o) noexcept : s_(std::exchange(o.s_, nullptr)) {}
  Stmt& operator=(Stmt&&) = delete;
  ~Stmt() {
    if (s_ != nullptr) {
      sqlite3_reset(s_);
      sqlite3_clear_bindings(s_);
    }
  }
  Stmt& Bind(int i, int64_t v) {
    sqlite3_bind_int64(s_, i, v);
    return *this;
  }
  Stmt& BindU64(int i, uint64_t v) { return Bind(i, static_cast<int64_t>(v)); }
  Stmt& Bind(int i, double v) {
    sqlite3_bind_double(s_, i, v);
    return *this;
  }
  Stmt& Bind(int i, std::string_view text) {
    sqlite3_bind_text(s_, i, text.data(), static_cast<int>(text.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& BindNull(int i) {
    sqlite3_bind_null(s_, i);
    return *this;
  }
  // The bytes must outlive this Stmt (SQLITE_STATIC: result blobs are not copied).
  Stmt& BindBlobStatic(int i, std::string_view bytes) {
    sqlite3_bind_blob(s_, i, bytes.data(), static_cast<int>(bytes.size()), SQLITE_STATIC);
    return *this;
  }
  Stmt& BindBlob(int i, std::string_view bytes) {
    sqlite3_bind_blob(s_, i, bytes.data(), static_cast<int>(bytes.size()), SQLITE_TRANSIENT);
    return *this;
  }
  // true: a row is ready; false: done.
  absl::StatusOr<bool> Step() {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    return SqlError(sqlite3_db_handle(s_), rc, sqlite3_sql(s_));
  }
  absl::Status Run() {  // a statement that returns no rows
    absl::StatusOr<bool> r = Step();
    return r.ok() ? absl::OkStatus() : r.status();
  }
  int64_t Int(int c) const { return sqlite3_column_int64(s_, c); }
  uint64_t U64(int c) const { return static_cast<uint64_t>(sqlite3_column_int64(s_, c)); }
  // REAL columns: NULL (how SQLite stores a NaN) reads back as NaN.
  double Real(int c) const {
    return sqlite3_column_type(s_, c) == SQLITE_NULL ? std::numeric_limits<double>::quiet_NaN()
                                                     : sqlite3_column_double(s_, c);
  }
  bool IsNull(int c) const { return sqlite3_column_type(s_, c) == SQLITE_NULL; }
  std::string Text(int c) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s_, c));
    return p == nullptr ? std::string() : std::string(p, sqlite3_column_bytes(s_, c));
  }
  // Valid until the next Step or the end of this Stmt.
  std::string_view Blob(int c) const {
    const void* p = sqlite3_column_blob(s_, c);
    const int n = sqlite3_column_bytes(s_, c);
    return p == nullptr ? std::string_view() : std::string_view(static_cast<const char*>(p), n);
  }

 private:
  sqlite3_stmt* s_;
};

// One SQLite connection and its prepared statements. Used by one thread at a time.
class Conn {
 public:
  static absl::StatusOr<std::unique_ptr<Conn>> Open(const std::string& path, int flags,
                                                    int busy_timeout_ms) {
    sqlite3* db = nullptr;
    const int rc = sqlite3_open_v2(path.c_str(), &db, flags | SQLITE_OPEN_NOMUTEX, nullptr);
    if (rc != SQLITE_OK) {
      absl::Status s = SqlError(db, rc, absl::StrCat("opening ", path));
      sqlite3_close_v2(db);
      return s;
    }
    sqlite3_extended_result_codes(db, 1);
    sqlite3_busy_timeout(db, busy_timeout_ms);
    return std::unique_ptr<Conn>(new Conn(db));
  }
  ~Conn() {
    for (auto& [sql, s] : stmts_) sqlite3_finalize(s);
    sqlite3_close_v2(db_);
  }
  sqlite3* db() const { return db_; }

  // `sql` must be a string literal (the cache is keyed by its address).
  absl::StatusOr<Stmt> Prepare(const char* sql) {
    auto it = stmts_.find(sql);
    if (it == stmts_.end()) {
      sqlite3_stmt* s = nullptr;
      const int rc = sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &s, nullptr);
      if (rc != SQLITE_OK) return SqlError(db_, rc, absl::StrCat("preparing ", sql));
      it = stmts_.emplace(sql, s).first;
    }
    return Stmt(it->second);
  }
  absl::Status Exec(const std::string& sql) {
    char* err = nullptr;
    const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err);
    sqlite3_free(err);
    if (rc != SQLITE_OK) return SqlError(db_, rc, sql);
    return absl::OkStatus();
  }
  // Every row of a PRAGMA (or any query) as text, first column.
  absl::StatusOr<std::vector<std::string>> QueryColumn(const std::string& sql) {
    sqlite3_stmt* s = nullptr;
    int rc = sqlite3_prepare_v2(db_, sql.c_str(), -1, &s, nullptr);
    if (rc != SQLITE_OK) return SqlError(db_, rc, sql);
    std::vector<std::string> rows;
    while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
      const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
      rows.emplace_back(p == nullptr ? "" : p);
    }
    sqlite3_finalize(s);
    if (rc != SQLITE_DONE) return SqlError(db_, rc, sql);
    return rows;
  }
  absl::StatusOr<int64_t> QueryInt(const std::string& sql) {
    absl::StatusOr<std::vector<std::string>> rows = QueryColumn(sql);
    if (!rows.ok()) return rows.status();
    if (rows->empty()) return absl::InternalError(absl::StrCat("store: ", sql, ": no row"));
    return std::strtoll((*rows)[0].c_str(), nullptr, 10);
  }

 private:
  explicit Conn(sqlite3* db) : db_(db) {}
  sqlite3* db_;
  std::unordered_map<const char*, sqlite3_stmt*> stmts_;
};

#define STORE_ASSIGN_OR_RETURN_IMPL(var, tmp, expr) \
  auto tmp = (expr);                                \
  if (!tmp.ok()) return tmp.status();               \
  var = std::move(*tmp)
#define STORE_CONCAT_INNER(a, b) a##b
#define STORE_CONCAT(a, b) STORE_CONCAT_INNER(a, b)
#define STORE_ASSIGN_OR_RETURN(var, expr) \
  STORE_ASSIGN_OR_RETURN_IMPL(var, STORE_CONCAT(_status_or_, __LINE__), expr)
#define STORE_RETURN_IF_ERROR(expr)       \
  do {                                    \
    absl::Status _st = (expr);            \
    if (!_st.ok()) return _st;            \
  } while (0)

// ---- Page tokens: opaque, checked, bound to the request's filter (AIP-158).

constexpr uint64_t kFnvOffset = 0xcbf29ce484222325ULL;
constexpr uint64_t kFnvPrime = 0x100000001b3ULL;
uint64_t Fnv(std::string_view bytes, uint64_t h = kFnvOffset) {
  for (unsigned char c : bytes) {
    h ^= c;
    h *= kFnvPrime;
  }
  return h;
}
constexpr unsigned char kTokenVersion = 1;

std::string EncodePageToken(char kind, uint64_t filter, const std::vector<int64_t>& cursor) {
  std::string raw;
  raw.push_back(static_cast<char>(kTokenVersion));
  raw.push_back(kind);
  auto put = [&raw](uint64_t v) {
    for (int i = 0; i < 8; ++i) raw.push_back(static_cast<char>((v >> (8 * i)) & 0xffU));
  };
  put(filter);
  for (int64_t v : cursor) put(static_cast<uint64_t>(v));
  put(Fnv(raw));
  return absl::WebSafeBase64Escape(raw);
}

// Fills `cursor` (its size says how many values the token holds).
absl::Status DecodePageToken(const std::string& token, char kind, uint64_t filter,
                             std::vector<int64_t>* cursor) {
  std::string raw;
  const size_t expected = 2 + 8 * (cursor->size() + 2);
  if (!absl::WebSafeBase64Unescape(token, &raw) || raw.size() != expected ||
      static_cast<unsigned char>(raw[0]) != kTokenVersion || raw[1] != kind) {
    return absl::InvalidArgumentError("page_token: not a token of this list");
  }
  auto get = [&raw](size_t at) {
    uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= uint64_t{static_cast<unsigned char>(raw[at + i])} << (8 * i);
    return v;
  };
  if (get(expected - 8) != Fnv(std::string_view(raw).substr(0, expected - 8))) {
    return absl::InvalidArgumentError("page_token: damaged");
  }
  if (get(2) != filter) {
    return absl::InvalidArgumentError(
        "page_token: was issued for a different request (the filter changed)");
  }
  for (size_t i = 0; i < cursor->size(); ++i) (*cursor)[i] = static_cast<int64_t>(get(10 + 8 * i));
  return absl::OkStatus();
}

absl::StatusOr<int> EffectivePageSize(int page_size) {
  if (page_size < 0) {
    return absl::InvalidArgumentError(absl::StrCat("page_size: ", page_size, " is negative"));
  }
  if (page_size == 0) return Store::kDefaultPageSize;
  return std::min(page_size, Store::kMaxPageSize);
}

absl::Status ValidateLabel(const std::string& label, size_t index) {
  const std::string field = absl::StrCat("labels[", index, "]");
  if (label.empty()) return absl::InvalidArgumentError(absl::StrCat(field, ": empty"));
  if (label.size() > static_cast<size_t>(kMaxLabelLength)) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ": ", label.size(), " bytes, at most ", kMaxLabelLength));
  }
  for (unsigned char c : label) {
    if (c == ',') return absl::InvalidArgumentError(absl::StrCat(field, ": contains ','"));
    if (c < 0x20 || c == 0x7f) {
      return absl::InvalidArgumentError(absl::StrCat(field, ": contains a control character"));
    }
  }
  return absl::OkStatus();
}

std::string NewJobId() {
  std::random_device rd;
  const uint64_t v = (uint64_t{rd()} << 32) ^ uint64_t{rd()};
  char buf[24];
  std::snprintf(buf, sizeof(buf), "job-%016llx", static_cast<unsigned long long>(v));
  return buf;
}

// Reads a row selected with kJobColumns (columns 0..12).
JobRecord ReadJob(const Stmt& s) {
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
  j.state = s.Text(7);
  j.error = s.Text(8);
  j.create_time_ms = s.Int(9);
  j.update_time_ms = s.Int(10);
  j.trials_total = s.Int(11);
  j.nondeterministic = s.Int(12) != 0;
  return j;
}

// A result ready for the writer: validated and encoded on the caller's thread.
struct EncodedResult {
  int algorithm = 0;
  int64_t trial = 0;
  int outcome = 0;
  int64_t failure_step = -1;
  int64_t checkpoints = 0;
  double final_cost = 0.0, final_comparator_cost = 0.0, final_x_norm2 = 0.0;
  uint64_t digest = 0;
  std::string blob;
};

// One unit of work for the writer thread: a job write (`fn`), a results batch, or a barrier
// (neither).
struct WriteOp {
  std::function<absl::Status(Conn&)> fn;
  bool fn_full_sync = true;  // fn's commit gets synchronous=FULL (Store::Durability)
  std::string job_id;
  std::vector<EncodedResult> results;
  int64_t bytes = 0;
  std::function<void(absl::Status)> done;
  // true: `done` runs on the completion thread, in commit order (user callbacks, Flush);
  // false: the writer calls it directly (it only fulfils a promise).
  bool deferred = false;
};

}  // namespace

class Store::Impl {
 public:
  Impl(std::string path, StoreOptions opts) : path_(std::move(path)), opts_(opts) {}
  ~Impl() { Shutdown(); }

  absl::Status Init();
  void Shutdown();

  // ---- writer side
  void Enqueue(WriteOp op);
  // Runs done(s) now (deferred = false) or on the completion thread after everything queued
  // there before it.
  void Complete(std::function<void(absl::Status)> done, absl::Status s, bool deferred);
  void CompletionLoop();
  void Submit(const std::string& job_id, const std::vector<TrialResult>& results,
              std::function<void(absl::Status)> done, bool deferred);
  absl::Status RunWrite(std::function<absl::Status(Conn&)> fn, bool full_sync = true);
  void WriterLoop();
  void RunBatch(std::vector<WriteOp>& batch);
  absl::Status ApplyResults(Conn& c, const WriteOp& op);
  absl::StatusOr<int64_t> WriterJobSeq(Conn& c, const std::string& job_id);

  // ---- checkpointer (StoreOptions::checkpoint_frames)
  // sqlite3_wal_hook on the writer connection: runs in the writer thread after each commit.
  static int WalHook(void* self, sqlite3* db, const char* schema, int frames);
  void CheckpointLoop();
  // Writer thread, after a commit: past checkpoint_frames_limit, waits for a full pass.
  void PauseForCheckpoint();

  // ---- reader side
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
  static absl::StatusOr<int64_t> JobSeq(Conn& c, const std::string& job_id);

  const std::string path_;
  const StoreOptions opts_;
  std::unique_ptr<Conn> writer_conn_;
  std::vector<std::unique_ptr<Conn>> readers_;

  std::mutex pool_mu_;
  std::condition_variable pool_cv_;
  std::vector<Conn*> pool_;

  std::mutex q_mu_;
  std::condition_variable q_cv_;      // work arrived / stop
  std::condition_variable space_cv_;  // queued bytes went down
  std::deque<WriteOp> queue_;
  int64_t queued_bytes_ = 0;
  bool stop_ = false;
  std::thread writer_;

  // Callbacks run here, not on the writer: a callback that blocks (say, on a lock whose holder
  // waits for a store write) cannot stall the writer.
  std::mutex c_mu_;
  std::condition_variable c_cv_;
  std::deque<std::pair<std::function<void(absl::Status)>, absl::Status>> completions_;
  bool c_stop_ = false;
  std::thread completer_;

  std::unique_ptr<Conn> checkpoint_conn_;  // the checkpointer thread's only
  std::mutex ck_mu_;
  std::condition_variable ck_cv_;       // a checkpoint is wanted / stop
  std::condition_variable ck_done_cv_;  // a pass finished
  int wal_frames_ = 0;                  // frames in the WAL after the writer's last commit
  bool ck_wanted_ = false;
  bool ck_stop_ = false;
  int64_t ck_started_ = 0;  // passes started
  int64_t ck_passes_ = 0;   // passes finished
  std::thread checkpointer_;

  // Writer thread only.
  std::unordered_map<std::string, int64_t> job_seq_cache_;
  bool sync_full_ = false;  // the writer connection's current synchronous setting

  // Held (try_lock) by Store::Backup: one backup at a time.
  std::mutex backup_mu_;
  // Init created the database file (it did not exist): an empty file is then this call's own.
  bool created_file_ = false;
};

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
  STORE_ASSIGN_OR_RETURN(
      writer_conn_,
      Conn::Open(path_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, opts_.busy_timeout_ms));
  Conn& w = *writer_conn_;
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
  STORE_ASSIGN_OR_RETURN(const int64_t app_id, w.QueryInt("PRAGMA application_id"));
  STORE_ASSIGN_OR_RETURN(const int64_t tables,
                         w.QueryInt("SELECT count(*) FROM sqlite_schema"));
  if (*version > 0 && app_id != kApplicationId) {
    return absl::FailedPreconditionError(
        absl::StrCat("store ", path_, ": not an alicebench store (application_id ", app_id, ")"));
  }
  if (*version == 0 && tables > 0) {
    return absl::FailedPreconditionError(absl::StrCat(
        "store ", path_, ": not an alicebench store (has tables but no schema version)"));
  }
  if (*version > 0) {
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
    STORE_ASSIGN_OR_RETURN(const int64_t pages, w.QueryInt("PRAGMA page_count"));
    if (pages == 0) STORE_RETURN_IF_ERROR(w.Exec(absl::StrCat("PRAGMA page_size = ", kNewFilePageSize)));
  }
  STORE_ASSIGN_OR_RETURN(std::vector<std::string> mode, w.QueryColumn("PRAGMA journal_mode = WAL"));
  if (mode.empty() || mode[0] != "wal") {
    return absl::FailedPreconditionError(absl::StrCat(
        "store ", path_, ": cannot switch to WAL (journal_mode is ",
        mode.empty() ? "?" : mode[0], "); is it on a network file system?"));
  }
  STORE_RETURN_IF_ERROR(w.Exec("PRAGMA synchronous = NORMAL"));
  STORE_RETURN_IF_ERROR(w.Exec("PRAGMA foreign_keys = ON"));
  // Statement journals (one per SAVEPOINT'd operation) and sorts stay in memory instead of
  // spilling to a temp file in /var/tmp (strace of alicebench run showed etilqs_* files).
  STORE_RETURN_IF_ERROR(w.Exec("PRAGMA temp_store = MEMORY"));
  STORE_RETURN_IF_ERROR(w.Exec(absl::StrCat("PRAGMA journal_size_limit = ", kJournalSizeLimit)));

  for (int64_t v = *version; v < kSchemaVersion; ++v) {
    STORE_RETURN_IF_ERROR(w.Exec("BEGIN IMMEDIATE"));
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
    STORE_RETURN_IF_ERROR(w.Exec(absl::StrCat("PRAGMA max_page_count = ", opts_.max_page_count)));
  }

  const int readers = std::max(1, opts_.read_connections);
  for (int i = 0; i < readers; ++i) {
    STORE_ASSIGN_OR_RETURN(std::unique_ptr<Conn> r,
                           Conn::Open(path_, SQLITE_OPEN_READONLY, opts_.busy_timeout_ms));
    if (opts_.mmap_size > 0) {
      STORE_RETURN_IF_ERROR(r->Exec(absl::StrCat("PRAGMA mmap_size = ", opts_.mmap_size)));
    }
    pool_.push_back(r.get());
    readers_.push_back(std::move(r));
  }
  STORE_ASSIGN_OR_RETURN(checkpoint_conn_,
                         Conn::Open(path_, SQLITE_OPEN_READWRITE, opts_.busy_timeout_ms));
  STORE_RETURN_IF_ERROR(checkpoint_conn_->Exec("PRAGMA synchronous = NORMAL"));
  STORE_RETURN_IF_ERROR(
      checkpoint_conn_->Exec(absl::StrCat("PRAGMA journal_size_limit = ", kJournalSizeLimit)));
  // Replaces the writer's autocheckpoint (SQLite implements that with the same hook).
  sqlite3_wal_hook(w.db(), &Impl::WalHook, this);
  checkpointer_ = std::thread([this] { CheckpointLoop(); });
  completer_ = std::thread([this] { CompletionLoop(); });
  writer_ = std::thread([this] { WriterLoop(); });
  return absl::OkStatus();
}

int Store::Impl::WalHook(void* self, sqlite3* /*db*/, const char* /*schema*/, int frames) {
  auto* impl = static_cast<Impl*>(self);
  bool wake = false;
  {
    std::lock_guard lk(impl->ck_mu_);
    impl->wal_frames_ = frames;
    if (frames >= std::max(1, impl->opts_.checkpoint_frames) && !impl->ck_wanted_) {
      wake = impl->ck_wanted_ = true;
    }
  }
  if (wake) impl->ck_cv_.notify_one();
  return SQLITE_OK;
}

void Store::Impl::CheckpointLoop() {
  std::unique_lock lk(ck_mu_);
  for (;;) {
    ck_cv_.wait(lk, [this] { return ck_stop_ || ck_wanted_; });
    if (ck_stop_) return;
    ck_wanted_ = false;
    ++ck_started_;
    lk.unlock();
    int log_frames = 0, copied = 0;
    const int rc = sqlite3_wal_checkpoint_v2(checkpoint_conn_->db(), nullptr,
                                             SQLITE_CHECKPOINT_PASSIVE, &log_frames, &copied);
    // Nothing is lost when a pass fails: the frames stay in the WAL. BUSY: another process
    // (the sqlite3 shell, say) is checkpointing. Any other error means the disk is in trouble,
    // which the next commit reports to its caller as well.
    if (rc != SQLITE_OK && rc != SQLITE_BUSY) {
      std::fprintf(stderr, "store %s: checkpoint: %s\n", path_.c_str(), sqlite3_errstr(rc));
    }
    lk.lock();
    ++ck_passes_;
    ck_done_cv_.notify_all();
  }
}

void Store::Impl::PauseForCheckpoint() {
  std::unique_lock lk(ck_mu_);
  if (wal_frames_ < std::max(opts_.checkpoint_frames, opts_.checkpoint_frames_limit)) return;
  // A pass already running may have started before this commit: wait for the next one to
  // start (passes start and finish in order) and finish.
  const int64_t next = ck_started_ + 1;
  ck_wanted_ = true;
  ck_cv_.notify_one();
  ck_done_cv_.wait_for(lk, kCheckpointPauseLimit, [&] { return ck_passes_ >= next; });
}

void Store::Impl::Shutdown() {
  if (writer_.joinable()) {
    {
      std::lock_guard lk(q_mu_);
      stop_ = true;
    }
    q_cv_.notify_all();
    writer_.join();  // the loop drains the queue before it exits
  }
  if (checkpointer_.joinable()) {
    {
      std::lock_guard lk(ck_mu_);
      ck_stop_ = true;
    }
    ck_cv_.notify_all();
    checkpointer_.join();
  }
  checkpoint_conn_.reset();
  if (completer_.joinable()) {
    {
      std::lock_guard lk(c_mu_);
      c_stop_ = true;
    }
    c_cv_.notify_all();
    completer_.join();  // runs every pending callback first
  }
  pool_.clear();
  readers_.clear();
  writer_conn_.reset();  // the last connection: SQLite checkpoints and removes the WAL
}

void Store::Impl::Complete(std::function<void(absl::Status)> done, absl::Status s,
                           bool deferred) {
  if (!done) return;
  if (!deferred) {
    done(std::move(s));
    return;
  }
  {
    std::lock_guard lk(c_mu_);
    completions_.emplace_back(std::move(done), std::move(s));
  }
  c_cv_.notify_one();
}

void Store::Impl::CompletionLoop() {
  std::unique_lock lk(c_mu_);
  for (;;) {
    c_cv_.wait(lk, [this] { return c_stop_ || !completions_.empty(); });
    if (completions_.empty()) return;  // c_stop_ and drained
    auto [done, status] = std::move(completions_.front());
    completions_.pop_front();
    lk.unlock();
    done(std::move(status));
    lk.lock();
  }
}

void Store::Impl::Enqueue(WriteOp op) {
  std::unique_lock lk(q_mu_);
  if (stop_) {
    lk.unlock();
    Complete(std::move(op.done), absl::FailedPreconditionError("store: closing"), op.deferred);
    return;
  }
  space_cv_.wait(lk, [&] {
    return queued_bytes_ == 0 || queued_bytes_ + op.bytes <= opts_.max_queued_bytes;
  });
  queued_bytes_ += op.bytes;
  queue_.push_back(std::move(op));
  lk.unlock();
  q_cv_.notify_one();
}

absl::Status Store::Impl::RunWrite(std::function<absl::Status(Conn&)> fn, bool full_sync) {
  std::promise<absl::Status> p;
  std::future<absl::Status> f = p.get_future();
  WriteOp op;
  op.fn = std::move(fn);
  op.fn_full_sync = full_sync;
  op.done = [&p](absl::Status s) { p.set_value(std::move(s)); };
  Enqueue(std::move(op));
  return f.get();
}

void Store::Impl::WriterLoop() {
  for (;;) {
    std::vector<WriteOp> batch;
    {
      std::unique_lock lk(q_mu_);
      q_cv_.wait(lk, [this] { return stop_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stop_ and drained
      // Everything queued while the previous commit ran shares this one (group commit), up to
      // max_batch_trials results.
      size_t trials = 0;
      while (!queue_.empty()) {
        WriteOp& op = queue_.front();
        if (!batch.empty() &&
            trials + op.results.size() > static_cast<size_t>(std::max(1, opts_.max_batch_trials)))
          break;
        trials += op.results.size();
        queued_bytes_ -= op.bytes;
        batch.push_back(std::move(op));
        queue_.pop_front();
      }
    }
    space_cv_.notify_all();
    RunBatch(batch);
  }
}

void Store::Impl::RunBatch(std::vector<WriteOp>& batch) {
  Conn& c = *writer_conn_;
  std::vector<absl::Status> status(batch.size());
  auto finish = [&](const absl::Status* all) {
    for (size_t i = 0; i < batch.size(); ++i) {
      Complete(std::move(batch[i].done), all != nullptr && status[i].ok() ? *all : status[i],
               batch[i].deferred);
    }
  };
  bool has_work = false, full_sync_write = false;
  for (const WriteOp& op : batch) {
    has_work = has_work || op.fn || !op.results.empty();
    full_sync_write = full_sync_write || (op.fn && op.fn_full_sync);
  }
  if (!has_work) {  // barriers only
    finish(nullptr);
    return;
  }
  // Job rows and states get synchronous=FULL (fsync of the WAL at commit: durable across power
  // loss, and it also syncs every earlier results commit) unless written with
  // Durability::kProcessCrash; results batches get NORMAL unless sync_results
  // (docs/storage.md).
  const bool want_full = full_sync_write || opts_.sync_results;
  absl::Status s;
  if (want_full != sync_full_) {
    s = c.Exec(want_full ? "PRAGMA synchronous = FULL" : "PRAGMA synchronous = NORMAL");
    if (s.ok()) sync_full_ = want_full;
  }
  if (s.ok()) s = c.Exec("BEGIN IMMEDIATE");
  if (!s.ok()) {
    finish(&s);
    return;
  }
  for (size_t i = 0; i < batch.size() && s.ok(); ++i) {
    const WriteOp& op = batch[i];
    if (!op.fn && op.results.empty()) continue;
    // Each op in its own savepoint: one failing op (an unknown job) leaves the others intact.
    s = c.Exec("SAVEPOINT op");
    if (!s.ok()) break;
    status[i] = op.fn ? op.fn(c) : ApplyResults(c, op);
    if (!status[i].ok() && sqlite3_get_autocommit(c.db())) {
      // SQLite rolled the whole transaction back (it may on SQLITE_FULL, an I/O error or out of
      // memory): every op of the batch is lost, and this op's error is why. Without this, the
      // others were told "no such savepoint" (the savepoint went with the transaction).
      s = status[i];
      break;
    }
    s = c.Exec(status[i].ok() ? "RELEASE op" : "ROLLBACK TO op; RELEASE op");
  }
  if (s.ok()) s = c.Exec("COMMIT");
  if (!s.ok()) {
    (void)c.Exec("ROLLBACK");
    job_seq_cache_.clear();  // it may hold a job created in the rolled-back transaction
    finish(&s);
    return;
  }
  finish(nullptr);
  PauseForCheckpoint();
}

absl::StatusOr<int64_t> Store::Impl::JobSeq(Conn& c, const std::string& job_id) {
  static constexpr char kSql[] = "SELECT seq FROM jobs WHERE id = ?1";
  STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
  st.Bind(1, job_id);
  STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
  if (!row) return absl::NotFoundError(absl::StrCat("job ", job_id, ": not found"));
  return st.Int(0);
}

absl::StatusOr<int64_t> Store::Impl::WriterJobSeq(Conn& c, const std::string& job_id) {
  auto it = job_seq_cache_.find(job_id);
  if (it != job_seq_cache_.end()) return it->second;
  STORE_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(c, job_id));
  job_seq_cache_.emplace(job_id, seq);
  return seq;
}

absl::Status Store::Impl::ApplyResults(Conn& c, const WriteOp& op) {
  static constexpr char kInsert[] =
      "INSERT INTO results (job_seq, algorithm, trial, outcome, failure_step, checkpoints, "
      "final_cost, final_comparator_cost, final_x_norm2, digest, series) "
      "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11) "
      "ON CONFLICT (job_seq, algorithm, trial) DO NOTHING";
  static constexpr char kStored[] =
      "SELECT digest FROM results WHERE job_seq = ?1 AND algorithm = ?2 AND trial = ?3";
  static constexpr char kConflict[] =
      "INSERT INTO digest_conflicts (job_seq, algorithm, trial, stored_digest, new_digest, "
      "time_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6)";
  static constexpr char kMark[] =
      "UPDATE jobs SET nondeterministic = 1, update_time_ms = ?2 WHERE seq = ?1";
  STORE_ASSIGN_OR_RETURN(const int64_t seq, WriterJobSeq(c, op.job_id));
  for (const EncodedResult& e : op.results) {
    {
      STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kInsert));
      st.Bind(1, seq).Bind(2, int64_t{e.algorithm}).Bind(3, e.trial).Bind(4, int64_t{e.outcome});
      st.Bind(5, e.failure_step).Bind(6, e.checkpoints);
      st.Bind(7, e.final_cost).Bind(8, e.final_comparator_cost).Bind(9, e.final_x_norm2);
      st.BindU64(10, e.digest).BindBlobStatic(11, e.blob);
      STORE_RETURN_IF_ERROR(st.Run());
    }
    if (sqlite3_changes(c.db()) > 0) continue;
    // Re-delivered: the first stored result stands; a different digest is recorded.
    uint64_t stored = 0;
    {
      STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kStored));
      st.Bind(1, seq).Bind(2, int64_t{e.algorithm}).Bind(3, e.trial);
      STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
      if (!row) return absl::InternalError("store: conflicting result row vanished");
      stored = st.U64(0);
    }
    if (stored == e.digest) continue;
    const int64_t now = NowMs();
    {
      STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kConflict));
      st.Bind(1, seq).Bind(2, int64_t{e.algorithm}).Bind(3, e.trial);
      st.BindU64(4, stored).BindU64(5, e.digest).Bind(6, now);
      STORE_RETURN_IF_ERROR(st.Run());
    }
    STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kMark));
    st.Bind(1, seq).Bind(2, now);
    STORE_RETURN_IF_ERROR(st.Run());
  }
  return absl::OkStatus();
}

// ---------------------------------------------------------------------------------------------

Store::Store(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
Store::~Store() = default;

int Store::SchemaVersion() { return kSchemaVersion; }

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
    STORE_RETURN_IF_ERROR(ValidateLabel(job.labels[i], i));
  }
  if (!IsValidJobState(job.state)) {
    return absl::InvalidArgumentError(absl::StrCat("state: unknown state '", job.state, "'"));
  }
  if (job.trials_total < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("trials_total: ", job.trials_total, " is negative"));
  }
  if (job.id.size() > static_cast<size_t>(kMaxLabelLength)) {
    return absl::InvalidArgumentError("id: too long");
  }
  JobRecord row = job;
  if (row.id.empty()) row.id = NewJobId();
  const int64_t now = NowMs();
  if (row.create_time_ms == 0) row.create_time_ms = now;
  if (row.update_time_ms == 0) row.update_time_ms = row.create_time_ms;
  row.nondeterministic = false;

  JobRecord out;
  absl::Status s = impl_->RunWrite([&](Conn& c) -> absl::Status {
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
      STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kByRequest));
      st.Bind(1, row.request_id);
      STORE_ASSIGN_OR_RETURN(const bool found, st.Step());
      if (found) {
        JobRecord existing = ReadJob(st);
        if (existing.spec_hash != row.spec_hash) {
          return absl::InvalidArgumentError("request_id: reused with a different spec");
        }
        out = std::move(existing);
        return absl::OkStatus();
      }
    }
    {
      STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kIdTaken));
      st.Bind(1, row.id);
      STORE_ASSIGN_OR_RETURN(const bool taken, st.Step());
      if (taken) return absl::AlreadyExistsError(absl::StrCat("id: job ", row.id, " exists"));
    }
    {
      STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kInsert));
      st.Bind(1, row.id);
      if (row.request_id.empty()) {
        st.BindNull(2);
      } else {
        st.Bind(2, row.request_id);
      }
      st.Bind(3, row.name).Bind(4, absl::StrJoin(row.labels, ",")).BindBlob(5, row.spec_bytes);
      st.BindU64(6, row.spec_hash).Bind(7, row.code_version).Bind(8, row.state);
      st.Bind(9, row.error).Bind(10, row.create_time_ms).Bind(11, row.update_time_ms);
      st.Bind(12, row.trials_total);
      STORE_RETURN_IF_ERROR(st.Run());
    }
    const int64_t seq = sqlite3_last_insert_rowid(c.db());
    for (const std::string& label : row.labels) {
      STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kLabel));
      st.Bind(1, label).Bind(2, seq);
      STORE_RETURN_IF_ERROR(st.Run());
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
  STORE_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, id);
  STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
  if (!row) return absl::NotFoundError(absl::StrCat("job ", id, ": not found"));
  return ReadJob(st);
}

absl::StatusOr<JobPage> Store::ListJobs(const std::string& state, const std::string& label,
                                        int page_size, const std::string& page_token) {
  JobQuery q;
  q.state = state;
  q.label = label;
  q.page_size = page_size;
  q.page_token = page_token;
  return ListJobs(q);
}

absl::StatusOr<JobPage> Store::ListJobs(const JobQuery& q) {
  if (!q.state.empty() && !IsValidJobState(q.state)) {
    return absl::InvalidArgumentError(absl::StrCat("state: unknown state '", q.state, "'"));
  }
  if (q.label_key.find_first_of("=,") != std::string::npos) {
    return absl::InvalidArgumentError("label_key: contains '=' or ','");
  }
  STORE_ASSIGN_OR_RETURN(const int size, EffectivePageSize(q.page_size));
  uint64_t filter = Fnv(q.label, Fnv(absl::StrCat("jobs\x1f", q.state, "\x1f")));
  // Only a has-key filter changes the fingerprint, so tokens of the other filters stay valid.
  if (!q.label_key.empty()) filter = Fnv(absl::StrCat("\x1fhas\x1f", q.label_key), filter);
  std::vector<int64_t> cursor = {std::numeric_limits<int64_t>::max()};
  if (!q.page_token.empty()) {
    STORE_RETURN_IF_ERROR(DecodePageToken(q.page_token, 'J', filter, &cursor));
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
  STORE_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  const std::string key_lo = q.label_key.empty() ? "" : absl::StrCat(q.label_key, "=");
  const std::string key_hi = q.label_key.empty() ? "" : absl::StrCat(q.label_key, ">");
  st.Bind(1, cursor[0]).Bind(2, q.state).Bind(3, q.label).Bind(4, int64_t{size} + 1);
  st.Bind(5, key_lo).Bind(6, key_hi);
  JobPage page;
  int64_t last_seq = 0;
  int64_t bytes = 0;
  for (;;) {
    STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    // One more row exists: there is a next page.
    if (static_cast<int>(page.jobs.size()) == size || (q.max_bytes > 0 && bytes >= q.max_bytes)) {
      page.next_page_token = page.tokens_after.back();
      break;
    }
    page.jobs.push_back(ReadJob(st));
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
  return impl_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kState[] = "SELECT seq, state FROM jobs WHERE id = ?1";
    // ON DELETE CASCADE (foreign_keys=ON) removes its labels, results and digest conflicts.
    static constexpr char kDelete[] = "DELETE FROM jobs WHERE seq = ?1";
    int64_t seq = 0;
    {
      STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kState));
      st.Bind(1, id);
      STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
      if (!row) return absl::NotFoundError(absl::StrCat("job ", id, ": not found"));
      const std::string state = st.Text(1);
      if (!IsTerminalJobState(state)) {
        return absl::FailedPreconditionError(absl::StrCat(
            "job ", id, ": is ", state, "; cancel it and let it end before deleting it"));
      }
      seq = st.Int(0);
    }
    STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kDelete));
    st.Bind(1, seq);
    STORE_RETURN_IF_ERROR(st.Run());
    impl_->job_seq_cache_.erase(id);
    return absl::OkStatus();
  });
}

absl::Status Store::SetMaxPageCountForTesting(int64_t extra_pages) {
  // SQLite's largest page count (SQLITE_MAX_PAGE_COUNT of 3.40) stands for "no limit".
  constexpr int64_t kSqliteMaxPageCount = 1073741823;
  return impl_->RunWrite([extra_pages](Conn& c) -> absl::Status {
    STORE_ASSIGN_OR_RETURN(const int64_t pages, c.QueryInt("PRAGMA page_count"));
    return c.Exec(absl::StrCat("PRAGMA max_page_count = ",
                               extra_pages < 0 ? kSqliteMaxPageCount : pages + extra_pages));
  });
}

absl::Status Store::SetJobState(const std::string& id, const std::string& state,
                                const std::string& error, Durability durability) {
  if (!IsValidJobState(state)) {
    return absl::InvalidArgumentError(absl::StrCat("state: unknown state '", state, "'"));
  }
  return impl_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kSql[] =
        "UPDATE jobs SET state = ?2, error = ?3, update_time_ms = ?4 WHERE id = ?1";
    STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
    st.Bind(1, id).Bind(2, state).Bind(3, error).Bind(4, NowMs());
    STORE_RETURN_IF_ERROR(st.Run());
    if (sqlite3_changes(c.db()) == 0) {
      return absl::NotFoundError(absl::StrCat("job ", id, ": not found"));
    }
    return absl::OkStatus();
  }, durability == Durability::kPowerLoss);
}

absl::Status Store::SetTrialsTotal(const std::string& id, int64_t trials_total) {
  if (trials_total < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("trials_total: ", trials_total, " is negative"));
  }
  return impl_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kSql[] =
        "UPDATE jobs SET trials_total = ?2, update_time_ms = ?3 WHERE id = ?1";
    STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
    st.Bind(1, id).Bind(2, trials_total).Bind(3, NowMs());
    STORE_RETURN_IF_ERROR(st.Run());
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
  STORE_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  std::vector<JobRecord> jobs;
  for (;;) {
    STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    jobs.push_back(ReadJob(st));
  }
  return jobs;
}

// ---- Results

void Store::Impl::Submit(const std::string& job_id, const std::vector<TrialResult>& results,
                         std::function<void(absl::Status)> done, bool deferred) {
  WriteOp op;
  op.job_id = job_id;
  op.done = std::move(done);
  op.deferred = deferred;
  op.results.reserve(results.size());
  for (size_t i = 0; i < results.size(); ++i) {
    const TrialResult& r = results[i];
    const std::string field = absl::StrCat("results[", i, "]");
    absl::Status bad;
    absl::StatusOr<std::string> blob;
    if (r.algorithm < 0) {
      bad = absl::InvalidArgumentError(
          absl::StrCat(field, ".algorithm: ", r.algorithm, " is negative"));
    } else if (r.trial < 0) {
      bad = absl::InvalidArgumentError(absl::StrCat(field, ".trial: ", r.trial, " is negative"));
    } else if (opts_.verify_digests && ComputeDigest(r) != r.digest) {
      bad = absl::InvalidArgumentError(
          absl::StrCat(field, ".digest: does not match the series (algorithm ", r.algorithm,
                       ", trial ", r.trial, ")"));
    } else if (blob = EncodeTrialSeries(r); !blob.ok()) {
      bad = absl::InvalidArgumentError(absl::StrCat(field, ".", blob.status().message()));
    }
    if (!bad.ok()) {  // the whole call is rejected: nothing of it is stored
      Complete(std::move(op.done), std::move(bad), op.deferred);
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
    e.blob = *std::move(blob);
    op.bytes += static_cast<int64_t>(e.blob.size());
    op.results.push_back(std::move(e));
  }
  if (op.results.empty()) {  // nothing to store, but the job must exist
    Lease lease(this);
    absl::StatusOr<int64_t> seq = JobSeq(lease.conn(), job_id);
    Complete(std::move(op.done), seq.ok() ? absl::OkStatus() : seq.status(), op.deferred);
    return;
  }
  Enqueue(std::move(op));
}

void Store::PutResultsAsync(const std::string& job_id, const std::vector<TrialResult>& results,
                            std::function<void(absl::Status)> done) {
  impl_->Submit(job_id, results, std::move(done), /*deferred=*/true);
}

std::future<absl::Status> Store::PutResults(const std::string& job_id,
                                            std::vector<TrialResult> results) {
  auto p = std::make_shared<std::promise<absl::Status>>();
  std::future<absl::Status> f = p->get_future();
  impl_->Submit(job_id, std::move(results),
                [p](absl::Status s) { p->set_value(std::move(s)); }, /*deferred=*/false);
  return f;
}

absl::Status Store::Flush() {
  std::promise<absl::Status> p;
  std::future<absl::Status> f = p.get_future();
  WriteOp op;  // a barrier: completes after everything queued before it, callbacks included
  op.done = [&p](absl::Status s) { p.set_value(std::move(s)); };
  op.deferred = true;
  impl_->Enqueue(std::move(op));
  return f.get();
}

namespace {

// Rows (algorithm, trial, series): decoded into *out. A blob that does not decode fails the
// whole load with DataLoss naming the trial, or, with `damaged`, is listed there and skipped.
absl::Status LoadInto(Stmt& st, std::vector<TrialResult>* out, const std::string& job_id,
                      uint32_t fields = kAllTrialFields,
                      std::vector<DamagedTrial>* damaged = nullptr) {
  for (;;) {
    STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) return absl::OkStatus();
    TrialResult r;
    r.algorithm = static_cast<int>(st.Int(0));
    r.trial = st.Int(1);
    absl::Status s = DecodeTrialSeries(st.Blob(2), &r, fields);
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
// nothing), and the row's own columns against the blob's header: ListTrials shows those
// columns, so a damaged digest or outcome there is damage too.
std::string RowProblem(std::string_view blob, int64_t outcome, int64_t failure_step,
                       int64_t checkpoints, uint64_t digest) {
  TrialResult header;
  if (absl::Status s = DecodeTrialSeries(blob, &header, /*fields=*/0); !s.ok()) {
    return std::string(s.message());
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

}  // namespace

absl::StatusOr<std::vector<TrialResult>> Store::LoadResults(const std::string& job_id) {
  return LoadResults(job_id, -1, kAllTrialFields);
}

absl::StatusOr<std::vector<TrialResult>> Store::LoadResults(const std::string& job_id,
                                                            int algorithm) {
  if (algorithm < 0) {
    return absl::InvalidArgumentError(absl::StrCat("algorithm: ", algorithm, " is negative"));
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
      "SELECT algorithm, trial, series FROM results WHERE job_seq = ?1 "
      "ORDER BY algorithm, trial";
  static constexpr char kOne[] =
      "SELECT algorithm, trial, series FROM results WHERE job_seq = ?1 AND algorithm = ?2 "
      "ORDER BY trial";
  static constexpr char kCount[] =
      "SELECT count(*) FROM results WHERE job_seq = ?1 AND (?2 < 0 OR algorithm = ?2)";
  Impl::Lease lease(impl_.get());
  Conn& c = lease.conn();
  // One read transaction: the count and the rows see the same snapshot.
  STORE_RETURN_IF_ERROR(c.Exec("BEGIN"));
  absl::Cleanup end = [&c] { (void)c.Exec("COMMIT"); };
  STORE_ASSIGN_OR_RETURN(const int64_t seq, Impl::JobSeq(c, job_id));
  std::vector<TrialResult> out;
  {
    STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kCount));
    st.Bind(1, seq).Bind(2, int64_t{algorithm < 0 ? -1 : algorithm});
    STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (row) out.reserve(static_cast<size_t>(st.Int(0)));
  }
  STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(algorithm < 0 ? kAll : kOne));
  st.Bind(1, seq);
  if (algorithm >= 0) st.Bind(2, int64_t{algorithm});
  STORE_RETURN_IF_ERROR(LoadInto(st, &out, job_id, fields, damaged));
  return out;
}

absl::StatusOr<std::map<int, int64_t>> Store::CountResults(const std::string& job_id) {
  static constexpr char kSql[] =
      "SELECT algorithm, count(*) FROM results WHERE job_seq = ?1 GROUP BY algorithm";
  Impl::Lease lease(impl_.get());
  STORE_ASSIGN_OR_RETURN(const int64_t seq, Impl::JobSeq(lease.conn(), job_id));
  STORE_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq);
  std::map<int, int64_t> counts;
  for (;;) {
    STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    counts[static_cast<int>(st.Int(0))] = st.Int(1);
  }
  return counts;
}

absl::StatusOr<std::vector<int64_t>> Store::DoneTrials(const std::string& job_id, int algorithm) {
  static constexpr char kSql[] =
      "SELECT trial FROM results WHERE job_seq = ?1 AND algorithm = ?2 ORDER BY trial";
  Impl::Lease lease(impl_.get());
  STORE_ASSIGN_OR_RETURN(const int64_t seq, Impl::JobSeq(lease.conn(), job_id));
  STORE_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq).Bind(2, int64_t{algorithm});
  std::vector<int64_t> trials;
  for (;;) {
    STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    trials.push_back(st.Int(0));
  }
  return trials;
}

absl::StatusOr<TrialPage> Store::ListTrials(const std::string& job_id, int algorithm,
                                            int page_size, const std::string& page_token) {
  STORE_ASSIGN_OR_RETURN(const int size, EffectivePageSize(page_size));
  const int64_t alg = algorithm < 0 ? -1 : algorithm;
  const uint64_t filter = Fnv(absl::StrCat("trials\x1f", job_id, "\x1f", alg));
  std::vector<int64_t> cursor = {-1, -1};  // (algorithm, trial) of the last row returned
  if (!page_token.empty()) {
    STORE_RETURN_IF_ERROR(DecodePageToken(page_token, 'T', filter, &cursor));
  }
  static constexpr char kSql[] =
      "SELECT algorithm, trial, outcome, failure_step, checkpoints, final_cost, "
      "final_comparator_cost, final_x_norm2, digest, series FROM results "
      "WHERE job_seq = ?1 AND (?2 < 0 OR algorithm = ?2) AND (algorithm, trial) > (?3, ?4) "
      "ORDER BY algorithm, trial LIMIT ?5";
  Impl::Lease lease(impl_.get());
  STORE_ASSIGN_OR_RETURN(const int64_t seq, Impl::JobSeq(lease.conn(), job_id));
  STORE_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq).Bind(2, alg).Bind(3, cursor[0]).Bind(4, cursor[1]).Bind(5, int64_t{size} + 1);
  TrialPage page;
  // Blob bytes this page has verified; past the budget the page ends short (AIP-158 allows it)
  // and its token continues the list.
  const int64_t budget = std::max<int64_t>(1, impl_->opts_.list_trials_verify_bytes);
  int64_t verified_bytes = 0;
  for (;;) {
    STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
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
    verified_bytes += static_cast<int64_t>(blob.size());
    t.problem = RowProblem(blob, st.Int(2), t.failure_step, t.checkpoints, t.digest);
    page.trials.push_back(std::move(t));
  }
  return page;
}

absl::StatusOr<TrialResult> Store::GetTrial(const std::string& job_id, int algorithm,
                                            int64_t trial) {
  static constexpr char kSql[] =
      "SELECT algorithm, trial, series FROM results "
      "WHERE job_seq = ?1 AND algorithm = ?2 AND trial = ?3";
  Impl::Lease lease(impl_.get());
  STORE_ASSIGN_OR_RETURN(const int64_t seq, Impl::JobSeq(lease.conn(), job_id));
  STORE_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq).Bind(2, int64_t{algorithm}).Bind(3, trial);
  std::vector<TrialResult> out;
  STORE_RETURN_IF_ERROR(LoadInto(st, &out, job_id));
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
  STORE_ASSIGN_OR_RETURN(const int64_t seq, Impl::JobSeq(lease.conn(), job_id));
  STORE_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(kSql));
  st.Bind(1, seq);
  std::vector<DigestConflict> out;
  for (;;) {
    STORE_ASSIGN_OR_RETURN(const bool row, st.Step());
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
  if (dest_path.empty()) return absl::InvalidArgumentError("dest_path: empty");
  std::error_code ec;
  if (fs::exists(dest_path, ec) && fs::equivalent(dest_path, impl_->path_, ec)) {
    return absl::InvalidArgumentError("dest_path: is the live database");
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
    STORE_ASSIGN_OR_RETURN(
        std::unique_ptr<Conn> dest,
        Conn::Open(tmp, SQLITE_OPEN_READWRITE, impl_->opts_.busy_timeout_ms));
    // The copy's journal stays in memory: no "-journal" file next to it to create or remove (a
    // crash mid-copy leaves only the temporary file, which is never linked into place).
    STORE_RETURN_IF_ERROR(dest->Exec("PRAGMA journal_mode = MEMORY"));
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
  STORE_ASSIGN_OR_RETURN(std::vector<std::string> rows,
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
      "r.digest, r.series FROM results r JOIN jobs j ON j.seq = r.job_seq "
      "WHERE (r.job_seq, r.algorithm, r.trial) > (?1, ?2, ?3) "
      "ORDER BY r.job_seq, r.algorithm, r.trial LIMIT ?4";
  static constexpr char kOne[] =
      "SELECT r.job_seq, j.id, r.algorithm, r.trial, r.outcome, r.failure_step, r.checkpoints, "
      "r.digest, r.series FROM results r JOIN jobs j ON j.seq = r.job_seq "
      "WHERE r.job_seq = ?1 AND (r.algorithm, r.trial) > (?2, ?3) "
      "ORDER BY r.algorithm, r.trial LIMIT ?4";
  int64_t seq = -1;
  if (!job_id.empty()) {
    Impl::Lease lease(impl_.get());
    STORE_ASSIGN_OR_RETURN(seq, Impl::JobSeq(lease.conn(), job_id));
  }
  ResultsCheck out;
  int64_t cursor_seq = seq, cursor_alg = -1, cursor_trial = -1;
  for (;;) {
    int64_t rows = 0;
    {
      // One chunk: one statement, so one short read transaction, on a leased connection that
      // goes back to the pool before the next chunk (queries are not starved meanwhile).
      Impl::Lease lease(impl_.get());
      STORE_ASSIGN_OR_RETURN(Stmt st, lease.conn().Prepare(seq < 0 ? kAll : kOne));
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
        ++out.blobs;
        out.bytes += static_cast<int64_t>(blob.size());
        std::string problem = RowProblem(blob, st.Int(4), st.Int(5), st.Int(6), st.U64(7));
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
  STORE_ASSIGN_OR_RETURN(const std::string integrity, IntegrityCheck());
  STORE_ASSIGN_OR_RETURN(const ResultsCheck results, VerifyResults());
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
  absl::Status s = impl_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kDelete[] =
        "DELETE FROM results WHERE job_seq = ?1 AND algorithm = ?2 AND trial = ?3";
    static constexpr char kState[] =
        "UPDATE jobs SET state = 'RUNNING', error = '', update_time_ms = ?2 WHERE seq = ?1";
    deleted = 0;
    STORE_ASSIGN_OR_RETURN(const int64_t seq, Impl::JobSeq(c, job_id));
    for (const auto& [algorithm, trial] : trials) {
      STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kDelete));
      st.Bind(1, seq).Bind(2, int64_t{algorithm}).Bind(3, trial);
      STORE_RETURN_IF_ERROR(st.Run());
      deleted += sqlite3_changes(c.db());
    }
    STORE_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kState));
    st.Bind(1, seq).Bind(2, NowMs());
    return st.Run();
  });
  if (!s.ok()) return s;
  return deleted;
}

}  // namespace alicebench
