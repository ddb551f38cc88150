// WatchJob's streams, driven by one dispatcher thread however many are open.
//
// A stream costs no thread while it waits: the gRPC reactor (server.cc) registers itself here
// and the dispatcher decides, on every change of any job (Notify) and on a timer, which
// streams get a message. Per pass, the progress of each job that some stream is due for is
// looked up once and shared by all of that job's due streams, so the cost of a pass is one
// lookup per watched job, not one per stream. A stream has at most one write in flight;
// changes that arrive meanwhile are coalesced into the next message.
//
// What a stream sees (the semantics the thread-per-stream WatchJob had):
//   - the current progress at once;
//   - then a message when it differs from the last one sent (the rate, ETA and timestamp do
//     not count as a difference), at most once per `interval`: the dispatcher looks at a
//     stream no sooner than `interval` after its previous look, and at most kTicksPerInterval
//     times per interval in all (the looks are aligned to that grid, so that the streams of
//     one job share their lookups);
//   - the message that carries a terminal state at once, whatever the interval (a job that
//     has left the active set is looked up on the next change, not at the next tick), and
//     then the stream ends OK;
//   - UNAVAILABLE (SHUTTING_DOWN) once BeginShutdown() is called;
//   - the lookup's error when the job cannot be read (NOT_FOUND for a deleted job).
//
// Threads: every call into a Stream (Send, SendLast, End) is made by the dispatcher
// thread, never with the hub's mutex held, so a stream's operations never race each other;
// Open/WriteDone/Cancel/Notify/BeginShutdown only change state under the mutex and wake it.
// The lookups (which take JobManager's mutex) are also made without the hub's mutex, so the
// only lock order is JobManager::mu_ -> the hub's mutex (Notify is called under mu_).
//
// Lifetime: a stream is the hub's from Open() until the hub calls its SendLast() or End()
// (exactly one of the two, exactly once); after that the hub never touches it again and the
// stream may delete itself (the reactor does, in OnDone). End is called only when no write
// is in flight, so a cancelled or shut-down stream with a write in flight ends when
// that write completes (gRPC completes it, ok = false, when it cancels the call).
#ifndef ALICEBENCH_SERVER_WATCH_HUB_H_
#define ALICEBENCH_SERVER_WATCH_HUB_H_

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <thread>

#include "absl/base/thread_annotations.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "server/job_info.h"

namespace alicebench {

class WatchHub {
 public:
  // One open watch (the gRPC reactor implements it). Called by the dispatcher thread only.
  class Stream {
   public:
    virtual ~Stream() = default;
    // Starts writing `p`; the stream calls WatchHub::WriteDone(this, ok) when it completes.
    virtual void Send(const JobProgressInfo& p) = 0;
    // Writes `p` and ends the stream OK (the terminal message). The hub forgets the stream.
    virtual void SendLast(const JobProgressInfo& p) = 0;
    // Ends the stream with `s` (no write in flight). The hub forgets the stream.
    virtual void End(const absl::Status& s) = 0;
  };

  struct Options {
    // The minimum time between two looks at one stream (ServerConfig::watch_interval_ms).
    std::chrono::milliseconds interval{200};
    // Streams open at once, in all and per peer host (RESOURCE_EXHAUSTED beyond either).
    int64_t max_streams = 1;
    int64_t max_streams_per_peer = 1;
  };
  // The job's progress as a watcher sees it (state and cancel_requested set), by job id.
  using Lookup = std::function<absl::StatusOr<JobProgressInfo>(const std::string& job_id)>;
  // Whether the job is in the job manager's active set (an unfinished job of this process).
  using IsActive = std::function<bool(const std::string& job_id)>;

  // How often per interval the dispatcher looks at the streams at most (see above): a stream's
  // messages are then between `interval` and 1.25 x `interval` apart while its job changes
  // continuously, and a job with any number of streams is looked up at most this many times
  // per interval.
  static constexpr int kTicksPerInterval = 4;

  WatchHub(Options options, Lookup lookup, IsActive is_active);
  ~WatchHub();  // Stop()

  // Registers `stream` for job `job_id` from `peer` (a gRPC peer string; its host is what the
  // per-peer limit counts). ResourceExhausted (LIMIT_EXCEEDED, naming the config key) beyond a
  // limit and Unavailable (SHUTTING_DOWN) after BeginShutdown: then the stream is not
  // registered and the caller finishes it.
  absl::Status Open(const std::string& job_id, const std::string& peer, Stream* stream);
  // The stream's write completed (OnWriteDone). `ok` false: the stream is broken; it ends.
  void WriteDone(Stream* stream, bool ok);
  // The client went away (OnCancel): the stream ends as soon as no write is in flight. A
  // stream the hub has already let go of is ignored.
  void Cancel(Stream* stream);
  // Some job changed (JobManager::Touch). Cheap: bumps a counter and wakes the dispatcher.
  void Notify();
  // Every stream ends UNAVAILABLE (those with a write in flight when it completes); Open is
  // refused from now on. Idempotent.
  void BeginShutdown();
  // BeginShutdown(), then waits until every stream has ended and joins the dispatcher. Call it
  // once the gRPC server has shut down (which completes every write). Idempotent.
  void Stop();

  // The gRPC peer "ipv4:127.0.0.1:54321" -> "ipv4:127.0.0.1" ("ipv6:[::1]:5" -> "ipv6:[::1]");
  // a peer without a port (unix sockets) is kept whole.
  static std::string PeerHost(const std::string& peer);

  // For tests: streams open now.
  int64_t OpenStreams();

 private:
  struct Watch {
    std::string job_id;
    std::string peer_host;
    std::string last_key;  // the change key of the last message written ("" before the first)
    bool looked = false;   // the first look has been made
    bool writing = false;  // a Send is in flight
    bool cancelled = false;
    bool broken = false;         // a write failed
    uint64_t seen_version = 0;   // version_ at the last look
    std::chrono::steady_clock::time_point next;  // no look before this (but see IsActive)
  };

  void Loop();
  // The first tick of the look grid at or after `t`.
  std::chrono::steady_clock::time_point AlignUp(std::chrono::steady_clock::time_point t) const;
  // Drops a stream the hub lets go of; the iterator after it.
  std::map<Stream*, Watch>::iterator Forget(std::map<Stream*, Watch>::iterator it)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mu_);

  const Options options_;
  const Lookup lookup_;
  const IsActive is_active_;
  const std::chrono::steady_clock::time_point epoch_;  // the look grid's origin

  std::mutex mu_;
  std::condition_variable wake_;
  std::map<Stream*, Watch> watches_ ABSL_GUARDED_BY(mu_);
  std::map<std::string, int64_t> per_peer_ ABSL_GUARDED_BY(mu_);  // open streams by peer host
  uint64_t version_ ABSL_GUARDED_BY(mu_) = 0;                     // bumped by Notify
  // Bumped by every call that gives the dispatcher something to do.
  uint64_t events_ ABSL_GUARDED_BY(mu_) = 0;
  bool shutting_down_ ABSL_GUARDED_BY(mu_) = false;
  bool stopping_ ABSL_GUARDED_BY(mu_) = false;
  std::mutex join_mu_;  // serialises Stop's join
  std::thread dispatcher_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_WATCH_HUB_H_
