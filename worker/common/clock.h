// Wall-clock time as the store and the API record it: milliseconds since the Unix epoch.
#ifndef ALICEBENCH_WORKER_COMMON_CLOCK_H_
#define ALICEBENCH_WORKER_COMMON_CLOCK_H_

#include <chrono>
#include <cstdint>

namespace alicebench {

inline int64_t NowMs() {
  return std::chrono::duration_cast<std::chrono::milliseconds>(
             std::chrono::system_clock::now().time_since_epoch())
      .count();
}

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_COMMON_CLOCK_H_
