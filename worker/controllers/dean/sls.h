// The robust adaptive baselines of Dean, Mania, Matni, Recht and Tu (NeurIPS 2018): sls_fir and
// sls_cl, whose designs are worker/solvers/sls_synthesis.h; SPEC section 4.
#ifndef ALICEBENCH_WORKER_CONTROLLERS_DEAN_SLS_H_
#define ALICEBENCH_WORKER_CONTROLLERS_DEAN_SLS_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "alicebench/v1/spec.pb.h"
#include "worker/controllers/controller.h"
#include "worker/controllers/dean/dean_protocol.h"
#include "worker/controllers/dean/estimation.h"
#include "worker/controllers/dean/nominal.h"
#include "worker/linalg.h"
#include "worker/solvers/sls_synthesis.h"

namespace alicebench {

// The adaptive controllers (their SLS_FIRStrategy and SLS_CommonLyapunovStrategy) on the Dean
// protocol (dean_protocol.h). At the prime's end and at every epoch end: ridge estimate on all
// data, error bounds (ORACLE: the true errors, as their code; or BOOTSTRAP), the SDP.
// Epochs and exploration are nominal's (their _should_terminate_epoch and _get_input are the
// same code): epoch i lasts M (i + 1), u_t = (feedback) + sigma_explore (i + 1)^(-1/3) g_t.
// A design that is not usable keeps the current controller (counted in Counters::fallbacks;
// INFEASIBLE ends also in infeasible_steps, ITERATION_LIMIT in max_iter_steps); without any
// controller (the prime's design failed) the trial ends ALGORITHM_FAILED.

// One design attempt, kept for every attempt of the trial (the status of every solve).
struct DesignRecord {
  int64_t step = -1;  // the step t after which it was made; -1: on the prime's data
  int64_t epoch = 0;  // the epoch it starts
  double eps_A = 0.0, eps_B = 0.0;
  bool call_failed = false;  // the synthesis call itself failed (error below); no design
  std::string error;
  DesignOutcome outcome;
};

// The records as a Controller::DesignLog: step, epoch, eps_A, eps_B, status (SdpStatusName, or
// CALL_FAILED), library_status, path, usable, iterations, seconds, num_variables, error.
Controller::DesignLog DesignLogOf(const std::vector<DesignRecord>& records);

struct SlsFirConfig {
  NominalConfig schedule;  // reg, sigma_explore, epoch_multiplier, epoch schedule
  SlsFirOptions synthesis;
};
struct SlsClConfig {
  NominalConfig schedule;
  SlsClOptions synthesis;
};

// Check the parameters; InvalidArgument names "<field>.<parameter>".
absl::StatusOr<SlsFirConfig> MakeSlsFirConfig(const v1::SlsFirParams& p, const std::string& field);
absl::StatusOr<SlsClConfig> MakeSlsClConfig(const v1::SlsClParams& p, const std::string& field);

// What the two controllers share: nominal's epochs and exploration, the design log, and the
// prologue of every design (the estimate, its error bounds, the robust synthesis problem); each
// brings its synthesis.
class SlsController : public DeanBoundedController {
 public:
  void Reset(const RandomStream& own) override;

  const std::vector<DesignRecord>& designs() const { return designs_; }
  DesignLog design_log() const override { return DesignLogOf(designs_); }

 protected:
  SlsController(const NominalConfig& schedule, ErrorBoundSource bounds, int n, int m, Mat Q, Mat R);

  // The gain played after a design for `problem` (u = K x, or D_k of a dynamic controller). It
  // records the attempt (Record) made after step `at` with bounds `eb`.
  virtual absl::StatusOr<Mat> Synthesize(const RobustSynthesisProblem& problem, int64_t at,
                                         const ErrorBounds& eb) = 0;
  // Keeps the record of one attempt, and moves the counters it moves.
  void Record(const absl::StatusOr<DesignOutcome>& outcome, int64_t at, const ErrorBounds& eb);

 private:
  absl::StatusOr<Mat> Design(const RandomStream& rs, uint64_t step) final;
  bool EpochEnds() const final;
  void Explore(int64_t t, Vec* u_t) final;

  NominalConfig schedule_;
  Vec noise_;
  std::vector<DesignRecord> designs_;
};

class SlsFirController final : public SlsController {
 public:
  SlsFirController(const SlsFirConfig& config, ErrorBoundSource bounds, int n, int m, Mat Q, Mat R);
  void Reset(const RandomStream& own) override;

  // The controller being played (meaningful once failed() is false).
  const DynamicController& controller() const { return controller_; }

 protected:
  absl::StatusOr<Mat> Synthesize(const RobustSynthesisProblem& problem, int64_t at,
                                 const ErrorBounds& eb) override;
  // u_t = C_k psi_t + D_k x_t, psi_{t+1} = A_k psi_t + B_k x_t. Like their code, psi carries
  // over when a new design replaces the old one (same dimension) and starts at 0 each trial.
  void Feedback(int64_t t, const Vec& x_t, Vec* u_t) override;

 private:
  SlsFirOptions synthesis_;
  DynamicController controller_;
  Vec psi_, psi_next_;
};

class SlsClController final : public SlsController {
 public:
  SlsClController(const SlsClConfig& config, ErrorBoundSource bounds, int n, int m, Mat Q, Mat R);

 protected:
  absl::StatusOr<Mat> Synthesize(const RobustSynthesisProblem& problem, int64_t at,
                                 const ErrorBounds& eb) override;

 private:
  SlsClOptions synthesis_;
};

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_CONTROLLERS_DEAN_SLS_H_
