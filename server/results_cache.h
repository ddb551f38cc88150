// What the result queries reuse instead of reading and deriving again: the trials of jobs that
// succeeded in this process (FinishedResultsCache, bounded in bytes) and the Experiments of
// finished jobs (ExperimentCache, bounded in count). Both most recently used first, both
// thread-safe; JobManager fills them as jobs end.
#ifndef ALICEBENCH_SERVER_RESULTS_CACHE_H_
#define ALICEBENCH_SERVER_RESULTS_CACHE_H_

#include <atomic>
#include <cstdint>
#include <deque>
#include <list>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "worker/experiment/experiment.h"
#include "worker/model/trial.h"

namespace alicebench {

class FinishedResultsCache {
 public:
  // At most `max_bytes` in all (ServerConfig::results_cache_mb), but always the newest job.
  explicit FinishedResultsCache(int64_t max_bytes) : max_bytes_(max_bytes) {}

  // Keeps `all` (sorted here by (algorithm, trial), as Store::LoadResults orders them), which
  // cost `bytes`, as the newest entry; drops the oldest ones past the budget.
  void Put(const std::string& job_id, std::vector<TrialResult> all, int64_t bytes);
  // The trials of `job_id` (now the most recently used), or null.
  std::shared_ptr<const std::vector<TrialResult>> Get(const std::string& job_id);
  void Erase(const std::string& job_id);
  int64_t hits() const { return hits_.load(); }  // Gets that found their job

 private:
  struct Entry {
    std::string job_id;
    std::shared_ptr<const std::vector<TrialResult>> results;
    int64_t bytes = 0;
  };
  const int64_t max_bytes_;
  std::mutex mu_;
  std::list<Entry> entries_ ABSL_GUARDED_BY(mu_);
  int64_t bytes_ ABSL_GUARDED_BY(mu_) = 0;
  std::atomic<int64_t> hits_{0};
};

class ExperimentCache {
 public:
  // Deriving an Experiment costs a DARE solve per distinct A_t (a drifting A has one per step),
  // so the jobs being looked at should not pay it on every query; a handful covers a
  // researcher's working set.
  static constexpr size_t kSize = 8;

  // Keeps `exp` as the newest entry (a second entry of the same job may stay behind it; Get
  // finds the newer).
  void Put(const std::string& job_id, std::shared_ptr<const Experiment> exp);
  // The Experiment of `job_id` (now the most recently used), or null.
  std::shared_ptr<const Experiment> Get(const std::string& job_id);
  void Erase(const std::string& job_id);

 private:
  std::mutex mu_;
  std::deque<std::pair<std::string, std::shared_ptr<const Experiment>>> entries_
      ABSL_GUARDED_BY(mu_);
};

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_RESULTS_CACHE_H_
