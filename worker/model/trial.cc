#include "worker/model/trial.h"

#include <bit>
#include <cstring>

namespace alicebench {

const char* OutcomeName(Outcome o) {
  switch (o) {
    case Outcome::kOk: return "OK";
    case Outcome::kDiverged: return "DIVERGED";
    case Outcome::kAlgorithmFailed: return "ALGORITHM_FAILED";
  }
  return "UNKNOWN";
}

namespace {

constexpr uint64_t kFnvOffset = 0xcbf29ce484222325ULL;
constexpr uint64_t kFnvPrime = 0x100000001b3ULL;

// FNV-1a over 64-bit words (one multiply per word rather than per byte: the digest covers
// every checkpoint of every series, ~10^4 words a trial).
void Mix(uint64_t* h, uint64_t v) {
  *h ^= v;
  *h *= kFnvPrime;
}

void MixSeries(uint64_t* h, const std::vector<double>& s) {
  Mix(h, s.size());
  for (double d : s) Mix(h, std::bit_cast<uint64_t>(d));
}

}  // namespace

uint64_t ComputeDigest(const TrialResult& r) {
  uint64_t h = kFnvOffset;
  Mix(&h, static_cast<uint64_t>(r.outcome));
  Mix(&h, static_cast<uint64_t>(r.failure_step));
  MixSeries(&h, r.cum_cost);
  MixSeries(&h, r.cum_comparator_cost);
  MixSeries(&h, r.x_norm2);
  MixSeries(&h, r.x_norminf);
  MixSeries(&h, r.u_norm2);
  Mix(&h, r.counters.size());
  for (const Counters& c : r.counters) {
    for (int64_t v : {c.solver_calls, c.infeasible_steps, c.max_iter_steps, c.deadband_steps,
                      c.fallbacks, c.epochs})
      Mix(&h, static_cast<uint64_t>(v));
  }
  // Final avalanche (the splitmix64 finaliser) so that nearby inputs give unrelated digests.
  h ^= h >> 30;
  h *= 0xbf58476d1ce4e5b9ULL;
  h ^= h >> 27;
  h *= 0x94d049bb133111ebULL;
  h ^= h >> 31;
  return h;
}

}  // namespace alicebench
