// Dynamics: one A_t schedule and its comparator. Experiment::Create builds them
// (worker/experiment/experiment.h); the runner and the algorithms that know A read them.
#ifndef ALICEBENCH_WORKER_MODEL_DYNAMICS_H_
#define ALICEBENCH_WORKER_MODEL_DYNAMICS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "worker/linalg.h"

namespace alicebench {

class Experiment;  // worker/experiment/experiment.h

// One A_t schedule and its comparator (the LQR gain, or the tracking oracle when A_t varies).
//
// A drifting schedule has one A_t and one DARE solution per step: that is horizon x n^3 work and
// horizon x (n^2 + n m) doubles, too much to pay while a request is validated. Experiment::Create
// solves only what the spec itself holds (one DARE per constant segment, and the first and last
// step of each drifting one); the per-step part is computed once, on first need, by
// Experiment::Prepare() (the job's first task). A(t) and ComparatorGain(t) of a time-varying
// schedule REQUIRE a successful Prepare().
class Dynamics {
 public:
  // A_t for 0 <= t < T.
  const Mat& A(int64_t t) const { return A_[time_varying_ ? index_[t] : 0]; }
  // A_0, available without Prepare().
  const Mat& A_initial() const { return A_initial_; }
  // The comparator's gain at step t: K* of the DARE with (A_t, B, Q, R), u = K x. Constant when
  // A is; the tracking oracle (re-solved whenever A_t changes) otherwise.
  const Mat& ComparatorGain(int64_t t) const { return gain_[time_varying_ ? index_[t] : 0]; }
  bool time_varying() const { return time_varying_; }
  // P and K* of A_0; J* = tr(P W) (DEAN) or tr(P W)/2 (ALICE), W = diag(sigma^2). J* is NaN
  // when A_t varies: R_avg is then not defined (SPEC section 2).
  const Mat& P_star() const { return P_star_; }
  const Mat& K_star() const { return K_star_; }
  double J_star() const { return J_star_; }

  // The piecewise-affine form of a schedule: A_t = A + (t - start) D on a segment.
  struct Segment {
    int64_t start = 0;
    Mat A;
    Mat D;              // empty: no drift
    std::string field;  // the spec field A_t of this segment comes from (for messages)
  };

 private:
  friend class Experiment;
  bool time_varying_ = false;
  std::string field_;  // "system" or "algorithms[i].system"
  std::vector<Segment> segments_;
  Mat A_initial_;
  std::vector<Mat> A_;          // the distinct A_t, in order of first use (after Prepare)
  std::vector<Mat> gain_;       // K*(A_) for each
  std::vector<int32_t> index_;  // step t -> index into A_ (empty when constant)
  Mat P_star_, K_star_;
  double J_star_ = 0.0;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_MODEL_DYNAMICS_H_
