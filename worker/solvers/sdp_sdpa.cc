// The SDPA 7.3 back end of worker/solvers/sdp.h (Debian libsdpa-dev, linked statically with MUMPS).
//
// SDPA's data are  min c'x  s.t.  X = sum_i F_i x_i - F_0  PSD,  paired with
//   max F_0 . Y  s.t.  F_i . Y = c_i, Y PSD.
// Ours is  F_0 + sum_i x_i F_i  PSD, so our constant is handed over negated, once, below.
#include <sdpa_call.h>

#include <mutex>

#include "absl/strings/str_cat.h"
#include "worker/solvers/sdp_internal.h"

namespace alicebench::sdp_internal {
namespace {

// SDPA keeps the work split of its Schur-complement threads in static members
// (sdpa::Newton::Column_Number, job_mutex): one solve at a time in the process.
std::mutex& SdpaMutex() {
  static std::mutex* mu = new std::mutex;
  return *mu;
}

const char* PhaseName(SDPA::PhaseType phase) {
  switch (phase) {
    case SDPA::noINFO:
      return "noINFO";
    case SDPA::pFEAS:
      return "pFEAS";
    case SDPA::dFEAS:
      return "dFEAS";
    case SDPA::pdFEAS:
      return "pdFEAS";
    case SDPA::pdINF:
      return "pdINF";
    case SDPA::pFEAS_dINF:
      return "pFEAS_dINF";
    case SDPA::pINF_dFEAS:
      return "pINF_dFEAS";
    case SDPA::pdOPT:
      return "pdOPT";
    case SDPA::pUNBD:
      return "pUNBD";
    case SDPA::dUNBD:
      return "dUNBD";
  }
  return "unknown";
}

// SDPA's bounds on the objective beyond which it declares a side unbounded (pUNBD / dUNBD).
// Its defaults (-1e5, 1e5) would call a feasible problem with a large optimum unbounded; our
// objectives are costs of order 1e1-1e4, and an optimum beyond 1e12 is "unbounded" for us too.
constexpr double kObjectiveBound = 1e12;

}  // namespace

absl::StatusOr<RawResult> SolveWithSdpa(const LmiProblem& problem,
                                        const std::vector<LmiProblem::Entry>& entries,
                                        const SdpOptions& options) {
  std::lock_guard<std::mutex> lock(SdpaMutex());
  SDPA sdpa;
  sdpa.setParameterType(SDPA::PARAMETER_DEFAULT);
  sdpa.setParameterMaxIteration(options.max_iterations);
  sdpa.setParameterEpsilonStar(options.tolerance);
  sdpa.setParameterEpsilonDash(options.tolerance);
  sdpa.setParameterLowerBound(-kObjectiveBound);
  sdpa.setParameterUpperBound(kObjectiveBound);
  sdpa.setDisplay(nullptr);
  sdpa.setResultFile(nullptr);
  // The engine parallelises across trials; a solve uses one thread.
  sdpa.setNumThreads(1);

  const int m = problem.num_variables();
  sdpa.inputConstraintNumber(m);
  sdpa.inputBlockNumber(problem.num_blocks());
  for (int l = 0; l < problem.num_blocks(); ++l) {
    const bool diagonal = problem.block_kind(l) == LmiProblem::BlockKind::kDiagonal;
    // SDPA writes an LP block's size negated (its file format's convention).
    sdpa.inputBlockSize(l + 1, diagonal ? -problem.block_size(l) : problem.block_size(l));
    sdpa.inputBlockType(l + 1, diagonal ? SDPA::LP : SDPA::SDP);
  }
  sdpa.initializeUpperTriangleSpace();
  for (int i = 0; i < m; ++i) {
    if (problem.objective()(i) != 0.0) sdpa.inputCVec(i + 1, problem.objective()(i));
  }
  for (const LmiProblem::Entry& e : entries) {
    // SDPA's form is sum F_i x_i - F_0: our constant enters negated.
    const double value = e.var == -1 ? -e.value : e.value;
    sdpa.inputElement(e.var + 1, e.block + 1, e.i + 1, e.j + 1, value);
  }
  sdpa.initializeUpperTriangle();
  sdpa.initializeSolve();
  sdpa.solve();

  RawResult out;
  const SDPA::PhaseType phase = sdpa.getPhaseValue();
  out.library_status = absl::StrCat("sdpa ", PhaseName(phase));
  out.iterations = sdpa.getIteration();
  out.primal_objective = sdpa.getPrimalObj();
  out.dual_objective = sdpa.getDualObj();
  const double* x = sdpa.getResultXVec();
  out.x = Vec(m);
  for (int i = 0; i < m; ++i) out.x(i) = x[i];
  // SDPA 7.3's XMat is the slack sum F_i x_i - F_0; YMat is the equality-form matrix, our
  // multiplier Y (tests/worker/solvers/sdp_test.cc checks it on a problem with a known dual).
  for (int l = 0; l < problem.num_blocks(); ++l) {
    const int size = problem.block_size(l);
    const double* Y = sdpa.getResultYMat(l + 1);
    Mat D = Mat::Zero(size, size);
    if (problem.block_kind(l) == LmiProblem::BlockKind::kDiagonal) {
      for (int i = 0; i < size; ++i) D(i, i) = Y[i];
    } else {
      for (int i = 0; i < size; ++i)
        for (int j = 0; j < size; ++j) D(i, j) = Y[i * size + j];
    }
    out.dual.push_back(std::move(D));
  }
  switch (phase) {
    case SDPA::pdOPT:
      out.status = SdpStatus::kOptimal;
      break;
    case SDPA::pdFEAS:
      out.status = SdpStatus::kNearOptimal;
      break;
    // SDPA 7.3 names its phases after the equality-form side (F_i . Y = c_i): "primal
    // feasible, dual infeasible" is our LMI being infeasible (tests/worker/solvers/sdp_test.cc checks
    // this on problems whose answer is known).
    case SDPA::pFEAS_dINF:
    case SDPA::pUNBD:
      out.status = SdpStatus::kInfeasible;
      break;
    case SDPA::pdINF:
      out.status = SdpStatus::kBothInfeasible;
      break;
    case SDPA::pINF_dFEAS:
    case SDPA::dUNBD:
      out.status = SdpStatus::kUnbounded;
      break;
    case SDPA::noINFO:
    case SDPA::pFEAS:
    case SDPA::dFEAS:
      out.status = out.iterations >= options.max_iterations ? SdpStatus::kIterationLimit
                                                            : SdpStatus::kNumericalFailure;
      break;
  }
  sdpa.terminate();
  return out;
}

}  // namespace alicebench::sdp_internal
