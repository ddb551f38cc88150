// Synthetic TrialResults and bit-exact comparison for the store and codec tests and the store
// benchmark. The series are random but shaped like real ones: cumulative costs grow, norms are
// positive, counters are cumulative (one solver call per step, deadband steps now and then).
#ifndef ALICEBENCH_TESTS_SERVER_TRIAL_TESTING_H_
#define ALICEBENCH_TESTS_SERVER_TRIAL_TESTING_H_

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "worker/model/trial.h"

namespace alicebench::testing {

// Deterministic in (algorithm, trial, checkpoints, salt).
inline TrialResult MakeTrial(int algorithm, int64_t trial, int checkpoints, uint64_t salt = 0) {
  std::mt19937_64 rng(0x5eed ^ (uint64_t(algorithm) << 40) ^ uint64_t(trial) * 0x9e3779b97f4a7c15ULL ^
                      salt * 0x100000001b3ULL);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  TrialResult r;
  r.algorithm = algorithm;
  r.trial = trial;
  double cost = 0.0, comparator = 0.0;
  Counters c;
  for (int k = 0; k < checkpoints; ++k) {
    cost += 30.0 + 10.0 * u(rng);
    comparator += 30.0 + 9.0 * u(rng);
    r.cum_cost.push_back(cost);
    r.cum_comparator_cost.push_back(comparator);
    const double x = 0.5 + 3.0 * u(rng);
    r.x_norm2.push_back(x);
    r.x_norminf.push_back(x * (0.6 + 0.4 * u(rng)));
    r.u_norm2.push_back(2.0 * u(rng));
    ++c.solver_calls;
    if (u(rng) < 0.05) ++c.deadband_steps;
    if (k % 100 == 99) ++c.epochs;
    r.counters.push_back(c);
  }
  r.digest = ComputeDigest(r);
  return r;
}

// A trial that diverged at checkpoint `at`: +inf from there on, counters frozen, DIVERGED.
inline TrialResult MakeDivergedTrial(int algorithm, int64_t trial, int checkpoints, int at) {
  TrialResult r = MakeTrial(algorithm, trial, checkpoints);
  const double inf = std::numeric_limits<double>::infinity();
  for (int k = at; k < checkpoints; ++k) {
    r.cum_cost[k] = r.cum_comparator_cost[k] = inf;
    r.x_norm2[k] = r.x_norminf[k] = r.u_norm2[k] = inf;
    r.counters[k] = r.counters[at > 0 ? at - 1 : 0];  // a finished trial counts nothing more
  }
  r.outcome = Outcome::kDiverged;
  r.failure_step = at + 1;
  r.digest = ComputeDigest(r);
  return r;
}

inline double FromBits(uint64_t b) { return std::bit_cast<double>(b); }

// Doubles whose bit patterns a careless codec would lose.
inline std::vector<double> SpecialDoubles() {
  return {0.0,
          -0.0,
          std::numeric_limits<double>::infinity(),
          -std::numeric_limits<double>::infinity(),
          FromBits(0x7ff8000000000000ULL),  // the default quiet NaN
          FromBits(0xfff8000000000123ULL),  // negative quiet NaN with a payload
          FromBits(0x7ff0000000000001ULL),  // signalling NaN, smallest payload
          FromBits(0x7ff4dead0000beefULL),  // signalling NaN with a payload
          std::numeric_limits<double>::denorm_min(),
          -std::numeric_limits<double>::denorm_min(),
          std::numeric_limits<double>::min(),
          std::numeric_limits<double>::max(),
          -std::numeric_limits<double>::max(),
          std::numeric_limits<double>::epsilon(),
          1.0 / 3.0};
}

// Empty when a and b are bit-identical; otherwise the first difference.
inline std::string BitDiff(const TrialResult& a, const TrialResult& b) {
  if (a.algorithm != b.algorithm) return "algorithm";
  if (a.trial != b.trial) return "trial";
  if (a.outcome != b.outcome) return "outcome";
  if (a.failure_step != b.failure_step) return "failure_step";
  if (a.digest != b.digest) return "digest";
  const std::vector<double> TrialResult::*series[] = {
      &TrialResult::cum_cost, &TrialResult::cum_comparator_cost, &TrialResult::x_norm2,
      &TrialResult::x_norminf, &TrialResult::u_norm2};
  for (int s = 0; s < 5; ++s) {
    const auto& x = a.*series[s];
    const auto& y = b.*series[s];
    if (x.size() != y.size()) return absl::StrCat("series ", s, " length");
    if (!x.empty() && std::memcmp(x.data(), y.data(), x.size() * sizeof(double)) != 0)
      return absl::StrCat("series ", s, " bits");
  }
  if (a.counters != b.counters) return "counters";
  return "";
}

}  // namespace alicebench::testing

#endif  // ALICEBENCH_TESTS_SERVER_TRIAL_TESTING_H_
