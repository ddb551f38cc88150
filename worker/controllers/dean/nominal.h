// Certainty equivalence with exploration: Dean et al.'s NominalStrategy (SPEC section 4).
//
// Epoch i lasts L_i steps; at its end K = LQR gain of the ridge estimate (A_hat, B_hat) on all
// data so far (prime included); during it u_t = K x_t + sigma_i g_t, g_t ~ N(0, I):
//   LINEAR       L_i = M (i + 1),  sigma_i = sigma_explore (i + 1)^(-1/3)     (the notebook)
//   EXPONENTIAL  L_i = M 2^i,      sigma_i = sigma_explore 2^(-i/6)
// with M = epoch_multiplier = 10 and sigma_explore = 0.1 in their notebook.
#ifndef ALICEBENCH_WORKER_CONTROLLERS_DEAN_NOMINAL_H_
#define ALICEBENCH_WORKER_CONTROLLERS_DEAN_NOMINAL_H_

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "worker/controllers/controller.h"
#include "worker/controllers/dean/dean_protocol.h"

namespace alicebench {

struct NominalConfig {
  double reg = kDefaultRidge;
  double sigma_explore = 0.1;
  int64_t epoch_multiplier = 10;
  bool exponential = false;
};

// Checks the parameters; InvalidArgument names "<field>.<parameter>".
absl::StatusOr<NominalConfig> MakeNominalConfig(const v1::NominalParams& p,
                                                const std::string& field);

// The schedule of epoch i >= 0 (their _epoch_length and _explore_stddev).
int64_t NominalEpochLength(const NominalConfig& c, int64_t epoch);
double NominalExploreStddev(const NominalConfig& c, int64_t epoch);

class NominalController final : public DeanAdaptiveController {
 public:
  NominalController(const NominalConfig& c, int n, int m, Mat Q, Mat R);

 protected:
  absl::StatusOr<Mat> Design(const RandomStream& rs, uint64_t step) override;
  bool EpochEnds() const override;
  void Explore(int64_t t, Vec* u_t) override;

 private:
  NominalConfig config_;
  Vec noise_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_CONTROLLERS_DEAN_NOMINAL_H_
