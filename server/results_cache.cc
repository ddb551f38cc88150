#include "server/results_cache.h"

#include <algorithm>
#include <tuple>

namespace alicebench {

void FinishedResultsCache::Put(const std::string& job_id, std::vector<TrialResult> all,
                               int64_t bytes) {
  std::sort(all.begin(), all.end(), [](const TrialResult& x, const TrialResult& y) {
    return std::tie(x.algorithm, x.trial) < std::tie(y.algorithm, y.trial);
  });
  auto shared = std::make_shared<const std::vector<TrialResult>>(std::move(all));
  std::lock_guard<std::mutex> lock(mu_);
  entries_.push_front({job_id, std::move(shared), bytes});
  bytes_ += bytes;
  while (bytes_ > max_bytes_ && entries_.size() > 1) {
    bytes_ -= entries_.back().bytes;
    entries_.pop_back();
  }
}

std::shared_ptr<const std::vector<TrialResult>> FinishedResultsCache::Get(
    const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  for (auto it = entries_.begin(); it != entries_.end(); ++it) {
    if (it->job_id != job_id) continue;
    entries_.splice(entries_.begin(), entries_, it);  // most recently used first
    hits_.fetch_add(1);
    return entries_.front().results;
  }
  return nullptr;
}

void FinishedResultsCache::Erase(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  for (auto it = entries_.begin(); it != entries_.end(); ++it) {
    if (it->job_id == job_id) {
      bytes_ -= it->bytes;
      entries_.erase(it);
      return;
    }
  }
}

void ExperimentCache::Put(const std::string& job_id, std::shared_ptr<const Experiment> exp) {
  std::lock_guard<std::mutex> lock(mu_);
  entries_.emplace_front(job_id, std::move(exp));
  if (entries_.size() > kSize) entries_.pop_back();
}

std::shared_ptr<const Experiment> ExperimentCache::Get(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  for (auto it = entries_.begin(); it != entries_.end(); ++it) {
    if (it->first == job_id) {
      auto e = it->second;
      entries_.erase(it);
      entries_.emplace_front(job_id, e);
      return e;
    }
  }
  return nullptr;
}

void ExperimentCache::Erase(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  for (auto it = entries_.begin(); it != entries_.end(); ++it) {
    if (it->first == job_id) {
      entries_.erase(it);
      return;
    }
  }
}

}  // namespace alicebench
