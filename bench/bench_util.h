// Small pieces every benchmark of bench/ uses (header only, no dependencies).
#ifndef ALICEBENCH_BENCH_BENCH_UTIL_H_
#define ALICEBENCH_BENCH_BENCH_UTIL_H_

#include <algorithm>
#include <vector>

namespace alicebench::bench {

// The median of repeated measurements (the mean of the middle two for an even count), the one
// summary the benchmarks report on a noisy machine. REQUIRES: !v.empty().
inline double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace alicebench::bench

#endif  // ALICEBENCH_BENCH_BENCH_UTIL_H_
