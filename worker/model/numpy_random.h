// numpy's legacy generator, numpy.random.RandomState(seed), reproduced bit for bit: to replay
// draws that published code made with it (Dean et al. 2018's notebook draws its shared prime
// rollout with RandomState(45727)), not as a generator of our own (ours is Philox, rng.h).
//
// What numpy documents and does, as implemented here:
// - the bit generator is MT19937; an integer seed s in [0, 2^32) initialises it by Matsumoto and
//   Nishimura's init_genrand(s) (RandomState(s) with a scalar seed; the same recurrence as
//   std::mt19937's seed(s), whose outputs are the reference MT19937 outputs);
// - random_sample() (legacy double): two 32-bit outputs a, b -> ((a >> 5) 2^26 + (b >> 6)) /
//   2^53, a double in [0, 1) with 53 random bits;
// - standard_normal() (legacy Gaussian): Marsaglia's polar method on pairs of such doubles,
//   x_i = 2 u_i - 1, rejected while r^2 = x_1^2 + x_2^2 >= 1 or = 0; f = sqrt(-2 log(r^2) / r^2);
//   it returns f x_2 and caches f x_1 for the next call;
// - normal(loc, scale, size=k) is loc + scale * standard_normal(), k times in order.
#ifndef ALICEBENCH_WORKER_MODEL_NUMPY_RANDOM_H_
#define ALICEBENCH_WORKER_MODEL_NUMPY_RANDOM_H_

#include <cstdint>
#include <random>

namespace alicebench {

class NumpyRandomState {
 public:
  explicit NumpyRandomState(uint32_t seed) : mt_(seed) {}

  uint32_t NextUint32() { return static_cast<uint32_t>(mt_()); }
  // numpy.random.RandomState.random_sample(): 53-bit double in [0, 1).
  double RandomSample();
  // numpy.random.RandomState.standard_normal() (the legacy polar method with its cached value).
  double StandardNormal();

 private:
  std::mt19937 mt_;  // 32-bit MT19937: std::mt19937 is specified to be exactly that generator
  bool has_gauss_ = false;
  double gauss_ = 0.0;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_MODEL_NUMPY_RANDOM_H_
