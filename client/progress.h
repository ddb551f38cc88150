// Progress on stderr for long work: a bar redrawn in place on a terminal, plain lines otherwise.
#ifndef ALICEBENCH_CLIENT_PROGRESS_H_
#define ALICEBENCH_CLIENT_PROGRESS_H_

#include <chrono>
#include <cstdint>
#include <string>

namespace alicebench {

class ProgressPrinter {
 public:
  explicit ProgressPrinter(std::string what);
  // Safe to call often: redraws at most every 100 ms (a terminal) or prints a line every 10%
  // of the work or 5 s (a pipe or file). Not thread-safe: callers serialise.
  void Update(int64_t done, int64_t total);
  // The final line (always printed).
  void Finish(int64_t done, int64_t total);

 private:
  void Print(int64_t done, int64_t total, bool final);
  std::string what_;
  bool tty_;
  std::chrono::steady_clock::time_point start_, last_;
  int last_decile_ = -1;
};

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_PROGRESS_H_
