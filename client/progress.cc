#include "client/progress.h"

#include <unistd.h>

#include <cstdio>
#include <string>

#include "absl/strings/str_format.h"

namespace alicebench {
namespace {
constexpr auto kTtyRedraw = std::chrono::milliseconds(100);
constexpr auto kPipeInterval = std::chrono::seconds(5);
constexpr int kBarWidth = 30;
}  // namespace

ProgressPrinter::ProgressPrinter(std::string what)
    : what_(std::move(what)), tty_(isatty(STDERR_FILENO) != 0),
      start_(std::chrono::steady_clock::now()), last_(start_) {}

void ProgressPrinter::Update(int64_t done, int64_t total) {
  const auto now = std::chrono::steady_clock::now();
  if (tty_) {
    if (now - last_ < kTtyRedraw) return;
  } else {
    const int decile = total > 0 ? static_cast<int>(10 * done / total) : 10;
    if (decile == last_decile_ && now - last_ < kPipeInterval) return;
    last_decile_ = decile;
  }
  last_ = now;
  Print(done, total, false);
}

void ProgressPrinter::Finish(int64_t done, int64_t total) { Print(done, total, true); }

namespace {
// "in 1.2 s" at the end, "ETA 3.4 s" while running, "ETA -" before any trial has finished (no
// rate yet: an estimate of 0 s would be a lie).
std::string When(bool final, double elapsed, double eta, double rate) {
  if (final) return absl::StrFormat("in %.1f s", elapsed);
  if (!(rate > 0)) return "ETA -";
  return absl::StrFormat("ETA %.1f s", eta);
}
}  // namespace

void ProgressPrinter::Print(int64_t done, int64_t total, bool final) {
  const double elapsed =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double rate = elapsed > 0 ? static_cast<double>(done) / elapsed : 0.0;
  const double eta = rate > 0 ? static_cast<double>(total - done) / rate : 0.0;
  const double frac = total > 0 ? static_cast<double>(done) / static_cast<double>(total) : 1.0;
  if (tty_) {
    const int filled = static_cast<int>(frac * kBarWidth);
    std::string bar(filled, '#');
    bar.resize(kBarWidth, '.');
    std::fprintf(stderr, "\r%s [%s] %lld/%lld %3.0f%%  %.0f/s  %s\x1b[K", what_.c_str(),
                 bar.c_str(), static_cast<long long>(done), static_cast<long long>(total),
                 100 * frac, rate, When(final, elapsed, eta, rate).c_str());
    if (final) std::fputc('\n', stderr);
  } else {
    std::fprintf(stderr, "%s: %lld/%lld (%.0f%%) %.0f/s, %s\n", what_.c_str(),
                 static_cast<long long>(done), static_cast<long long>(total), 100 * frac, rate,
                 ((final ? "done " : "") + When(final, elapsed, eta, rate)).c_str());
  }
  std::fflush(stderr);
}

}  // namespace alicebench
