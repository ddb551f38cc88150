#include "server/store_writer.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <future>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "worker/common/clock.h"
#include "worker/common/status_macros.h"

namespace alicebench {

using sqlite::Conn;
using sqlite::Stmt;

namespace {

// Checkpoints run on their own thread and connection (StoreOptions::checkpoint_frames), not in
// the writer's commits: a checkpoint ends in two fsyncs (WAL, then database), which in a commit
// stalled the writer and so the whole job (docs/storage.md, Checkpoints).
//
// A PASSIVE checkpoint never waits for the writer, so under a steady stream of commits the WAL
// may never be fully copied back, and then it never restarts from its beginning. Past
// checkpoint_frames_limit the writer pauses after its commit until a pass that started after
// the pause has finished; with no commit in between, that pass copies every frame and the next
// commit restarts the WAL. The pause is bounded: a reader holding an old snapshot can keep a
// pass from copying everything, and results must keep flowing; the writer then carries on and
// tries again after its next commit.
constexpr auto kCheckpointPauseLimit = std::chrono::seconds(2);

}  // namespace

StoreWriter::StoreWriter(std::string path, const StoreOptions& opts, std::unique_ptr<Conn> conn,
                         std::unique_ptr<Conn> checkpoint_conn)
    : path_(std::move(path)),
      opts_(opts),
      conn_(std::move(conn)),
      checkpoint_conn_(std::move(checkpoint_conn)) {
  // Replaces the writer's autocheckpoint (SQLite implements that with the same hook).
  sqlite3_wal_hook(conn_->db(), &StoreWriter::WalHook, this);
  checkpointer_ = std::thread([this] { CheckpointLoop(); });
  completer_ = std::thread([this] { CompletionLoop(); });
  writer_ = std::thread([this] { WriterLoop(); });
}

StoreWriter::~StoreWriter() { Stop(); }

int StoreWriter::WalHook(void* self, sqlite3* /*db*/, const char* /*schema*/, int frames) {
  auto* impl = static_cast<StoreWriter*>(self);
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

void StoreWriter::CheckpointLoop() {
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

void StoreWriter::PauseForCheckpoint() {
  std::unique_lock lk(ck_mu_);
  if (wal_frames_ < std::max(opts_.checkpoint_frames, opts_.checkpoint_frames_limit)) return;
  // A pass already running may have started before this commit: wait for the next one to
  // start (passes start and finish in order) and finish.
  const int64_t next = ck_started_ + 1;
  ck_wanted_ = true;
  ck_cv_.notify_one();
  ck_done_cv_.wait_for(lk, kCheckpointPauseLimit, [&] { return ck_passes_ >= next; });
}

void StoreWriter::Stop() {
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
}

void StoreWriter::Complete(std::function<void(absl::Status)> done, absl::Status s, bool deferred) {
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

void StoreWriter::CompletionLoop() {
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

void StoreWriter::Enqueue(WriteOp op) {
  std::unique_lock lk(q_mu_);
  if (stop_) {
    lk.unlock();
    Complete(std::move(op.done), absl::FailedPreconditionError("store: closing"), op.deferred);
    return;
  }
  space_cv_.wait(
      lk, [&] { return queued_bytes_ == 0 || queued_bytes_ + op.bytes <= opts_.max_queued_bytes; });
  queued_bytes_ += op.bytes;
  queue_.push_back(std::move(op));
  lk.unlock();
  q_cv_.notify_one();
}

absl::Status StoreWriter::RunWrite(std::function<absl::Status(sqlite::Conn&)> fn, bool full_sync) {
  std::promise<absl::Status> p;
  std::future<absl::Status> f = p.get_future();
  WriteOp op;
  op.fn = std::move(fn);
  op.fn_full_sync = full_sync;
  op.done = [&p](absl::Status s) { p.set_value(std::move(s)); };
  Enqueue(std::move(op));
  return f.get();
}

void StoreWriter::WriterLoop() {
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
    Recycle(batch);
  }
}

std::string StoreWriter::TakeBuffer(Buffer kind) {
  std::lock_guard lk(pool_mu_);
  std::vector<std::string>& pool = pool_[static_cast<int>(kind)];
  if (pool.empty()) return std::string();
  std::string b = std::move(pool.back());
  pool.pop_back();
  pool_bytes_ -= static_cast<int64_t>(b.capacity());
  return b;
}

void StoreWriter::Recycle(std::vector<WriteOp>& batch) {
  std::lock_guard lk(pool_mu_);
  for (WriteOp& op : batch) {
    for (EncodedResult& e : op.results) {
      for (Buffer kind : {Buffer::kTrialBlob, Buffer::kComparatorBlob}) {
        std::string& b = kind == Buffer::kTrialBlob ? e.blob : e.comparator;
        const int64_t capacity = static_cast<int64_t>(b.capacity());
        // Short strings live inside the object: nothing to keep.
        if (capacity <= static_cast<int64_t>(std::string().capacity())) continue;
        if (pool_bytes_ + capacity > kMaxPooledBytes) return;
        pool_bytes_ += capacity;
        pool_[static_cast<int>(kind)].push_back(std::move(b));
      }
    }
  }
}

void StoreWriter::RunBatch(std::vector<WriteOp>& batch) {
  Conn& c = *conn_;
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

absl::StatusOr<int64_t> JobSeq(Conn& c, const std::string& job_id) {
  static constexpr char kSql[] = "SELECT seq FROM jobs WHERE id = ?1";
  AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
  st.Bind(1, job_id);
  AB_ASSIGN_OR_RETURN(const bool row, st.Step());
  if (!row) return absl::NotFoundError(absl::StrCat("job ", job_id, ": not found"));
  return st.Int(0);
}

absl::StatusOr<int64_t> StoreWriter::WriterJobSeq(Conn& c, const std::string& job_id) {
  auto it = job_seq_cache_.find(job_id);
  if (it != job_seq_cache_.end()) return it->second;
  AB_ASSIGN_OR_RETURN(const int64_t seq, JobSeq(c, job_id));
  job_seq_cache_.emplace(job_id, seq);
  return seq;
}

absl::Status StoreWriter::ApplyResults(Conn& c, const WriteOp& op) {
  static constexpr char kInsert[] =
      "INSERT INTO results (job_seq, algorithm, trial, outcome, failure_step, checkpoints, "
      "final_cost, final_comparator_cost, final_x_norm2, digest, series, comparator) "
      "VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12) "
      "ON CONFLICT (job_seq, algorithm, trial) DO NOTHING";
  // Once per (job, trial, comparator): the first arm stores it, the others find it.
  static constexpr char kComparator[] =
      "INSERT INTO comparators (job_seq, trial, comparator, series) VALUES (?1, ?2, ?3, ?4) "
      "ON CONFLICT (job_seq, trial, comparator) DO NOTHING";
  static constexpr char kStoredComparator[] =
      "SELECT series FROM comparators WHERE job_seq = ?1 AND trial = ?2 AND comparator = ?3";
  static constexpr char kStored[] =
      "SELECT digest FROM results WHERE job_seq = ?1 AND algorithm = ?2 AND trial = ?3";
  static constexpr char kConflict[] =
      "INSERT INTO digest_conflicts (job_seq, algorithm, trial, stored_digest, new_digest, "
      "time_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6)";
  static constexpr char kMark[] =
      "UPDATE jobs SET nondeterministic = 1, update_time_ms = ?2 WHERE seq = ?1";
  AB_ASSIGN_OR_RETURN(const int64_t seq, WriterJobSeq(c, op.job_id));
  for (const EncodedResult& e : op.results) {
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kInsert));
      st.Bind(1, seq).Bind(2, int64_t{e.algorithm}).Bind(3, e.trial).Bind(4, int64_t{e.outcome});
      st.Bind(5, e.failure_step).Bind(6, e.checkpoints);
      st.Bind(7, e.final_cost).Bind(8, e.final_comparator_cost).Bind(9, e.final_x_norm2);
      st.BindU64(10, e.digest).BindBlobStatic(11, e.blob);
      if (e.comparator.empty()) {
        st.BindNull(12);
      } else {
        st.BindU64(12, e.comparator_key);
      }
      AB_RETURN_IF_ERROR(st.Run());
    }
    if (sqlite3_changes(c.db()) > 0) {
      if (e.comparator.empty()) continue;
      {
        AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kComparator));
        st.Bind(1, seq).Bind(2, e.trial).BindU64(3, e.comparator_key);
        st.BindBlobStatic(4, e.comparator);
        AB_RETURN_IF_ERROR(st.Run());
      }
      if (sqlite3_changes(c.db()) > 0) continue;
      // Stored already (by another arm, another task, before a restart): the encoding is
      // deterministic, so the same series has the same bytes. Other bytes under the same key
      // (its checksum) are damage in the stored row: refused, never stored beside it.
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kStoredComparator));
      st.Bind(1, seq).Bind(2, e.trial).BindU64(3, e.comparator_key);
      AB_ASSIGN_OR_RETURN(const bool row, st.Step());
      if (!row || st.Blob(0) != e.comparator) {
        return absl::DataLossError(absl::StrFormat(
            "store: job %s trial %d: the stored comparator %016x differs from the one of "
            "algorithm %d (a damaged store: admin check, then admin repair)",
            op.job_id, e.trial, e.comparator_key, e.algorithm));
      }
      continue;
    }
    // Re-delivered: the first stored result stands; a different digest is recorded.
    uint64_t stored = 0;
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kStored));
      st.Bind(1, seq).Bind(2, int64_t{e.algorithm}).Bind(3, e.trial);
      AB_ASSIGN_OR_RETURN(const bool row, st.Step());
      if (!row) return absl::InternalError("store: conflicting result row vanished");
      stored = st.U64(0);
    }
    if (stored == e.digest) continue;
    const int64_t now = NowMs();
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kConflict));
      st.Bind(1, seq).Bind(2, int64_t{e.algorithm}).Bind(3, e.trial);
      st.BindU64(4, stored).BindU64(5, e.digest).Bind(6, now);
      AB_RETURN_IF_ERROR(st.Run());
    }
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kMark));
    st.Bind(1, seq).Bind(2, now);
    AB_RETURN_IF_ERROR(st.Run());
  }
  return absl::OkStatus();
}

}  // namespace alicebench
