// Counter-based random streams (Random123 Philox4x64-10), SPEC section 1.
//
// A draw is a pure function of (job seed, trial, stream id, step, index): no generator state is
// shared or carried, so results do not depend on threads or scheduling, and common random
// numbers across algorithms come for free. Stream 0 is the environment's (process noise w_t at
// step t, x_0 at step 0); each algorithm has its own stream, derived from its label.
#ifndef ALICEBENCH_WORKER_MODEL_RNG_H_
#define ALICEBENCH_WORKER_MODEL_RNG_H_

#include <cstdint>
#include <string_view>

#include "worker/linalg.h"

namespace alicebench {

inline constexpr uint64_t kEnvironmentStream = 0;

// A stable stream id for an algorithm label (FNV-1a 64, never 0), so reordering the algorithms
// of a spec changes nobody's draws.
uint64_t StreamIdForLabel(std::string_view label);

class RandomStream {
 public:
  RandomStream(uint64_t seed, uint64_t trial, uint64_t stream_id)
      : seed_(seed), trial_(trial), stream_(stream_id) {}

  // out->size() independent standard normals for `step` (Box-Muller on Philox output).
  // `slot` separates independent draws made at the same step (e.g. rejection-sampling tries).
  void Normals(uint64_t step, Vec* out, uint64_t slot = 0) const;
  // One uniform in (0, 1) (never 0 or 1), the j-th of (step, slot).
  double Uniform(uint64_t step, uint64_t j, uint64_t slot = 0) const;
  // out->size() Student-t variates with `dof` degrees of freedom (Bailey's polar method).
  void StudentT(uint64_t step, double dof, Vec* out) const;

  uint64_t seed() const { return seed_; }
  uint64_t trial() const { return trial_; }
  uint64_t stream_id() const { return stream_; }

 private:
  uint64_t seed_, trial_, stream_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_MODEL_RNG_H_
