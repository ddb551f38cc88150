// The controller interface every algorithm implements (the registry that makes one from an
// AlgorithmSpec is worker/experiment/algorithms.h). Our sign is the paper's: u = K x (Eq. (2)
// [defu]).
#ifndef ALICEBENCH_WORKER_CONTROLLERS_CONTROLLER_H_
#define ALICEBENCH_WORKER_CONTROLLERS_CONTROLLER_H_

#include <cstdint>
#include <string>
#include <vector>

#include "worker/linalg.h"
#include "worker/model/rng.h"
#include "worker/model/trial.h"

namespace alicebench {

struct PriorData;  // worker/controllers/dean/dean_protocol.h

class Controller {
 public:
  virtual ~Controller() = default;

  // Starts a new trial: forget all data. `own` is the algorithm's own random stream for it.
  // A controller object is reused across the trials of a task (set up once, solve many).
  virtual void Reset(const RandomStream& own) = 0;
  // The Dean protocol's prime rollout (SPEC section 4), after Reset and before t = 0: its data
  // are the algorithm's to keep. Most algorithms ignore it.
  virtual void Prime(const PriorData& /*prior*/) {}
  // The action u_t (size m) for the observed state x_t.
  virtual void Act(int64_t t, const Vec& x_t, Vec* u_t) = 0;
  // The state x_{t+1} that followed u_t.
  virtual void Observe(int64_t t, const Vec& x_next) = 0;
  // True once the algorithm cannot go on (the trial ends ALGORITHM_FAILED).
  virtual bool failed() const { return false; }
  // One row per design (solver call) of the current trial, for algorithms that solve a program
  // per epoch: the solver's status of every solve (alicebench run --dump-trial writes it as CSV).
  // Empty columns: the algorithm keeps no such log.
  struct DesignLog {
    std::vector<std::string> columns;
    std::vector<std::vector<std::string>> rows;
  };
  virtual DesignLog design_log() const { return {}; }

  const Counters& counters() const { return counters_; }

 protected:
  Counters counters_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_CONTROLLERS_CONTROLLER_H_
