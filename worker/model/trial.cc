#include "worker/model/trial.h"

#include <bit>
#include <cstring>

#include "worker/common/fnv.h"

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

// FNV-1a over 64-bit words (FnvMixWord: one multiply per word rather than per byte; the digest
// covers every checkpoint of every series, ~10^4 words a trial).
void MixSeries(uint64_t* h, const std::vector<double>& s) {
  FnvMixWord(h, s.size());
  for (double d : s) FnvMixWord(h, std::bit_cast<uint64_t>(d));
}

}  // namespace

uint64_t ComputeDigest(const TrialResult& r) {
  uint64_t h = kFnvOffset;
  FnvMixWord(&h, static_cast<uint64_t>(r.outcome));
  FnvMixWord(&h, static_cast<uint64_t>(r.failure_step));
  MixSeries(&h, r.cum_cost);
  MixSeries(&h, r.cum_comparator_cost);
  MixSeries(&h, r.x_norm2);
  MixSeries(&h, r.x_norminf);
  MixSeries(&h, r.u_norm2);
  FnvMixWord(&h, r.counters.size());
  for (const Counters& c : r.counters) {
    for (int64_t v : {c.solver_calls, c.infeasible_steps, c.max_iter_steps, c.deadband_steps,
                      c.fallbacks, c.epochs})
      FnvMixWord(&h, static_cast<uint64_t>(v));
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
