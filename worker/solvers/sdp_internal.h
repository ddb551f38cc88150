// Internal to worker/solvers/sdp.cc: the two library back ends, each in its own translation unit so that
// the libraries' headers (SDPA's `using namespace std` and macros, CSDP's global enum and index
// macros) never meet each other or the rest of the engine.
#ifndef ALICEBENCH_WORKER_SOLVERS_SDP_INTERNAL_H_
#define ALICEBENCH_WORKER_SOLVERS_SDP_INTERNAL_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "worker/solvers/sdp.h"

namespace alicebench::sdp_internal {

struct RawResult {
  SdpStatus status = SdpStatus::kNumericalFailure;
  std::string library_status;
  Vec x;
  std::vector<Mat> dual;          // Y_l per block (see SdpSolution::dual)
  double primal_objective = 0.0;  // c'x as the library reports it
  double dual_objective = 0.0;
  int iterations = -1;  // -1 when the library does not report it (CSDP)
};

// REQUIRES: problem.Validate().ok(); `entries` == problem.Canonical().
// Each takes its library's process-wide lock for the duration of the call.
absl::StatusOr<RawResult> SolveWithSdpa(const LmiProblem& problem,
                                        const std::vector<LmiProblem::Entry>& entries,
                                        const SdpOptions& options);
absl::StatusOr<RawResult> SolveWithCsdp(const LmiProblem& problem,
                                        const std::vector<LmiProblem::Entry>& entries,
                                        const SdpOptions& options);

}  // namespace alicebench::sdp_internal

#endif  // ALICEBENCH_WORKER_SOLVERS_SDP_INTERNAL_H_
