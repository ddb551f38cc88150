// The store's one writer (server/store.h, Threading): the only read-write connection, the
// queue of writes it batches into BEGIN IMMEDIATE transactions (group commit, backpressure),
// the completion thread that runs callbacks in commit order, and the checkpointer thread that
// copies the WAL back off the writer's path (docs/storage.md). Internal to the store:
// server/store.cc builds the WriteOps.
#ifndef ALICEBENCH_SERVER_STORE_WRITER_H_
#define ALICEBENCH_SERVER_STORE_WRITER_H_

#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/sqlite.h"
#include "server/store.h"

namespace alicebench {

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
  // The comparator blob stored apart (EncodeTrialSeries) and its key; empty when the blob
  // holds its comparator.
  std::string comparator;
  uint64_t comparator_key = 0;
};

// One unit of work for the writer thread: a job write (`fn`), a results batch, or a barrier
// (neither).
struct WriteOp {
  std::function<absl::Status(sqlite::Conn&)> fn;
  bool fn_full_sync = true;  // fn's commit gets synchronous=FULL (Store::Durability)
  std::string job_id;
  std::vector<EncodedResult> results;
  int64_t bytes = 0;
  std::function<void(absl::Status)> done;
  // true: `done` runs on the completion thread, in commit order (user callbacks, Flush);
  // false: the writer calls it directly (it only fulfils a promise).
  bool deferred = false;
};

// The seq (primary key) of job `job_id`; NotFound("job <id>: not found").
absl::StatusOr<int64_t> JobSeq(sqlite::Conn& c, const std::string& job_id);

class StoreWriter {
 public:
  // `conn`: the read-write connection, its schema current; `checkpoint_conn`: a second
  // read-write connection for the checkpointer alone. Starts the writer, completion and
  // checkpointer threads.
  StoreWriter(std::string path, const StoreOptions& opts, std::unique_ptr<sqlite::Conn> conn,
              std::unique_ptr<sqlite::Conn> checkpoint_conn);
  // Stop(), then closes the writer connection.
  ~StoreWriter();
  StoreWriter(const StoreWriter&) = delete;
  StoreWriter& operator=(const StoreWriter&) = delete;

  // Commits everything queued, stops the checkpointer, runs every pending callback and stops
  // the threads; the writer connection stays open (the store closes its readers first, so the
  // writer's is the last connection, whose close checkpoints and removes the WAL). Idempotent.
  void Stop();

  // Queues `op`; blocks while more than StoreOptions::max_queued_bytes wait (one op is always
  // admitted when nothing is queued). After Stop, completes it with FailedPrecondition.
  void Enqueue(WriteOp op);
  // Runs `fn` on the writer thread, in a savepoint of the next batch's transaction, and returns
  // its status once that is committed. full_sync: the commit gets synchronous=FULL
  // (Store::Durability).
  absl::Status RunWrite(std::function<absl::Status(sqlite::Conn&)> fn, bool full_sync = true);
  // Runs done(s) now (deferred = false) or on the completion thread after everything queued
  // there before it.
  void Complete(std::function<void(absl::Status)> done, absl::Status s, bool deferred);
  // Writer thread only (inside a WriteOp's fn): forgets the cached seq of a deleted job.
  void ForgetJob(const std::string& job_id) { job_seq_cache_.erase(job_id); }
  // What a pooled buffer held: trial blobs and comparator blobs differ in size by 4x or more,
  // so each kind is reused for its own.
  enum class Buffer { kTrialBlob = 0, kComparatorBlob = 1 };
  // A buffer for an encoded blob: one the writer has stored and given back (its capacity, and
  // so its already faulted-in pages, reused), or a new one. Any thread.
  std::string TakeBuffer(Buffer kind);

  // The pool keeps at most this many bytes of buffer capacity: what a few batches of 16
  // trials of 100 000 checkpoints in flight need, and little beside the 256 MiB the queue
  // may hold (docs/storage.md, Storage cost).
  static constexpr int64_t kMaxPooledBytes = int64_t{64} << 20;

 private:
  void WriterLoop();
  void RunBatch(std::vector<WriteOp>& batch);
  // Gives the blob buffers of a finished batch back to the pool (up to kMaxPooledBytes).
  void Recycle(std::vector<WriteOp>& batch);
  absl::Status ApplyResults(sqlite::Conn& c, const WriteOp& op);
  absl::StatusOr<int64_t> WriterJobSeq(sqlite::Conn& c, const std::string& job_id);
  void CompletionLoop();
  // sqlite3_wal_hook on the writer connection: runs in the writer thread after each commit.
  static int WalHook(void* self, sqlite3* db, const char* schema, int frames);
  void CheckpointLoop();
  // Writer thread, after a commit: past checkpoint_frames_limit, waits for a full pass.
  void PauseForCheckpoint();

  const std::string path_;
  const StoreOptions opts_;
  std::unique_ptr<sqlite::Conn> conn_;

  std::mutex q_mu_;
  std::condition_variable q_cv_;      // work arrived / stop
  std::condition_variable space_cv_;  // queued bytes went down
  std::deque<WriteOp> queue_ ABSL_GUARDED_BY(q_mu_);
  int64_t queued_bytes_ ABSL_GUARDED_BY(q_mu_) = 0;
  bool stop_ ABSL_GUARDED_BY(q_mu_) = false;
  std::thread writer_;

  // Callbacks run here, not on the writer: a callback that blocks (say, on a lock whose holder
  // waits for a store write) cannot stall the writer.
  std::mutex c_mu_;
  std::condition_variable c_cv_;
  std::deque<std::pair<std::function<void(absl::Status)>, absl::Status>> completions_
      ABSL_GUARDED_BY(c_mu_);
  bool c_stop_ ABSL_GUARDED_BY(c_mu_) = false;
  std::thread completer_;

  std::unique_ptr<sqlite::Conn> checkpoint_conn_;  // the checkpointer thread's only
  std::mutex ck_mu_;
  std::condition_variable ck_cv_;               // a checkpoint is wanted / stop
  std::condition_variable ck_done_cv_;          // a pass finished
  int wal_frames_ ABSL_GUARDED_BY(ck_mu_) = 0;  // frames in the WAL after the last commit
  bool ck_wanted_ ABSL_GUARDED_BY(ck_mu_) = false;
  bool ck_stop_ ABSL_GUARDED_BY(ck_mu_) = false;
  int64_t ck_started_ ABSL_GUARDED_BY(ck_mu_) = 0;  // passes started
  int64_t ck_passes_ ABSL_GUARDED_BY(ck_mu_) = 0;   // passes finished
  std::thread checkpointer_;

  // Blob buffers given back by the writer (TakeBuffer): encoding into fresh memory costs more
  // in page faults than the encoding itself on the build machine (docs/storage.md).
  std::mutex pool_mu_;
  std::vector<std::string> pool_[2] ABSL_GUARDED_BY(pool_mu_);  // by Buffer
  int64_t pool_bytes_ ABSL_GUARDED_BY(pool_mu_) = 0;

  // Writer thread only.
  std::unordered_map<std::string, int64_t> job_seq_cache_;
  bool sync_full_ = false;  // the writer connection's current synchronous setting
};

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_STORE_WRITER_H_
