#include "worker/model/rng.h"

#include <cmath>

#include <Random123/boxmuller.hpp>
#include <Random123/philox.h>
#include <Random123/uniform.hpp>

#include "worker/common/fnv.h"

namespace alicebench {
namespace {

using Philox = r123::Philox4x64;

// One Philox block: 4 x 64 random bits, a pure function of (seed, trial, stream, step, block).
Philox::ctr_type Block(uint64_t seed, uint64_t trial, uint64_t stream, uint64_t step,
                       uint64_t block) {
  Philox rng;
  Philox::ctr_type ctr = {{stream, step, block, 0}};
  Philox::key_type key = {{seed, trial}};
  return rng(ctr, key);
}

}  // namespace

uint64_t StreamIdForLabel(std::string_view label) {
  const uint64_t h = FnvBytes(label);
  return h == kEnvironmentStream ? 1 : h;
}

// Counter layout: block index = slot * 2^32 + (draw index / 4), so that many slots (e.g.
// rejection-sampling tries) and long vectors never collide.
void RandomStream::Normals(uint64_t step, Vec* out, uint64_t slot) const {
  const int size = static_cast<int>(out->size());
  for (int base = 0; base < size; base += 4) {
    const auto r = Block(seed_, trial_, stream_, step, (slot << 32) + base / 4);
    const r123::double2 a = r123::boxmuller(r[0], r[1]);
    const r123::double2 b = r123::boxmuller(r[2], r[3]);
    const double v[4] = {a.x, a.y, b.x, b.y};
    for (int j = 0; j < 4 && base + j < size; ++j) (*out)(base + j) = v[j];
  }
}

double RandomStream::Uniform(uint64_t step, uint64_t j, uint64_t slot) const {
  const auto r = Block(seed_, trial_, stream_, step, (slot << 32) + j / 4);
  return r123::u01fixedpt<double>(r[j % 4]);  // open at both ends: never 0 or 1
}

// Bailey (1994), "Polar generation of random variates with the t-distribution", Math. Comp.
// 62: draw (U, V) uniform on (-1, 1)^2 until W = U^2 + V^2 <= 1, then
// T = U sqrt(dof (W^(-2/dof) - 1) / W). Each coordinate uses its own slots for its tries.
void RandomStream::StudentT(uint64_t step, double dof, Vec* out) const {
  // The acceptance probability is pi/4 per try, so 64 tries fail with probability 1e-43.
  constexpr uint64_t kMaxTries = 64;
  for (int i = 0; i < out->size(); ++i) {
    double t = 0.0;
    for (uint64_t k = 0; k < kMaxTries; ++k) {
      const uint64_t slot = static_cast<uint64_t>(i) * kMaxTries + k;
      const double u = 2.0 * Uniform(step, 0, slot) - 1.0;
      const double v = 2.0 * Uniform(step, 1, slot) - 1.0;
      const double w = u * u + v * v;
      if (w > 1.0 || w == 0.0) continue;
      t = u * std::sqrt(dof * (std::pow(w, -2.0 / dof) - 1.0) / w);
      break;
    }
    (*out)(i) = t;
  }
}

}  // namespace alicebench
