// The optimal controller: u = K*(A_t) x, the LQR that knows A (the tracking oracle when A_t
// varies). It plays the same gains on the same states as the comparator, so its pathwise regret
// is exactly zero.
#ifndef ALICEBENCH_WORKER_CONTROLLERS_OPTIMAL_H_
#define ALICEBENCH_WORKER_CONTROLLERS_OPTIMAL_H_

#include <cstdint>

#include "worker/controllers/controller.h"
#include "worker/linalg.h"
#include "worker/model/dynamics.h"
#include "worker/model/rng.h"

namespace alicebench {

class OptimalController final : public Controller {
 public:
  // `dynamics` (the algorithm's schedule) must outlive the controller.
  explicit OptimalController(const Dynamics& dynamics) : dynamics_(dynamics) {}
  void Reset(const RandomStream&) override { counters_ = Counters{}; }
  void Act(int64_t t, const Vec& x_t, Vec* u_t) override {
    u_t->noalias() = dynamics_.ComparatorGain(t).lazyProduct(x_t);
  }
  void Observe(int64_t, const Vec&) override {}

 private:
  const Dynamics& dynamics_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_CONTROLLERS_OPTIMAL_H_
