// Thompson sampling: Dean et al.'s TSStrategy (SPEC section 4), after Figure 1 of Abeille &
// Lazaric (2017) as their python/ts.py implements it.
//
// At each epoch end (and after the prime): theta_hat, V_n and eps as ofu (ofu.h); draw theta
// uniformly from C = { theta : tr((theta - theta_hat) V_n (theta - theta_hat)') <= eps } by
//   eta ~ N(0, I) (n x (n+m)),  eta <- eta U^{1/d} / ||eta||_F,  U ~ U(0, 1),  d = n(n+m),
//   theta = theta_hat + sqrt(eps) eta V_n^{-1/2}
// (uniform in the unit Frobenius ball, mapped onto C), kept when it lies in C (rejection, at
// most max_tries; in exact arithmetic the first try is always inside); K = LQR gain of theta.
// A new epoch starts once more than 10 steps have passed and (det V > 2 det V_last or the epoch
// has lasted tau = 500 steps).
#ifndef ALICEBENCH_WORKER_CONTROLLERS_DEAN_TS_H_
#define ALICEBENCH_WORKER_CONTROLLERS_DEAN_TS_H_

#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "worker/controllers/dean/dean_protocol.h"
#include "worker/controllers/dean/estimation.h"

namespace alicebench {

class EllipsoidSampler {
 public:
  // REQUIRES: V symmetric (n+m) x (n+m); eps >= 0. ok() is false when V is not PD enough for
  // V^{-1/2} (their pd_inv_sqrt asserts eigenvalues >= 1e-8).
  EllipsoidSampler(Mat center, const Mat& V, double eps);
  bool ok() const { return ok_; }
  // A uniform draw from C; try k uses rs.Normals(step, ., slot_base + 2k) and
  // rs.Uniform(step, 0, slot_base + 2k + 1). nullopt after max_tries rejections. *tries (if
  // given) receives the number of tries used.
  std::optional<Mat> Draw(const RandomStream& rs, uint64_t step, uint64_t slot_base,
                          int64_t max_tries, int64_t* tries = nullptr) const;
  // tr((theta - c) V (theta - c)').
  double Distance2(const Mat& theta) const;

 private:
  Mat c_, V_, V_inv_sqrt_;
  double eps_;
  bool ok_ = true;
};

struct TsConfig {
  double reg = kDefaultRidge;
  int64_t tau = 500;
  int64_t max_tries = 100'000;
  int64_t min_epoch_length = 10;
  double det_factor = 2.0;
};

absl::StatusOr<TsConfig> MakeTsConfig(const v1::TsParams& p, const std::string& field);

class TsController final : public DeanBoundedController {
 public:
  TsController(const TsConfig& c, ErrorBoundSource bounds, int n, int m, Mat Q, Mat R);

 protected:
  absl::StatusOr<Mat> Design(const RandomStream& rs, uint64_t step) override;
  bool EpochEnds() const override;
  void OnEpochEnd() override;

 private:
  TsConfig config_;
  double log_det_last_ = 0.0;
  double log_det_factor_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_CONTROLLERS_DEAN_TS_H_
