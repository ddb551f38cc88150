// Wall-clock time as the store and the API record it: milliseconds since the Unix epoch; and the
// CPU time of the calling thread, as the engine's task times are measured.
#ifndef ALICEBENCH_WORKER_COMMON_CLOCK_H_
#define ALICEBENCH_WORKER_COMMON_CLOCK_H_

#include <time.h>

#include <chrono>
#include <cstdint>

namespace alicebench {

inline int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// CPU nanoseconds the calling thread has run (CLOCK_THREAD_CPUTIME_ID, user and system): unlike
// wall time, it does not grow while the thread waits for a core on a busy machine.
inline int64_t ThreadCpuNs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_COMMON_CLOCK_H_
