// Many open WatchJob streams (issue 9, item 6): 4000 streams on one channel once made 2389
// server threads and 2.5 GB, and GetJob took 4.4 s. Here 2000 streams are opened on one
// channel against a server on an ephemeral 127.0.0.1 port (in this process); while they are
// open the process's thread count stays flat and GetJob stays fast, a stream beyond the caps
// is refused with RESOURCE_EXHAUSTED, and at shutdown every stream ends UNAVAILABLE at once.
// The client side is gRPC's completion-queue API driven by one thread, so the client adds no
// thread per stream either.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "alicebench/v1/service.grpc.pb.h"
#include "client/service_client.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "server/config.h"
#include "server/errors.h"
#include "server/server.h"
#include "server/watch_hub.h"
#include "tests/e2e/e2e_util.h"

namespace alicebench {
namespace {

using Clock = std::chrono::steady_clock;
using testing::SmallSpec;
using testing::TempDir;

// The streams opened at once: half of the 4000 of the report, enough that one thread per
// stream shows as ~2000 threads, on a machine shared with other builds.
constexpr int kWatches = 2000;
// Jobs the streams are spread over (stream i watches job i % kJobs). One runs (the server has
// one trial thread), so its streams get progress messages; the others stay QUEUED.
constexpr int kJobs = 4;
// The server's default watch interval: a running job's streams get at most 5 messages a second.
constexpr int kWatchIntervalMs = 200;
// Threads the process may gain while the streams are open: gRPC's pollers and callback
// executor grow a little with load, not with the number of streams (the thread-per-stream
// server gained one per stream, ~2000 here).
constexpr int kMaxExtraThreads = 32;
// GetJob answers in about a millisecond on an idle server. With the streams open, the median
// and the slowest of kLatencyCalls calls must stay below these (generous, machine-independent:
// the thread-per-stream server took 4.4 s with 4000 streams).
constexpr auto kMaxMedianGetJob = std::chrono::milliseconds(250);
constexpr auto kMaxGetJob = std::chrono::seconds(1);
constexpr int kLatencyCalls = 50;
// Between two GetJob calls: the calls then span several watch intervals of writes.
constexpr auto kLatencyPause = std::chrono::milliseconds(20);
// Every stream has its first message ("at once") within this, or the test fails; each stream
// also carries this deadline, so the test ends by itself even if the server never answers.
constexpr auto kOpenTimeout = std::chrono::seconds(60);
constexpr auto kStreamDeadline = std::chrono::seconds(180);
// Shutdown's grace for in-flight calls. The streams end UNAVAILABLE as soon as shutdown begins,
// so shutdown must take well under it (a stream left to the grace deadline would take it all).
constexpr auto kShutdownGrace = std::chrono::seconds(20);
constexpr auto kMaxShutdown = std::chrono::seconds(8);
// After the shutdown, the client has every stream's final status within this.
constexpr auto kEndTimeout = std::chrono::seconds(30);

// Threads: in /proc/self/status (the whole process: server, client, test).
int ThreadCount() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (absl::StartsWith(line, "Threads:")) return std::stoi(line.substr(8));
  }
  return -1;
}

// VmRSS in KiB, for the log.
int64_t RssKib() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    if (absl::StartsWith(line, "VmRSS:")) return std::stoll(line.substr(6));
  }
  return -1;
}

// WatchJob streams on one channel and one completion queue, driven by one thread: each stream
// reads until its end and keeps its message count and final status.
class Watches {
 public:
  explicit Watches(const std::string& address)
      : channel_(grpc::CreateChannel(address, grpc::InsecureChannelCredentials())),
        stub_(v1::Jobs::NewStub(channel_)) {
    channel_->WaitForConnected(std::chrono::system_clock::now() + std::chrono::seconds(10));
    driver_ = std::thread([this] { Drive(); });
  }
  ~Watches() {
    // Streams still open (a failed assertion) end now rather than at their deadline.
    for (auto& w : watches_) w->ctx.TryCancel();
    cq_.Shutdown();
    driver_.join();
  }

  // Opens a stream on `job`; returns its index.
  int Open(const std::string& job) {
    // The driver gets the Watch through the completion queue, inside the uninstrumented
    // libgrpc: mu_, held here until the call has started and by the driver for each event,
    // is the hand-off ThreadSanitizer sees.
    std::lock_guard<std::mutex> lock(mu_);
    auto w = std::make_unique<Watch>();
    w->ctx.set_deadline(std::chrono::system_clock::now() + kStreamDeadline);
    w->start.watch = w->read.watch = w->finish.watch = w.get();
    w->start.kind = Op::kStart;
    w->read.kind = Op::kRead;
    w->finish.kind = Op::kFinish;
    v1::WatchJobRequest req;
    req.set_name(job);
    Watch* raw = w.get();
    watches_.push_back(std::move(w));
    raw->reader = stub_->PrepareAsyncWatchJob(&raw->ctx, req, &cq_);
    raw->reader->StartCall(&raw->start);
    return static_cast<int>(watches_.size()) - 1;
  }

  void Cancel(int i) { watches_[i]->ctx.TryCancel(); }

  int with_first_message() const { return with_first_.load(); }
  int ended() const { return ended_.load(); }
  int messages(int i) const { return watches_[i]->messages.load(); }
  // Only once has_ended(i): gRPC writes it before the stream's last event, which sets `ended`.
  grpc::Status status(int i) const { return watches_[i]->status; }
  bool has_ended(int i) const { return watches_[i]->ended.load(); }

  // Waits until `done()` or `timeout`; returns done().
  template <typename F>
  static bool WaitFor(F done, std::chrono::steady_clock::duration timeout) {
    const auto until = Clock::now() + timeout;
    while (!done() && Clock::now() < until) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return done();
  }

 private:
  struct Watch;
  struct Op {
    enum Kind { kStart, kRead, kFinish } kind;
    Watch* watch;
  };
  struct Watch {
    grpc::ClientContext ctx;
    std::unique_ptr<grpc::ClientAsyncReader<v1::JobProgress>> reader;
    v1::JobProgress message;
    grpc::Status status;
    std::atomic<int> messages{0};
    std::atomic<bool> ended{false};
    Op start, read, finish;
  };

  void Drive() {
    void* tag;
    bool ok;
    while (cq_.Next(&tag, &ok)) {
      std::lock_guard<std::mutex> lock(mu_);
      Op* op = static_cast<Op*>(tag);
      Watch* w = op->watch;
      switch (op->kind) {
        case Op::kStart:
          if (ok) {
            w->reader->Read(&w->message, &w->read);
          } else {
            w->reader->Finish(&w->status, &w->finish);
          }
          break;
        case Op::kRead:
          if (ok) {
            if (w->messages.fetch_add(1) == 0) with_first_.fetch_add(1);
            w->reader->Read(&w->message, &w->read);
          } else {
            w->reader->Finish(&w->status, &w->finish);
          }
          break;
        case Op::kFinish:
          w->ended = true;
          ended_.fetch_add(1);
          break;
      }
    }
  }

  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Jobs::Stub> stub_;
  grpc::CompletionQueue cq_;
  std::mutex mu_;  // held by Open and by the driver for each event (see Open)
  // Appended (by the test's thread only) before the stream starts; the driver reaches a Watch
  // through its tags, never through the vector.
  std::vector<std::unique_ptr<Watch>> watches_;
  std::atomic<int> with_first_{0};
  std::atomic<int> ended_{0};
  std::thread driver_;
};

class HostileWatchTest : public ::testing::Test {
 protected:
  void Start(ServerConfig c) {
    c.listen = "127.0.0.1:0";
    c.db = dir_.File("watch.db");
    c.threads = 1;
    c.watch_interval_ms = kWatchIntervalMs;
    absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = std::move(*s);
    client_ = ServiceClient::Connect(server_->address(), absl::Seconds(30));
  }
  void TearDown() override {
    client_.reset();
    if (server_) server_->Shutdown(absl::Seconds(2));
    server_.reset();
  }

  // A job long enough to run through the whole test (the shutdown interrupts it).
  std::string CreateLongJob() {
    v1::CreateJobRequest req;
    *req.mutable_spec() = SmallSpec(100000, 200);
    absl::StatusOr<v1::Job> j = client_->CreateJob(req);
    EXPECT_TRUE(j.ok()) << j.status();
    return j.ok() ? j->name() : "";
  }

  TempDir dir_;
  std::unique_ptr<ServiceServer> server_;
  std::unique_ptr<ServiceClient> client_;
};

TEST_F(HostileWatchTest, TwoThousandOpenWatchesCostNoThreadsAndLeaveGetJobFast) {
  ServerConfig c;
  c.max_watch_streams = kWatches;
  c.max_watch_streams_per_peer = kWatches;
  c.block_size = 8;  // progress moves every few trials
  Start(c);
  std::vector<std::string> jobs;
  for (int j = 0; j < kJobs; ++j) jobs.push_back(CreateLongJob());
  ASSERT_FALSE(jobs[0].empty());
  // The first job is running (trials stored), so its streams see changes.
  ASSERT_TRUE(Watches::WaitFor(
      [&] {
        absl::StatusOr<v1::Job> j = client_->GetJob(jobs[0]);
        return j.ok() && j->progress().trials_done() > 0;
      },
      std::chrono::seconds(30)));

  Watches watches(server_->address());
  // Warm the unary path and the connection up before counting.
  for (int i = 0; i < 5; ++i) ASSERT_TRUE(client_->GetJob(jobs[0]).ok());
  const int threads_before = ThreadCount();
  const int64_t rss_before = RssKib();
  ASSERT_GT(threads_before, 0);

  const auto open_start = Clock::now();
  for (int i = 0; i < kWatches; ++i) watches.Open(jobs[i % kJobs]);
  ASSERT_TRUE(Watches::WaitFor([&] { return watches.with_first_message() == kWatches; },
                               kOpenTimeout))
      << watches.with_first_message() << " of " << kWatches << " streams had a first message";
  const double open_secs = std::chrono::duration<double>(Clock::now() - open_start).count();
  EXPECT_EQ(watches.ended(), 0) << "a stream ended while its job runs or waits";
  EXPECT_EQ(server_->jobs()->watch_hub()->OpenStreams(), kWatches);

  // GetJob while they are open, and the thread count meanwhile.
  std::vector<double> latency_ms;
  int threads_max = ThreadCount();
  for (int i = 0; i < kLatencyCalls; ++i) {
    const auto t0 = Clock::now();
    absl::StatusOr<v1::Job> j = client_->GetJob(jobs[i % kJobs]);
    latency_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
    ASSERT_TRUE(j.ok()) << j.status();
    threads_max = std::max(threads_max, ThreadCount());
    std::this_thread::sleep_for(kLatencyPause);
  }
  std::sort(latency_ms.begin(), latency_ms.end());
  const double median_ms = latency_ms[latency_ms.size() / 2];
  const double max_ms = latency_ms.back();
  const double open_for = std::chrono::duration<double>(Clock::now() - open_start).count();
  const int64_t rss_open = RssKib();
  std::printf(
      "%d streams: first messages after %.2f s; threads %d before, at most %d while open; "
      "RSS %lld -> %lld KiB (%.1f KiB per stream); GetJob median %.2f ms, max %.2f ms\n",
      kWatches, open_secs, threads_before, threads_max, static_cast<long long>(rss_before),
      static_cast<long long>(rss_open),
      static_cast<double>(rss_open - rss_before) / kWatches, median_ms, max_ms);
  EXPECT_LE(threads_max - threads_before, kMaxExtraThreads)
      << "threads grew from " << threads_before << " to " << threads_max;
  using Ms = std::chrono::duration<double, std::milli>;
  EXPECT_LT(median_ms, Ms(kMaxMedianGetJob).count());
  EXPECT_LT(max_ms, Ms(kMaxGetJob).count());

  // The running job's streams got its changes, at most one per interval (plus the first).
  int most = 0;
  for (int i = 0; i < kWatches; i += kJobs) most = std::max(most, watches.messages(i));
  const int allowed = static_cast<int>(open_for * 1000 / kWatchIntervalMs) + 2;
  EXPECT_GT(most, 1) << "no stream of the running job saw a change";
  EXPECT_LE(most, allowed) << "more than one message per watch_interval_ms";
  // The queued jobs do not change: one message each.
  for (int i = 1; i < kWatches; i += kJobs) {
    ASSERT_EQ(watches.messages(i), 1) << "stream " << i << " of a queued job";
  }

  // One more is refused, naming the limit.
  absl::StatusOr<v1::JobProgress> refused = client_->WatchJob(jobs[0], nullptr);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kResourceExhausted) << refused.status();
  EXPECT_EQ(ErrorReason(refused.status()), kReasonLimitExceeded) << refused.status();
  EXPECT_TRUE(absl::StrContains(refused.status().message(), "(limits.max_watch_streams)"))
      << refused.status();
  EXPECT_EQ(server_->jobs()->watch_hub()->OpenStreams(), kWatches);

  // Shutdown ends every stream UNAVAILABLE, promptly.
  const auto t0 = Clock::now();
  server_->Shutdown(absl::FromChrono(kShutdownGrace));
  const auto shutdown_took = Clock::now() - t0;
  EXPECT_LT(shutdown_took, kMaxShutdown)
      << std::chrono::duration<double>(shutdown_took).count() << " s";
  ASSERT_TRUE(Watches::WaitFor([&] { return watches.ended() == kWatches; }, kEndTimeout))
      << watches.ended() << " of " << kWatches << " streams ended";
  int unavailable = 0;
  for (int i = 0; i < kWatches; ++i) {
    const grpc::Status s = watches.status(i);
    if (s.error_code() == grpc::StatusCode::UNAVAILABLE &&
        absl::StrContains(s.error_message(), "shutting down")) {
      ++unavailable;
    } else if (i - unavailable < 5) {
      ADD_FAILURE() << "stream " << i << ": " << s.error_code() << " " << s.error_message();
    }
  }
  EXPECT_EQ(unavailable, kWatches);
  std::printf("shutdown took %.2f s\n", std::chrono::duration<double>(shutdown_took).count());
}

// The per-peer cap (every loopback client is one peer), and a cancelled stream gives its
// place back.
TEST_F(HostileWatchTest, PerPeerCapAndCancelReleasesTheStream) {
  constexpr int kPerPeer = 3;
  ServerConfig c;
  c.max_watch_streams = 10;
  c.max_watch_streams_per_peer = kPerPeer;
  Start(c);
  const std::string job = CreateLongJob();
  ASSERT_FALSE(job.empty());
  Watches watches(server_->address());
  for (int i = 0; i < kPerPeer; ++i) watches.Open(job);
  ASSERT_TRUE(
      Watches::WaitFor([&] { return watches.with_first_message() == kPerPeer; }, kOpenTimeout));

  absl::StatusOr<v1::JobProgress> refused = client_->WatchJob(job, nullptr);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kResourceExhausted) << refused.status();
  EXPECT_EQ(ErrorReason(refused.status()), kReasonLimitExceeded) << refused.status();
  EXPECT_TRUE(absl::StrContains(refused.status().message(), "(limits.max_watch_streams_per_peer)"))
      << refused.status();

  // The client cancels one: its stream ends and its place is free again.
  watches.Cancel(0);
  ASSERT_TRUE(Watches::WaitFor([&] { return watches.has_ended(0); }, kEndTimeout));
  EXPECT_EQ(watches.status(0).error_code(), grpc::StatusCode::CANCELLED);
  ASSERT_TRUE(Watches::WaitFor(
      [&] { return server_->jobs()->watch_hub()->OpenStreams() == kPerPeer - 1; }, kEndTimeout))
      << server_->jobs()->watch_hub()->OpenStreams() << " streams open";
  const int again = watches.Open(job);
  ASSERT_TRUE(Watches::WaitFor([&] { return watches.messages(again) > 0; }, kOpenTimeout));
  EXPECT_FALSE(watches.has_ended(again));

  server_->Shutdown(absl::FromChrono(kShutdownGrace));
  ASSERT_TRUE(Watches::WaitFor([&] { return watches.ended() == kPerPeer + 1; }, kEndTimeout));
  for (int i = 1; i <= kPerPeer; ++i) {
    EXPECT_EQ(watches.status(i).error_code(), grpc::StatusCode::UNAVAILABLE) << i;
  }
}

// The caps are config keys, checked like the others.
TEST(WatchLimitsConfig, KeysParseAndAreRangeChecked) {
  absl::StatusOr<ServerConfig> c = ParseServerConfig(
      "[limits]\nmax_watch_streams = 50\nmax_watch_streams_per_peer = 7\n", "test.toml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->max_watch_streams, 50);
  EXPECT_EQ(c->max_watch_streams_per_peer, 7);
  struct Bad {
    const char* text;
    const char* key;  // the key the message starts with (after the file name)
  };
  for (const Bad& bad : {Bad{"[limits]\nmax_watch_streams = 0\n", "limits.max_watch_streams:"},
                         Bad{"[limits]\nmax_watch_streams_per_peer = 0\n",
                             "limits.max_watch_streams_per_peer:"},
                         Bad{"[limits]\nmax_watch_streams = 5\nmax_watch_streams_per_peer = 6\n",
                             "limits.max_watch_streams_per_peer:"}}) {
    absl::StatusOr<ServerConfig> b = ParseServerConfig(bad.text, "test.toml");
    EXPECT_EQ(b.status().code(), absl::StatusCode::kInvalidArgument) << bad.text;
    EXPECT_TRUE(absl::StrContains(b.status().message(), absl::StrCat("test.toml: ", bad.key)))
        << b.status();
  }
}

// The hub alone, with streams that record what the dispatcher asks of them: the lifetime rules
// (End or SendLast exactly once, never while a write is in flight, nothing after) and the
// pacing, without gRPC's timing in the way.
class FakeStream : public WatchHub::Stream {
 public:
  FakeStream(WatchHub* hub, bool complete_writes) : hub_(hub), complete_(complete_writes) {}
  void Send(const JobProgressInfo& p) override {
    std::lock_guard<std::mutex> lock(mu_);
    if (ended_ || writing_) violation_ = true;
    sends_.push_back(p.trials_done);
    if (complete_) {
      hub_->WriteDone(this, true);  // as an OnWriteDone on another thread would
    } else {
      writing_ = true;
    }
  }
  void SendLast(const JobProgressInfo& p) override {
    std::lock_guard<std::mutex> lock(mu_);
    if (ended_ || writing_) violation_ = true;
    ended_ = true;
    last_state_ = p.state;
  }
  void End(const absl::Status& s) override {
    std::lock_guard<std::mutex> lock(mu_);
    if (ended_ || writing_) violation_ = true;
    ended_ = true;
    end_status_ = s;
  }
  // Completes the write in flight (the test plays gRPC's OnWriteDone).
  void CompleteWrite(bool ok) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      writing_ = false;
    }
    hub_->WriteDone(this, ok);
  }
  int sends() {
    std::lock_guard<std::mutex> lock(mu_);
    return static_cast<int>(sends_.size());
  }
  bool ended() {
    std::lock_guard<std::mutex> lock(mu_);
    return ended_;
  }
  absl::Status end_status() {
    std::lock_guard<std::mutex> lock(mu_);
    return end_status_;
  }
  std::optional<JobState> last_state() {
    std::lock_guard<std::mutex> lock(mu_);
    return last_state_;
  }
  bool violation() {
    std::lock_guard<std::mutex> lock(mu_);
    return violation_;
  }

 private:
  WatchHub* const hub_;
  const bool complete_;
  std::mutex mu_;
  std::vector<int64_t> sends_;  // trials_done of each message
  bool writing_ = false;
  bool ended_ = false;
  bool violation_ = false;
  absl::Status end_status_;
  std::optional<JobState> last_state_;
};

// A job whose progress the test moves; counts the hub's lookups.
struct FakeJob {
  std::atomic<int64_t> done{0};
  std::atomic<JobState> state{JobState::kRunning};
  std::atomic<bool> active{true};
  std::atomic<int> lookups{0};
  std::mutex mu;
  std::vector<Clock::time_point> lookup_times;  // guarded by mu
  WatchHub::Lookup lookup() {
    return [this](const std::string& id) -> absl::StatusOr<JobProgressInfo> {
      lookups.fetch_add(1);
      {
        std::lock_guard<std::mutex> lock(mu);
        lookup_times.push_back(Clock::now());
      }
      if (id != "j") return absl::NotFoundError("no such job");
      JobProgressInfo p;
      p.job_id = "j";
      p.state = state.load();
      p.trials_done = done.load();
      p.trials_per_second = static_cast<double>(lookups.load());  // not a change
      return p;
    };
  }
  WatchHub::IsActive is_active() {
    return [this](const std::string&) { return active.load(); };
  }
};

WatchHub::Options HubOptions(std::chrono::milliseconds interval, int64_t max_streams = 1000) {
  WatchHub::Options o;
  o.interval = interval;
  o.max_streams = max_streams;
  o.max_streams_per_peer = max_streams;
  return o;
}

// How long the fake tests wait for the dispatcher to do what it should do at once.
constexpr auto kHubPrompt = std::chrono::seconds(10);

TEST(WatchHub, EndsAStreamWithAWriteInFlightOnlyOnceTheWriteCompletes) {
  FakeJob job;
  WatchHub hub(HubOptions(std::chrono::milliseconds(10)), job.lookup(), job.is_active());
  FakeStream cancelled(&hub, false), shut(&hub, false);
  ASSERT_TRUE(hub.Open("j", "ipv4:127.0.0.1:1", &cancelled).ok());
  ASSERT_TRUE(hub.Open("j", "ipv4:127.0.0.1:2", &shut).ok());
  ASSERT_TRUE(Watches::WaitFor([&] { return cancelled.sends() == 1 && shut.sends() == 1; },
                               kHubPrompt));
  // The client cancels while the first write is in flight; the job moves on meanwhile.
  hub.Cancel(&cancelled);
  job.done = 5;
  hub.Notify();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_FALSE(cancelled.ended()) << "ended with its write in flight";
  EXPECT_EQ(cancelled.sends(), 1) << "a second write while one was in flight";
  cancelled.CompleteWrite(false);
  ASSERT_TRUE(Watches::WaitFor([&] { return cancelled.ended(); }, kHubPrompt));
  EXPECT_EQ(hub.OpenStreams(), 1);

  // The shutdown, likewise: UNAVAILABLE once the write completes; new streams are refused.
  hub.BeginShutdown();
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  EXPECT_FALSE(shut.ended());
  shut.CompleteWrite(true);
  ASSERT_TRUE(Watches::WaitFor([&] { return shut.ended(); }, kHubPrompt));
  EXPECT_EQ(shut.end_status().code(), absl::StatusCode::kUnavailable) << shut.end_status();
  EXPECT_EQ(ErrorReason(shut.end_status()), kReasonShuttingDown);
  FakeStream late(&hub, true);
  EXPECT_EQ(hub.Open("j", "ipv4:127.0.0.1:3", &late).code(), absl::StatusCode::kUnavailable);
  // Reactions after the end (OnCancel, a stray OnWriteDone) are ignored.
  hub.Cancel(&shut);
  hub.WriteDone(&shut, false);
  hub.Stop();
  EXPECT_FALSE(cancelled.violation());
  EXPECT_FALSE(shut.violation());
  EXPECT_EQ(shut.sends(), 1);
  EXPECT_FALSE(late.ended()) << "a refused stream is the caller's to end";
}

TEST(WatchHub, TheEndAtOnceChangesAtMostOncePerInterval) {
  constexpr auto kInterval = std::chrono::milliseconds(300);
  FakeJob job;
  WatchHub hub(HubOptions(kInterval), job.lookup(), job.is_active());
  FakeStream s(&hub, true);
  ASSERT_TRUE(hub.Open("j", "ipv4:127.0.0.1:1", &s).ok());
  ASSERT_TRUE(Watches::WaitFor([&] { return s.sends() == 1; }, kHubPrompt));
  // Changes right after the first message: the next one waits for the interval.
  for (int i = 1; i <= 3; ++i) {
    job.done = i;
    hub.Notify();
  }
  ASSERT_TRUE(Watches::WaitFor([&] { return s.sends() == 2; }, kHubPrompt));
  // A rate-only difference is no change: nothing more while the job stands still.
  hub.Notify();
  std::this_thread::sleep_for(2 * kInterval);
  EXPECT_EQ(s.sends(), 2);
  job.done = 10;
  hub.Notify();
  ASSERT_TRUE(Watches::WaitFor([&] { return s.sends() == 3; }, kHubPrompt));
  {
    // While the job is active, the stream is looked at no sooner than `interval` after its
    // previous look (the next look is scheduled after the lookup returns).
    std::lock_guard<std::mutex> lock(job.mu);
    ASSERT_GE(job.lookup_times.size(), 3u);
    for (size_t i = 1; i < job.lookup_times.size(); ++i) {
      EXPECT_GE(job.lookup_times[i] - job.lookup_times[i - 1], kInterval) << "look " << i;
    }
  }
  // The end, right after a message, comes at once whatever the interval.
  job.state = JobState::kSucceeded;
  job.active = false;
  const auto ended_at = Clock::now();
  hub.Notify();
  ASSERT_TRUE(Watches::WaitFor([&] { return s.ended(); }, kHubPrompt));
  EXPECT_LT(Clock::now() - ended_at, kInterval) << "the end waited for the interval";
  EXPECT_EQ(s.last_state(), JobState::kSucceeded);
  EXPECT_EQ(hub.OpenStreams(), 0);
  EXPECT_FALSE(s.violation());
}

TEST(WatchHub, StreamsOfOneJobShareItsLookups) {
  constexpr int kStreams = 200;
  constexpr auto kInterval = std::chrono::milliseconds(100);
  constexpr auto kChanging = std::chrono::seconds(1);
  FakeJob job;
  WatchHub hub(HubOptions(kInterval), job.lookup(), job.is_active());
  std::vector<std::unique_ptr<FakeStream>> streams;
  for (int i = 0; i < kStreams; ++i) {
    streams.push_back(std::make_unique<FakeStream>(&hub, true));
    ASSERT_TRUE(hub.Open("j", "ipv4:127.0.0.1:1", streams.back().get()).ok());
  }
  ASSERT_TRUE(Watches::WaitFor(
      [&] {
        return std::all_of(streams.begin(), streams.end(),
                           [](const auto& s) { return s->sends() >= 1; });
      },
      kHubPrompt));
  // The job changes continuously for a while.
  const int lookups_before = job.lookups.load();
  const auto start = Clock::now();
  while (Clock::now() - start < kChanging) {
    job.done.fetch_add(1);
    hub.Notify();
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  const int lookups = job.lookups.load() - lookups_before;
  // At most one lookup per tick of the look grid, shared by every stream (one per stream per
  // interval would be kStreams x 10), plus the pass in progress.
  const int ticks = static_cast<int>(kChanging / kInterval) * WatchHub::kTicksPerInterval;
  EXPECT_LE(lookups, ticks + 2);
  int most = 0;
  for (const auto& s : streams) most = std::max(most, s->sends());
  EXPECT_GE(most, 2) << "no stream saw the changes";
  EXPECT_LE(most, static_cast<int>(kChanging / kInterval) + 2);
  hub.Stop();
  for (const auto& s : streams) {
    EXPECT_TRUE(s->ended());
    EXPECT_FALSE(s->violation());
  }
}

TEST(WatchHub, ALookupErrorEndsTheStreamWithIt) {
  FakeJob job;
  WatchHub hub(HubOptions(std::chrono::milliseconds(10)), job.lookup(), job.is_active());
  FakeStream s(&hub, true);
  ASSERT_TRUE(hub.Open("gone", "ipv4:127.0.0.1:1", &s).ok());
  ASSERT_TRUE(Watches::WaitFor([&] { return s.ended(); }, kHubPrompt));
  EXPECT_EQ(s.end_status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(s.sends(), 0);
}

TEST(WatchHubPeer, HostWithoutThePort) {
  EXPECT_EQ(WatchHub::PeerHost("ipv4:127.0.0.1:54321"), "ipv4:127.0.0.1");
  EXPECT_EQ(WatchHub::PeerHost("ipv6:[::1]:5"), "ipv6:[::1]");
  EXPECT_EQ(WatchHub::PeerHost("unix:/tmp/s"), "unix:/tmp/s");
  EXPECT_EQ(WatchHub::PeerHost("ipv6:[::1]"), "ipv6:[::1]");
}

}  // namespace
}  // namespace alicebench
