// The durable state of the service: jobs (spec, lifecycle) and per-trial result series, in one
// SQLite file. See docs/storage.md for the schema, the blob encoding and the durability
// guarantees.
//
// Threading: every method is thread-safe. All writes (jobs and results) go through ONE writer
// thread that owns the only read-write connection and batches queued work into BEGIN IMMEDIATE
// transactions; queries use a small pool of read-only connections (WAL readers never block the
// writer and see only committed data).
#ifndef ALICEBENCH_SERVER_STORE_H_
#define ALICEBENCH_SERVER_STORE_H_

#include <cstdint>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/trial_codec.h"
#include "worker/model/trial.h"

namespace alicebench {

namespace sqlite {
class Conn;
}

// Job lifecycle states (the API adapter maps them to v1::Job::State). The jobs.state column
// holds each state's name, JobStateName: the file format does not depend on this enum's values.
enum class JobState { kQueued, kRunning, kSucceeded, kFailed, kCancelled };
// "QUEUED", "RUNNING", "SUCCEEDED", "FAILED", "CANCELLED" (as stored); nullptr for a value
// outside the enum.
const char* JobStateName(JobState state);
// The state whose name is `name`, or nullopt.
std::optional<JobState> JobStateFromName(std::string_view name);
bool IsTerminal(JobState state);  // SUCCEEDED, FAILED, CANCELLED

// The most bytes of a job id and of one stored label ("key=value").
inline constexpr size_t kMaxJobIdBytes = 128;
inline constexpr size_t kMaxStoredLabelBytes = 128;

// "<prefix>-<16 hex>" from one seeded generator for the whole server (job and run ids).
std::string NewRandomId(const char* prefix);
// A new job id, "job-<16 hex>" (random): what CreateJob assigns to a job without one.
std::string NewJobId();

struct JobRecord {
  std::string id;          // CreateJob assigns NewJobId() when empty
  std::string request_id;  // client idempotency key; empty = none
  std::string name;
  // User labels, in the caller's order. Each is 1..kMaxStoredLabelBytes bytes, printable, and
  // contains no ',' (they are stored comma-joined); CreateJob rejects others.
  std::vector<std::string> labels;
  std::string spec_bytes;  // canonical ExperimentSpec bytes
  uint64_t spec_hash = 0;  // decides whether a reused request_id is the same request
  std::string code_version;
  JobState state = JobState::kQueued;
  std::string error;  // set with FAILED (or CANCELLED); empty otherwise
  int64_t create_time_ms = 0;  // CreateJob sets both to now (Unix ms) when 0
  int64_t update_time_ms = 0;
  int64_t trials_total = 0;  // trials x algorithms the job will produce
  bool nondeterministic = false;  // a re-delivered result had a different digest
};

struct JobPage {
  std::vector<JobRecord> jobs;
  std::string next_page_token;  // empty on the last page
  // tokens_after[i] continues the listing after jobs[i] (same filter): a caller that sends only
  // a prefix of the page (a byte budget, AIP-158's short page) hands out tokens_after[k - 1].
  std::vector<std::string> tokens_after;
};

// What ListJobs lists: filters (each applies when non-empty), the page, and a byte budget.
struct JobQuery {
  std::optional<JobState> state;
  std::string label;      // "key=value": jobs with that label
  std::string label_key;  // "key": jobs with a label of that key, whatever its value
  int page_size = 0;      // 0: kDefaultPageSize; clamped to kMaxPageSize; negative is refused
  std::string page_token;
  // > 0: the page stops after the row that brings the rows' name, labels and (with
  // count_spec_bytes) spec bytes past this many bytes (always at least one row), so one call
  // never reads more than about this much beyond one row.
  int64_t max_bytes = 0;
  bool count_spec_bytes = true;
};

// One row of ListTrials: what a table of trials shows, read without decoding the series.
struct TrialSummary {
  int algorithm = 0;
  int64_t trial = 0;  // the trial index, which is also the seed of its random streams
  Outcome outcome = Outcome::kOk;
  int64_t failure_step = -1;
  int64_t checkpoints = 0;  // length of each series
  // The last checkpoint's values (NaN when the series are empty).
  double final_cost = 0.0;
  double final_comparator_cost = 0.0;
  double final_x_norm2 = 0.0;
  uint64_t digest = 0;
  // Empty, or what is wrong with the stored row (it is a DamagedTrial; the other fields are
  // then the row's columns as stored, not to be trusted).
  std::string problem;
};

struct TrialPage {
  std::vector<TrialSummary> trials;
  std::string next_page_token;
};

// The engine's time for one task: trials [first_trial, first_trial + trials) of one algorithm,
// run by RunBlock on one thread (server/job_manager.cc measures it). A measurement, not a
// result: it differs from run to run, and a block run again replaces it.
struct TaskTime {
  int algorithm = 0;
  int64_t first_trial = 0;
  int64_t trials = 0;   // the trials the task ran: fewer than its block's when it was stopped
  int64_t cpu_ns = 0;   // CPU time of the task's thread (CLOCK_THREAD_CPUTIME_ID)
  int64_t wall_ns = 0;  // elapsed time (steady clock)
};

// A stored result that failed verification: its blob does not decode (checksum, length,
// structure), or the row's own columns (digest, outcome, failure step, checkpoint count)
// disagree with the blob's header. The trial is a function of (spec, algorithm, index), so
// recomputing it (Store::ReopenForRepair, then the job's tasks) restores it exactly.
struct DamagedTrial {
  std::string job_id;
  int algorithm = 0;
  int64_t trial = 0;
  std::string problem;  // e.g. "trial blob: checksum mismatch"
};

// What Store::VerifyResults read and found.
struct ResultsCheck {
  int64_t blobs = 0;  // result rows verified
  int64_t bytes = 0;  // their blob bytes
  int64_t damaged_total = 0;  // may exceed damaged.size() (kMaxReportedDamage)
  std::vector<DamagedTrial> damaged;  // in (job, algorithm, trial) order
};

// At most this many damaged trials are listed by VerifyResults (the rest are only counted): a
// file damaged throughout must still give an answer that fits one RPC and one terminal.
inline constexpr int64_t kMaxReportedDamage = 10000;

// Whether PutResults recomputes each result's digest (StoreOptions::verify_digests).
enum class DigestCheck {
  kVerify,  // results from anywhere (a remote worker, a file): recomputed and compared
  // Results whose digest this process computed from the very structs passed (RunBlock's, in
  // JobManager::RunTask): recomputing it would repeat the same arithmetic on the same bits.
  kTrusted,
};

struct StoreOptions {
  // Read-only connections for queries (each query holds one for its duration).
  int read_connections = 4;
  // How long a connection waits on a lock held by ANOTHER process (e.g. the sqlite3 shell or a
  // second server by mistake) before failing with Unavailable.
  int busy_timeout_ms = 5000;
  // Results batches: the writer commits at most this many queued trials in one transaction
  // (bounds the latency of one commit; many small PutResults calls still share a commit).
  int max_batch_trials = 512;
  // false (default): results commits use synchronous=NORMAL (durable against a process crash,
  // kill -9 included; a power loss may roll back the last results commits, which a resumed job
  // simply recomputes). true: synchronous=FULL for results too. Job rows and state changes are
  // always committed with synchronous=FULL. See docs/storage.md.
  bool sync_results = false;
  // Check each TrialResult's digest against ComputeDigest() in PutResults (InvalidArgument
  // "results[i].digest: ..." when it differs), so a corrupted series is never stored as valid.
  // Calls with DigestCheck::kTrusted skip it.
  bool verify_digests = true;
  // PutResults blocks its caller while more than this many encoded bytes wait for the writer
  // (backpressure: producers cannot outrun the disk without bound). One call is always admitted
  // when nothing is queued, whatever its size.
  int64_t max_queued_bytes = int64_t{256} << 20;
  // Memory-map the file for the read connections (bytes; 0 = off): it makes LoadResults of
  // large jobs much cheaper.
  int64_t mmap_size = int64_t{1} << 32;
  // WAL checkpoints run on a thread of their own, off the writer (docs/storage.md): woken when
  // a commit leaves at least checkpoint_frames frames in the WAL (4 MiB at 16 kB pages). Small
  // passes keep what the last connection's close must still copy small (docs/storage.md has
  // the measurements). Past checkpoint_frames_limit frames the writer pauses after its commit (at
  // most 2 s) until a pass has copied every frame, so the WAL restarts: this bounds the WAL file
  // under a steady stream of commits.
  int checkpoint_frames = 256;
  int checkpoint_frames_limit = 16000;
  // ListTrials verifies every blob of its page (Store::VerifyResults' check), which reads the
  // blobs: a page ends early (a short page, with its next_page_token) once it has verified this
  // many bytes (docs/storage.md: tens of milliseconds of checksum), while a page of 1000 trials
  // of 100000 checkpoints (the spec's cap) would otherwise read ~4 GB.
  int64_t list_trials_verify_bytes = int64_t{64} << 20;
  // Testing only: PRAGMA max_page_count of the writer connection (0 = SQLite's default), so a
  // test can make the database "full" (SQLITE_FULL, ResourceExhausted) without filling a disk;
  // Store::SetMaxPageCountForTesting changes it on an open store.
  int64_t max_page_count = 0;
  // When Open runs PRAGMA quick_check, which reads every page (O(size): bench/store_bench.cc
  // measures it on a multi-GB file). kAfterUncleanShutdown: only when the previous session did
  // not close the store (its WAL file is still there); `alicebench admin check` runs the full
  // integrity_check on demand. kAlways: at every Open.
  enum class QuickCheck { kAfterUncleanShutdown, kAlways };
  QuickCheck quick_check = QuickCheck::kAfterUncleanShutdown;
};

class Store {
 public:
  // Opens (creating if absent) the database at `path` and migrates it to the current schema.
  // Errors: FailedPrecondition when the file's schema (PRAGMA user_version) is NEWER than this
  // binary's; DataLoss when it is not a database or PRAGMA quick_check (run after an unclean
  // shutdown, StoreOptions::quick_check) is not "ok", and when
  // the file exists but is empty (0 bytes) and this call did not create it: SQLite would take
  // it for a new database, but a store is never empty once opened, so an empty file is a
  // truncated store or a mistake, not something to initialise silently.
  // Unavailable/Internal for I/O errors. Each names the path.
  static absl::StatusOr<std::unique_ptr<Store>> Open(const std::string& path,
                                                      StoreOptions opts = {});
  // Drains everything queued (as Flush), then closes every connection.
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  // The schema version this binary writes (PRAGMA user_version).
  static int SchemaVersion();
  // Open ran PRAGMA quick_check: the previous session ended uncleanly, or kAlways.
  bool QuickCheckedAtOpen() const;

  // ---- Jobs. Every write is durable when it returns.

  // Inserts `job` (QUEUED unless job.state says otherwise) and returns the stored row.
  // Idempotent on request_id: the same request_id with the same spec_hash returns the existing
  // row unchanged; with a different spec_hash, InvalidArgument("request_id: reused with a
  // different spec"). AlreadyExists when `id` is taken; InvalidArgument for a bad label/state.
  absl::StatusOr<JobRecord> CreateJob(const JobRecord& job);
  absl::StatusOr<JobRecord> GetJob(const std::string& id);  // NotFound("job <id>: not found")
  // Jobs newest first (creation order, stable under concurrent inserts). `state` (when set) and
  // `label` (when non-empty) filter. page_size 0 means kDefaultPageSize, larger than kMaxPageSize
  // is clamped, negative is InvalidArgument("page_size: ..."). page_token is opaque and bound to
  // the filter: a token from another filter or a garbled one is InvalidArgument("page_token:
  // ...") (AIP-158).
  absl::StatusOr<JobPage> ListJobs(std::optional<JobState> state, const std::string& label,
                                   int page_size, const std::string& page_token);
  // The same with every filter and the byte budget of JobQuery. A label_key filter gives
  // tokens of its own (a token of another filter is refused as above).
  absl::StatusOr<JobPage> ListJobs(const JobQuery& query);
  // Deletes a finished job (SUCCEEDED, FAILED or CANCELLED) with its labels, results, digest
  // conflicts and task times, in one transaction. NotFound("job <id>: not found");
  // FailedPrecondition when the stored state is QUEUED or RUNNING. The caller (JobManager)
  // makes sure no task of the job is still running.
  absl::Status DeleteJob(const std::string& id);
  // Testing only: PRAGMA max_page_count on the writer connection (see StoreOptions), through
  // the writer's queue: room for `extra_pages` more pages than the file has now, so a test can
  // fill the database at a chosen moment; negative restores SQLite's default maximum.
  absl::Status SetMaxPageCountForTesting(int64_t extra_pages);
  // How a job write is committed (docs/storage.md, Durability).
  enum class Durability {
    // synchronous=FULL: the WAL is fsynced before the call returns; survives a power loss.
    kPowerLoss,
    // synchronous=NORMAL, as results: survives a crash of the process (kill -9). A power loss
    // may roll it back, and then every later commit with it (the WAL is replayed as a prefix).
    kProcessCrash,
  };
  // Sets state (and error; cleared when empty) and update_time_ms. NotFound if absent.
  absl::Status SetJobState(const std::string& id, JobState state, const std::string& error = "",
                           Durability durability = Durability::kPowerLoss);
  // Sets trials_total (e.g. once the spec has been expanded). NotFound if absent.
  absl::Status SetTrialsTotal(const std::string& id, int64_t trials_total);
  // QUEUED or RUNNING jobs, oldest first: what a restarted server must resume.
  absl::StatusOr<std::vector<JobRecord>> ListUnfinishedJobs();

  // ---- Results.

  // Queues `results` for the writer thread and returns at once. The future becomes ready when
  // the batch holding them is COMMITTED (durable as StoreOptions::sync_results says), or with
  // the error that stopped them: NotFound (no such job), InvalidArgument (series of unequal
  // length, negative algorithm/trial, a digest that does not match its series). One call is
  // atomic: all of its results are stored or none. Rows are keyed (job, algorithm, trial) and
  // written idempotently: a result already present is skipped; if its digest differs from the
  // stored one, the stored row is kept, the job is marked nondeterministic and the conflict is
  // recorded (the future is still OK). Each arm's comparator series is stored once per
  // (job, trial) and distinct comparator (docs/storage.md, Comparators): a comparators row the
  // trial already has with the same key but other bytes (damage in the store) fails the call
  // with DataLoss naming the trial, and nothing of it is stored.
  std::future<absl::Status> PutResults(const std::string& job_id,
                                       std::vector<TrialResult> results);
  // Same, calling `done` instead of fulfilling a future. `done` always runs on the store's
  // completion thread (never inside this call, never on the writer), one callback at a time in
  // commit order; it may take the caller's locks and call any Store method except Flush (which
  // waits for that thread). A slow callback delays later callbacks, not commits. `results` are
  // only read, and only during the call (they are encoded before it returns): the caller keeps
  // them.
  // `check`: kTrusted skips the digest check (DigestCheck); PutResults always verifies.
  void PutResultsAsync(const std::string& job_id, const std::vector<TrialResult>& results,
                       std::function<void(absl::Status)> done,
                       DigestCheck check = DigestCheck::kVerify);
  // Waits until everything queued before this call is committed (or failed) and every
  // PutResultsAsync callback for it has returned.
  absl::Status Flush();

  // Every result of the job, ordered by (algorithm, trial). An unknown job gives NotFound; a
  // known job without results gives an empty vector. DataLoss if a stored blob is corrupt.
  absl::StatusOr<std::vector<TrialResult>> LoadResults(const std::string& job_id);
  absl::StatusOr<std::vector<TrialResult>> LoadResults(const std::string& job_id, int algorithm);
  // The same (algorithm < 0: every algorithm) filling only `fields`, TrialField bits of
  // server/trial_codec.h; the other series are left empty (and r.digest then describes the full
  // stored result, not the partial one). A curve needs one or two series: skipping the rest cuts
  // the memory written per trial from 88 to 8-16 bytes per checkpoint, which is most of the
  // cost of a large load (docs/storage.md, Performance).
  absl::StatusOr<std::vector<TrialResult>> LoadResults(const std::string& job_id, int algorithm,
                                                       uint32_t fields);
  // The same, but a stored blob that does not decode is skipped and listed in *damaged
  // (appended, in (algorithm, trial) order) instead of failing the whole load: one damaged
  // trial must not make the rest of a job unreadable.
  absl::StatusOr<std::vector<TrialResult>> LoadResults(const std::string& job_id, int algorithm,
                                                       uint32_t fields,
                                                       std::vector<DamagedTrial>* damaged);
  // algorithm -> number of stored trials (algorithms without results are absent).
  absl::StatusOr<std::map<int, int64_t>> CountResults(const std::string& job_id);
  // Sorted trial indices stored for (job, algorithm): what a resumed job need not run again.
  absl::StatusOr<std::vector<int64_t>> DoneTrials(const std::string& job_id, int algorithm);
  // Trials ordered by (algorithm, trial); algorithm < 0 means every algorithm. Paging as
  // ListJobs (the token is bound to job_id and the algorithm filter). Every row's blob is
  // verified as VerifyResults does; a damaged one has TrialSummary::problem set. A page ends
  // early past StoreOptions::list_trials_verify_bytes of blobs (its token continues the list).
  absl::StatusOr<TrialPage> ListTrials(const std::string& job_id, int algorithm, int page_size,
                                       const std::string& page_token);
  // NotFound("job <id> algorithm <a> trial <t>: not found") when absent.
  absl::StatusOr<TrialResult> GetTrial(const std::string& job_id, int algorithm, int64_t trial);

  // ---- Task times (the speed tier of a regression comparison, docs/regress.md).

  // Queues `time` for the writer thread, like PutResultsAsync, and returns at once; `done` runs
  // on the completion thread once it is committed, with synchronous=NORMAL like results (a
  // power loss may drop the last ones: the comparison then leaves those blocks out). The row
  // of (job, time.algorithm, time.first_trial) is replaced when present. InvalidArgument naming
  // the field ("time.trials") for a negative algorithm, first trial or time, or trials <= 0;
  // NotFound for an unknown job.
  void PutTaskTimeAsync(const std::string& job_id, const TaskTime& time,
                        std::function<void(absl::Status)> done);
  // The job's stored times of `algorithm`, ordered by first_trial; empty when it has none (a
  // job stored before times were kept). NotFound for an unknown job.
  absl::StatusOr<std::vector<TaskTime>> LoadTaskTimes(const std::string& job_id, int algorithm);

  // Digest conflicts recorded for the job (re-delivered results whose digest differed).
  struct DigestConflict {
    int algorithm = 0;
    int64_t trial = 0;
    uint64_t stored_digest = 0;
    uint64_t new_digest = 0;
    int64_t time_ms = 0;
  };
  absl::StatusOr<std::vector<DigestConflict>> ListDigestConflicts(const std::string& job_id);

  // ---- Retention (docs/regress.md, Retention): compacted jobs.
  //
  // A compacted job keeps its jobs row, every results row's columns (ListTrials' summaries and
  // the digests) and what `JobCompaction` holds; its series blobs are emptied (zero bytes).
  // Its comparators rows go with the series. LoadResults and GetTrial of a compacted job are
  // FailedPrecondition (it says the job is
  // compacted); ListTrials lists its rows without verifying a blob (there is none), and
  // VerifyResults leaves its rows out (their compacted blobs carry checksums of their own,
  // checked on every decode).

  // The compacted forms of a job (server/compacted.h encodes them; stored as given).
  struct JobCompaction {
    struct Curve {
      int algorithm = 0;
      std::string metric;  // MetricName
      std::string blob;
    };
    struct Cell {
      int algorithm = 0;
      int64_t step = 0;
      std::string blob;
    };
    std::vector<Curve> curves;
    std::vector<Cell> cells;
  };
  struct CompactionInfo {
    int64_t time_ms = 0;
    int64_t bytes_before = 0;  // JobBytes just before the compaction
    int64_t bytes_after = 0;   // and just after it
  };
  // The bytes a job's rows hold: each results row's series blob plus kResultRowBytes for its
  // other columns, its comparators' blobs, and the blobs of its compaction. NotFound for an
  // unknown job.
  absl::StatusOr<int64_t> JobBytes(const std::string& job_id);
  // How the job was compacted, or nullopt when it is whole. NotFound for an unknown job.
  absl::StatusOr<std::optional<CompactionInfo>> GetCompaction(const std::string& job_id);
  // Compacts a SUCCEEDED job in ONE transaction of the writer (synchronous=FULL): stores
  // `compaction`, empties every series blob of the job and marks it compacted, so a crash at
  // any moment leaves it either whole or fully compacted. FailedPrecondition when the job is
  // not SUCCEEDED; a job already compacted is left as it is (its CompactionInfo is returned and
  // *compacted is false). NotFound for an unknown job.
  absl::StatusOr<CompactionInfo> CompactJob(const std::string& job_id,
                                            const JobCompaction& compaction,
                                            bool* compacted = nullptr);
  // The stored blobs of a compacted job; NotFound when there is none of that key.
  absl::StatusOr<std::string> CompactedCurve(const std::string& job_id, int algorithm,
                                             const std::string& metric);
  absl::StatusOr<std::string> CompactedCell(const std::string& job_id, int algorithm, int64_t step);
  // Every results row of (job, algorithm), ordered by trial, as stored (nothing verified, the
  // blob not read): what a compacted job's cell is rebuilt from.
  absl::StatusOr<std::vector<TrialSummary>> ResultRows(const std::string& job_id, int algorithm);
  // Gives the database file's free pages back to the file system (PRAGMA incremental_vacuum;
  // a file made before auto_vacuum = INCREMENTAL was set has no free-page map, and keeps its
  // free pages for later writes instead). Returns the bytes the file shrank by.
  absl::StatusOr<int64_t> ReclaimFreePages();
  // page_count x page_size, and the free pages' bytes in it.
  struct FileBytes {
    int64_t total = 0;
    int64_t free = 0;
  };
  absl::StatusOr<FileBytes> DatabaseBytes();
  // JobBytes' estimate of a results row's columns other than its blob: eight integers and reals
  // of at most 9 bytes each in SQLite's record format, the record header and the b-tree cell.
  static constexpr int64_t kResultRowBytes = 96;

  // ---- Sibling tables (server/regress_store.h): their own queries over these connections.

  // Runs `fn` on the writer thread, in a savepoint of the next batch's transaction (as the job
  // writes above), and returns its status once that is committed with `durability`.
  absl::Status RunWrite(std::function<absl::Status(sqlite::Conn&)> fn,
                        Durability durability = Durability::kPowerLoss);
  // Runs `fn` on a read-only connection of the pool (committed data only).
  absl::Status RunRead(const std::function<absl::Status(sqlite::Conn&)>& fn);

  // ---- Maintenance.

  // Online backup (sqlite3_backup API) of a consistent snapshot to `dest_path`, a new file.
  // It is written to a temporary file created exclusively next to it (O_EXCL, a unique name,
  // removed again only by the call that created it) and linked into place only if dest_path
  // does not exist, so dest_path is never a partial copy and never overwritten
  // (AlreadyExists). One backup at a time per store: a second one while it runs is Aborted
  // ("a backup is running"). Writers are not blocked. Where a backup may go is the caller's
  // business (Admin.Backup confines it to ServerConfig::backup_dir).
  absl::Status Backup(const std::string& dest_path);
  // PRAGMA integrity_check (the b-trees and indexes; it reads no blob's content): "ok", or the
  // problems it lists, one per line.
  absl::StatusOr<std::string> IntegrityCheck();
  // Verifies every stored result of `job_id` (every job when empty) as a decode would: length,
  // checksum and structure of the blob, and the row's digest, outcome, failure step and
  // checkpoint count against the blob's header. Streams: rows are read kVerifyChunkRows at a
  // time, each chunk in its own short read transaction, and nothing of a blob is kept, so
  // memory stays flat and writers and checkpoints are not held back on a large file.
  // `progress`, when set, is called after each chunk with the totals so far. NotFound for an
  // unknown job; DataLoss only when SQLite itself cannot read the rows.
  absl::StatusOr<ResultsCheck> VerifyResults(
      const std::string& job_id = "",
      const std::function<void(const ResultsCheck&)>& progress = nullptr);
  // IntegrityCheck, then VerifyResults of every job: "ok", or one line per problem (SQLite's,
  // then "job J algorithm A trial T: PROBLEM" per damaged trial).
  absl::StatusOr<std::string> Check();

  // Repair: deletes the result rows of `trials` ((algorithm, trial) pairs) of the job and sets
  // it RUNNING, in one transaction, so that the job's tasks can store them again and a crash
  // in between resumes the job like any unfinished one. Returns the number of rows deleted.
  // NotFound for an unknown job. The caller (JobManager::RepairTrials) makes sure the job is
  // not running.
  absl::StatusOr<int64_t> ReopenForRepair(const std::string& job_id,
                                          const std::vector<std::pair<int, int64_t>>& trials);

  // Rows per read transaction of VerifyResults: 256 blobs of a 1000-checkpoint trial are about
  // 8 MB (docs/storage.md, Verify, has what reading them costs), so no transaction holds the WAL
  // back for long.
  static constexpr int kVerifyChunkRows = 256;

  static constexpr int kDefaultPageSize = 50;
  static constexpr int kMaxPageSize = 1000;

  class Impl;

 private:
  explicit Store(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_STORE_H_
