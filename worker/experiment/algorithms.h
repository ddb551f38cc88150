// The registry of algorithms: for each kind of AlgorithmSpec.params, its name, its information
// contract, and its factory. A factory checks the algorithm's parameters once, when the
// experiment is created, and then makes any number of controllers without checking again.
//
// A new algorithm: its controller (and the MakeXConfig that checks its parameters) in
// worker/controllers/ or worker/controllers/dean/, and one entry in algorithms.cc.
#ifndef ALICEBENCH_WORKER_EXPERIMENT_ALGORITHMS_H_
#define ALICEBENCH_WORKER_EXPERIMENT_ALGORITHMS_H_

#include <functional>
#include <memory>

#include "absl/status/statusor.h"
#include "alicebench/v1/spec.pb.h"
#include "worker/controllers/controller.h"

namespace alicebench {

class Experiment;  // worker/experiment/experiment.h

// A fresh controller of one algorithm; it refers to the experiment, which must outlive it.
using ControllerFactory = std::function<std::unique_ptr<Controller>()>;

// What the algorithm declares it is given (stored with every result).
v1::InformationContract ContractFor(const v1::AlgorithmSpec& spec);

// Checks the parameters of e.algorithms()[algorithm] against the experiment and returns the
// factory of its controllers, which hands each only what its contract allows. InvalidArgument
// naming "algorithms[i].<field>" for parameters that are out of range. Called by
// Experiment::Create once the experiment's schedules and prime are built.
absl::StatusOr<ControllerFactory> MakeControllerFactory(const Experiment& e, int algorithm);

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_EXPERIMENT_ALGORITHMS_H_
