// Tasks and where they wait. A task is (job, algorithm, block of consecutive trial indices); the
// queue hands them out oldest first. The in-process executor below pulls from it, and so do
// remote workers through JobManager's leases (server/workers_service.h, docs/scale-out.md):
// both end in the same JobManager function once a task's results arrive.
#ifndef ALICEBENCH_SERVER_TASK_QUEUE_H_
#define ALICEBENCH_SERVER_TASK_QUEUE_H_

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "absl/base/thread_annotations.h"
#include "tbb/global_control.h"
#include "tbb/task_arena.h"

namespace alicebench {

struct Task {
  std::string job_id;
  int algorithm = 0;
  int64_t first = 0;  // trial indices [first, first + count)
  int64_t count = 0;
};

class TaskQueue {
 public:
  virtual ~TaskQueue() = default;
  // Appends tasks (kept in the given order, after everything already queued).
  virtual void Push(std::vector<Task> tasks) = 0;
  // The oldest pending task, removed from the queue; nullopt when none is pending.
  virtual std::optional<Task> TryPop() = 0;
  // The oldest pending task that `accept` takes, removed from the queue; nullopt when none is.
  // `accept` runs under the queue's lock: it must not call the queue or take a lock held while
  // the queue is called.
  virtual std::optional<Task> TryPopIf(const std::function<bool(const Task&)>& accept) = 0;
  // Removes every pending task of the job (cancel) and returns them.
  virtual std::vector<Task> DropJob(const std::string& job_id) = 0;
  virtual int64_t Pending() const = 0;
};

// FIFO in memory. The in-process executor needs no lease (a task popped by it either runs to
// its end or the process dies, and a restarted server recomputes what is not stored); remote
// workers' leases live in JobManager, which pushes an expired lease's task back.
class InMemoryTaskQueue : public TaskQueue {
 public:
  void Push(std::vector<Task> tasks) override;
  std::optional<Task> TryPop() override;
  std::optional<Task> TryPopIf(const std::function<bool(const Task&)>& accept) override;
  std::vector<Task> DropJob(const std::string& job_id) override;
  int64_t Pending() const override;

 private:
  mutable std::mutex mu_;
  std::deque<Task> tasks_ ABSL_GUARDED_BY(mu_);
};

// Runs tasks from a queue on a TBB arena capped at `threads`, so at most that many trials run
// at once and the gRPC threads keep a core. Each Notify(n) enqueues n arena jobs; each pops one
// task (if any is left: a cancel may have dropped it) and calls `run`. The queue decides the
// order, TBB only the placement.
class LocalExecutor {
 public:
  using RunFn = std::function<void(const Task&)>;
  LocalExecutor(TaskQueue* queue, int threads, RunFn run);
  ~LocalExecutor();  // Stop()
  LocalExecutor(const LocalExecutor&) = delete;
  LocalExecutor& operator=(const LocalExecutor&) = delete;

  // `n` tasks were pushed to the queue.
  void Notify(int64_t n);
  // No new task starts; waits until the running ones have returned. Pending tasks stay queued.
  void Stop();
  int threads() const { return threads_; }
  int64_t running() const { return running_.load(); }

 private:
  void RunOne();

  TaskQueue* queue_;
  const int threads_;
  RunFn run_;
  // TBB's default worker count is one less than the cores (it expects the calling thread to
  // join); enqueued arena jobs only get workers, so the limit is raised to `threads`.
  std::unique_ptr<tbb::global_control> global_control_;
  std::unique_ptr<tbb::task_arena> arena_;
  std::atomic<bool> stopping_{false};
  std::atomic<int64_t> running_{0};
  std::mutex mu_;
  std::condition_variable idle_;
  int64_t outstanding_ ABSL_GUARDED_BY(mu_) = 0;  // enqueued arena jobs not yet returned
};

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_TASK_QUEUE_H_
