#include "server/watch_hub.h"

#include <algorithm>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "server/errors.h"

namespace alicebench {
namespace {

using Clock = std::chrono::steady_clock;

absl::Status ShuttingDown() {
  return WithReason(absl::UnavailableError("the server is shutting down"), kReasonShuttingDown);
}

// Change detection ignores the rate, ETA and timestamp (they move on every look).
std::string ChangeKey(const JobProgressInfo& p) {
  std::string key =
      absl::StrCat(p.job_id.size(), ":", p.job_id, " ", static_cast<int>(p.state), " ",
                   p.cancel_requested ? 1 : 0, " ", p.trials_done, " ", p.trials_total);
  for (const AlgorithmProgressInfo& a : p.algorithms) {
    absl::StrAppend(&key, " ", a.label.size(), ":", a.label, " ", a.trials_done, " ",
                    a.trials_total);
  }
  return key;
}

// One job's lookup in a pass, shared by its due streams.
struct Look {
  absl::StatusOr<JobProgressInfo> progress;
  std::string key;
  bool terminal = false;
  // The job has left the active set (or was never in it): its streams that are not due yet
  // get this look too, since it may carry the end.
  bool ended = false;
};

}  // namespace

WatchHub::WatchHub(Options options, Lookup lookup, IsActive is_active)
    : options_(options),
      lookup_(std::move(lookup)),
      is_active_(std::move(is_active)),
      epoch_(Clock::now()) {
  dispatcher_ = std::thread([this] { Loop(); });
}

WatchHub::~WatchHub() { Stop(); }

std::string WatchHub::PeerHost(const std::string& peer) {
  const bool ip = peer.rfind("ipv4:", 0) == 0 || peer.rfind("ipv6:", 0) == 0;
  const size_t colon = peer.rfind(':');
  // "ipv4:" + host + ":" + port: the last colon is the port's unless it is the scheme's.
  if (!ip || colon == std::string::npos || colon < 5 || peer.back() == ']') return peer;
  return peer.substr(0, colon);
}

absl::Status WatchHub::Open(const std::string& job_id, const std::string& peer,
                            Stream* stream) {
  const std::string host = PeerHost(peer);
  std::lock_guard<std::mutex> lock(mu_);
  if (shutting_down_) return ShuttingDown();
  const int64_t open = static_cast<int64_t>(watches_.size());
  if (open >= options_.max_streams) {
    return WithReason(absl::ResourceExhaustedError(absl::StrCat(
                          open, " WatchJob streams are open; the limit is ",
                          options_.max_streams, " (limits.max_watch_streams)")),
                      kReasonLimitExceeded,
                      {{"limit", "max_watch_streams"},
                       {"value", absl::StrCat(options_.max_streams)}});
  }
  auto peer_it = per_peer_.find(host);
  const int64_t from_peer = peer_it == per_peer_.end() ? 0 : peer_it->second;
  if (from_peer >= options_.max_streams_per_peer) {
    return WithReason(
        absl::ResourceExhaustedError(absl::StrCat(
            from_peer, " WatchJob streams are open from ", host, "; the limit per peer is ",
            options_.max_streams_per_peer, " (limits.max_watch_streams_per_peer)")),
        kReasonLimitExceeded,
        {{"limit", "max_watch_streams_per_peer"},
         {"value", absl::StrCat(options_.max_streams_per_peer)}});
  }
  Watch w;
  w.job_id = job_id;
  w.peer_host = host;
  if (!watches_.emplace(stream, std::move(w)).second) {
    return absl::InternalError("WatchHub::Open: the stream is already registered");
  }
  ++per_peer_[host];
  ++events_;
  wake_.notify_one();
  return absl::OkStatus();
}

void WatchHub::WriteDone(Stream* stream, bool ok) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = watches_.find(stream);
  if (it == watches_.end()) return;
  it->second.writing = false;
  if (!ok) it->second.broken = true;
  ++events_;
  wake_.notify_one();
}

void WatchHub::Cancel(Stream* stream) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = watches_.find(stream);
  if (it == watches_.end()) return;
  it->second.cancelled = true;
  ++events_;
  wake_.notify_one();
}

void WatchHub::Notify() {
  std::lock_guard<std::mutex> lock(mu_);
  ++version_;
  ++events_;
  wake_.notify_one();
}

void WatchHub::BeginShutdown() {
  std::lock_guard<std::mutex> lock(mu_);
  if (shutting_down_) return;
  shutting_down_ = true;
  ++events_;
  wake_.notify_one();
}

void WatchHub::Stop() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    shutting_down_ = true;
    stopping_ = true;
    ++events_;
    wake_.notify_one();
  }
  // Stop may be called twice (Shutdown, then the destructor): the second join is skipped.
  std::lock_guard<std::mutex> join_lock(join_mu_);
  if (dispatcher_.joinable()) dispatcher_.join();
}

int64_t WatchHub::OpenStreams() {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int64_t>(watches_.size());
}

Clock::time_point WatchHub::AlignUp(Clock::time_point t) const {
  const auto tick =
      std::chrono::duration_cast<Clock::duration>(options_.interval) / kTicksPerInterval;
  if (tick <= Clock::duration::zero() || t <= epoch_) return t;
  const auto ticks = (t - epoch_ + tick - Clock::duration(1)) / tick;
  return epoch_ + ticks * tick;
}

std::map<WatchHub::Stream*, WatchHub::Watch>::iterator WatchHub::Forget(
    std::map<Stream*, Watch>::iterator it) {
  auto peer = per_peer_.find(it->second.peer_host);
  if (peer != per_peer_.end() && --peer->second <= 0) per_peer_.erase(peer);
  return watches_.erase(it);
}

void WatchHub::Loop() {
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    // 1. Decide, under the mutex, what this pass does. The version is taken before any
    // lookup: a change during the lookups then makes the next pass look again (taken after,
    // a job that ended in between would leave its streams waiting for a change never coming).
    const uint64_t events = events_;
    const uint64_t version = version_;
    const Clock::time_point now = Clock::now();
    std::vector<std::pair<Stream*, absl::Status>> ends;
    std::map<std::string, std::vector<Stream*>> due;       // looked at now
    std::map<std::string, std::vector<Stream*>> if_ended;  // changed, but not due yet
    Clock::time_point wake_at = Clock::time_point::max();
    for (auto it = watches_.begin(); it != watches_.end();) {
      Watch& w = it->second;
      if (w.writing) {  // WriteDone wakes the loop
        ++it;
        continue;
      }
      if (shutting_down_ || w.cancelled || w.broken) {
        ends.emplace_back(it->first, shutting_down_ ? ShuttingDown()
                                                    : absl::CancelledError("the stream ended"));
        it = Forget(it);
        continue;
      }
      if (!w.looked || (w.seen_version != version && now >= w.next)) {
        due[w.job_id].push_back(it->first);
      } else if (w.seen_version != version) {
        if_ended[w.job_id].push_back(it->first);
        wake_at = std::min(wake_at, w.next);
      }
      ++it;
    }
    lock.unlock();

    // 2. Outside the mutex: end the streams let go of, then look the jobs up (the lookups take
    // JobManager's mutex, which is held while Notify takes this one).
    for (auto& [stream, status] : ends) stream->End(status);
    std::map<std::string, Look> looks;
    for (const auto& [job, streams] : if_ended) {
      if (!is_active_(job)) looks[job].ended = true;
    }
    for (const auto& [job, streams] : due) looks[job];
    for (auto& [job, look] : looks) {
      look.progress = lookup_(job);
      if (look.progress.ok()) {
        look.key = ChangeKey(*look.progress);
        look.terminal = IsTerminal(look.progress->state);
      }
    }

    // 3. Under the mutex: what each looked-at stream gets.
    std::vector<std::pair<Stream*, const JobProgressInfo*>> sends, lasts;
    ends.clear();
    lock.lock();
    const Clock::time_point next = AlignUp(Clock::now() + options_.interval);
    auto apply = [&](const Look& look, Stream* stream) {
      auto it = watches_.find(stream);
      // Only this thread forgets streams, so it is still here; one cancelled or shut down
      // since step 1 is ended by the next pass (its event woke it).
      if (it == watches_.end() || it->second.cancelled || shutting_down_) return;
      Watch& w = it->second;
      w.looked = true;
      w.seen_version = version;
      w.next = next;
      if (!look.progress.ok()) {
        ends.emplace_back(stream, look.progress.status());
        Forget(it);
      } else if (look.terminal) {
        lasts.emplace_back(stream, &*look.progress);
        Forget(it);
      } else if (look.key != w.last_key) {
        w.last_key = look.key;
        w.writing = true;
        sends.emplace_back(stream, &*look.progress);
      }
    };
    for (const auto& [job, look] : looks) {
      if (auto d = due.find(job); d != due.end()) {
        for (Stream* s : d->second) apply(look, s);
      }
      if (look.ended || look.terminal) {
        if (auto e = if_ended.find(job); e != if_ended.end()) {
          for (Stream* s : e->second) apply(look, s);
        }
      }
    }
    lock.unlock();
    for (auto& [stream, status] : ends) stream->End(status);
    for (auto& [stream, p] : lasts) stream->SendLast(*p);
    for (auto& [stream, p] : sends) stream->Send(*p);

    // 4. Wait for something new, or for the first stream whose interval runs out.
    lock.lock();
    if (stopping_ && watches_.empty()) return;
    auto something_new = [&] { return events_ != events; };
    if (wake_at == Clock::time_point::max()) {
      wake_.wait(lock, something_new);
    } else {
      wake_.wait_until(lock, wake_at, something_new);
    }
  }
}

}  // namespace alicebench
