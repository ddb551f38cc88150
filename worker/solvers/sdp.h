// A thin, typed wrapper over the SDP libraries Debian ships: CSDP 6.2 (libsdp-dev, the default)
// and SDPA 7.3 (libsdpa-dev). Both solve the same standard form, written here as
//
//   minimise  c'x   over x in R^m
//   s.t.      G_l(x) = F_{l,0} + sum_i x_i F_{l,i}  is PSD,   l = 0 .. L-1
//
// with block-diagonal structure: each block l is either a symmetric SDP block or a diagonal (LP)
// block, whose entries must each be >= 0. The F's are sparse and symmetric; only the upper
// triangle (i <= j) is given, an entry (i, j) standing for both (i, j) and (j, i).
//
// Two kinds of failure are kept apart (as in OSQP):
//   - "the call failed": the problem is malformed (an index out of range, a variable that
//     appears in no block, a non-finite number) or the library could not be run. SolveLmi
//     returns a non-OK absl::Status naming the field; nothing is solved.
//   - "the solve ended": SolveLmi returns an SdpSolution whose `status` says how (optimal,
//     infeasible, unbounded, near optimal, iteration cap, numerical trouble), together with the
//     library's own status word, so every solve's ending can be recorded.
//
// Thread safety: both libraries keep solver state in static variables (SDPA's
// sdpa::Newton::Column_Number and its job mutex; CSDP's `static double **work` in op_o.c), so
// two solves with the same library must never run at once. SolveLmi serialises the calls to each
// library with a process-wide mutex; callers may call it from any thread.
#ifndef ALICEBENCH_WORKER_SOLVERS_SDP_H_
#define ALICEBENCH_WORKER_SOLVERS_SDP_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "worker/linalg.h"

namespace alicebench {

enum class SdpLibrary { kSdpa, kCsdp };
const char* SdpLibraryName(SdpLibrary library);

// Makes the BLAS under the SDP libraries single-threaded and stops the threads it started, if
// that BLAS is OpenBLAS (found with dlsym; any other BLAS is left alone). alicebench runs one
// solve per trial thread, so BLAS threads only compete with the trials, and OpenBLAS's pthread
// build (Debian 12's libblas.so.3) starts a thread per core at load that spins in sched_yield
// (docs/sdp-solvers.md has the measurements). Call it first thing in main(). When the user
// sets OPENBLAS_NUM_THREADS, nothing is done. Returns true if it changed anything.
bool LimitBlasToOneThread();

// How a solve ended (the call itself worked).
enum class SdpStatus {
  kOptimal,           // primal and dual feasible and the gap below the tolerance
  kNearOptimal,       // stopped feasible, gap above the tolerance (SDPA pdFEAS, CSDP code 3)
  kInfeasible,        // no x makes every G_l(x) PSD (the library found a dual certificate)
  kUnbounded,         // c'x is unbounded below on the feasible set
  kBothInfeasible,    // neither the problem nor its dual (below) has a solution (SDPA pdINF)
  kIterationLimit,    // the iteration cap was hit before any of the above
  kNumericalFailure,  // the library gave up (lack of progress, singular matrices, NaN)
};
const char* SdpStatusName(SdpStatus status);

class LmiProblem {
 public:
  enum class BlockKind { kSdp, kDiagonal };

  // REQUIRES: num_variables >= 1.
  explicit LmiProblem(int num_variables);

  // A new block of the given size (>= 1); returns its index.
  int AddSdpBlock(int size);
  int AddDiagonalBlock(int size);

  // c_var += value.
  void AddObjective(int var, double value);
  // F_{block,0}(i, j) += value (and (j, i) when i != j). Entries given twice add up.
  void AddConstant(int block, int i, int j, double value);
  // F_{block,var}(i, j) += value (and (j, i) when i != j).
  void AddCoefficient(int var, int block, int i, int j, double value);

  int num_variables() const { return num_variables_; }
  int num_blocks() const { return static_cast<int>(block_size_.size()); }
  int block_size(int block) const { return block_size_[block]; }
  BlockKind block_kind(int block) const { return block_kind_[block]; }
  const Vec& objective() const { return c_; }

  // One entry of a constant (var == -1) or of a coefficient matrix. After Canonical(): sorted by
  // (var, block, i, j), duplicates summed, i <= j, exact zeros dropped.
  struct Entry {
    int var;  // -1 for F_{block,0}
    int block;
    int i, j;
    double value;
  };
  const std::vector<Entry>& entries() const { return entries_; }

  // OK, or InvalidArgument naming what is wrong ("entry 12: block 3 out of range [0, 2)",
  // "variable 7 appears in no block", "entry 4: non-finite value").
  absl::Status Validate() const;
  // The entries in canonical order (see Entry). REQUIRES: Validate().ok().
  std::vector<Entry> Canonical() const;

  // G_l(x) as a dense symmetric matrix (a diagonal block as a diagonal matrix), for checks.
  Mat Evaluate(int block, const Vec& x) const;

 private:
  int num_variables_;
  std::vector<int> block_size_;
  std::vector<BlockKind> block_kind_;
  Vec c_;
  std::vector<Entry> entries_;
};

struct SdpOptions {
  // CSDP by default: on the SLS problems it is faster than SDPA at equal accuracy, and SDPA
  // writes diagnostics to std::cout that cannot be turned off (docs/sdp-solvers.md, "Why CSDP").
  SdpLibrary library = SdpLibrary::kCsdp;
  // Interior-point iterations before giving up; both libraries default to 100 and our problems
  // converge in 10-20.
  int max_iterations = 100;
  // Relative duality gap and relative feasibility at which the solve stops as optimal (SDPA's
  // epsilonStar/epsilonDash, CSDP's objtol/axtol/atytol). 1e-7 is SDPA's default; with it the FIR
  // SLS optimum agrees with an independent cvxopt solve to 4e-8 relative (docs/sdp-solvers.md).
  double tolerance = 1e-7;
};

struct SdpSolution {
  SdpStatus status = SdpStatus::kNumericalFailure;
  std::string library_status;     // the library's own word: SDPA's phase ("pdOPT"), CSDP's code
  Vec x;                          // the final iterate (meaningful for kOptimal / kNearOptimal)
  double primal_objective = 0.0;  // c'x
  double dual_objective = 0.0;    // the dual bound the library reports
  int iterations = 0;
  double seconds = 0.0;  // wall time of the library call (excluding waiting for the lock)
  // The dual matrices Y_l >= 0 (one per block; a diagonal block's as a diagonal matrix) of
  //   maximise  -sum_l <F_{l,0}, Y_l>   s.t.  sum_l <F_{l,i}, Y_l> = c_i  (i = 0 .. m-1),
  // the problem both libraries solve alongside ours. A problem posed in this equality form
  // ("minimise <C, Y> s.t. <A_i, Y> = b_i, Y >= 0") is solved by handing over F_0 = C,
  // F_i = A_i, c = b and reading Y here; its optimum is -c'x.
  std::vector<Mat> dual;
  // The smallest eigenvalue of G_l(x) over all blocks, relative to max(1, max ||F_{l,0}||): a
  // check on the returned point that does not trust the library.
  double min_eigenvalue = 0.0;
};

// Solves `problem` with options.library. A non-OK status means the call failed (see above).
absl::StatusOr<SdpSolution> SolveLmi(const LmiProblem& problem, const SdpOptions& options = {});

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_SOLVERS_SDP_H_
