#include "server/task_queue.h"

#include <algorithm>
#include <utility>

namespace alicebench {

void InMemoryTaskQueue::Push(std::vector<Task> tasks) {
  std::lock_guard<std::mutex> lock(mu_);
  for (Task& t : tasks) tasks_.push_back(std::move(t));
}

std::optional<Task> InMemoryTaskQueue::TryPop() {
  std::lock_guard<std::mutex> lock(mu_);
  if (tasks_.empty()) return std::nullopt;
  Task t = std::move(tasks_.front());
  tasks_.pop_front();
  return t;
}

std::optional<Task> InMemoryTaskQueue::TryPopIf(const std::function<bool(const Task&)>& accept) {
  std::lock_guard<std::mutex> lock(mu_);
  for (auto it = tasks_.begin(); it != tasks_.end(); ++it) {
    if (!accept(*it)) continue;
    Task t = std::move(*it);
    tasks_.erase(it);
    return t;
  }
  return std::nullopt;
}

std::vector<Task> InMemoryTaskQueue::DropJob(const std::string& job_id) {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<Task> dropped;
  std::deque<Task> kept;
  for (Task& t : tasks_) {
    if (t.job_id == job_id) {
      dropped.push_back(std::move(t));
    } else {
      kept.push_back(std::move(t));
    }
  }
  tasks_.swap(kept);
  return dropped;
}

int64_t InMemoryTaskQueue::Pending() const {
  std::lock_guard<std::mutex> lock(mu_);
  return static_cast<int64_t>(tasks_.size());
}

LocalExecutor::LocalExecutor(TaskQueue* queue, int threads, RunFn run)
    : queue_(queue), threads_(std::max(1, threads)), run_(std::move(run)) {
  // max_allowed_parallelism counts the workers plus one external thread; the arena reserves no
  // slot for an external thread (nobody calls execute() on it), so `threads_` workers join.
  global_control_ = std::make_unique<tbb::global_control>(
      tbb::global_control::max_allowed_parallelism, static_cast<size_t>(threads_) + 1);
  arena_ = std::make_unique<tbb::task_arena>(threads_, /*reserved_for_masters=*/0);
}

LocalExecutor::~LocalExecutor() { Stop(); }

void LocalExecutor::Notify(int64_t n) {
  if (n <= 0) return;
  {
    // stopping_ is tested under mu_, where Stop sets it: either Stop then waits for these n
    // jobs, or none is enqueued (a test outside mu_ could pass, then Stop return with
    // outstanding_ 0 and the executor be destroyed while this call still enqueues on it).
    std::lock_guard<std::mutex> lock(mu_);
    if (stopping_.load()) return;
    outstanding_ += n;
  }
  for (int64_t i = 0; i < n; ++i) arena_->enqueue([this] { RunOne(); });
}

void LocalExecutor::RunOne() {
  bool stopping;
  {
    // Read under mu_: the Notify that enqueued this job released mu_ before, so everything
    // before it (the executor's construction included) happens before this job in a way
    // ThreadSanitizer sees; TBB's own enqueue -> run edge is in the uninstrumented libtbb.
    std::lock_guard<std::mutex> lock(mu_);
    stopping = stopping_.load();
  }
  if (!stopping) {
    if (std::optional<Task> t = queue_->TryPop()) {
      running_.fetch_add(1);
      run_(*t);
      running_.fetch_sub(1);
    }
  }
  std::lock_guard<std::mutex> lock(mu_);
  if (--outstanding_ == 0) idle_.notify_all();
}

void LocalExecutor::Stop() {
  std::unique_lock<std::mutex> lock(mu_);
  stopping_.store(true);
  idle_.wait(lock, [this] { return outstanding_ == 0; });
}

}  // namespace alicebench
