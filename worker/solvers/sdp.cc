#include "worker/solvers/sdp.h"

#include <dlfcn.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "worker/common/status_macros.h"
#include "worker/solvers/sdp_internal.h"

namespace alicebench {

bool LimitBlasToOneThread() {
  if (std::getenv("OPENBLAS_NUM_THREADS") != nullptr) return false;
  // OpenBLAS's C API (cblas.h) and its fork handler's shutdown, resolved at run time so that
  // another BLAS behind libblas.so.3 (reference, BLIS) links and runs unchanged.
  using SetThreads = void (*)(int);
  using Shutdown = int (*)();
  auto set_threads =
      reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  auto shutdown = reinterpret_cast<Shutdown>(dlsym(RTLD_DEFAULT, "blas_thread_shutdown_"));
  if (set_threads == nullptr) return false;
  set_threads(1);  // no call forks work to threads from here on
  // Joins the spinning threads; only a call that forked work again would restart them.
  if (shutdown != nullptr) shutdown();
  return true;
}

const char* SdpLibraryName(SdpLibrary library) {
  switch (library) {
    case SdpLibrary::kSdpa:
      return "sdpa";
    case SdpLibrary::kCsdp:
      return "csdp";
  }
  return "unknown";
}

const char* SdpStatusName(SdpStatus status) {
  switch (status) {
    case SdpStatus::kOptimal:
      return "OPTIMAL";
    case SdpStatus::kNearOptimal:
      return "NEAR_OPTIMAL";
    case SdpStatus::kInfeasible:
      return "INFEASIBLE";
    case SdpStatus::kUnbounded:
      return "UNBOUNDED";
    case SdpStatus::kBothInfeasible:
      return "BOTH_INFEASIBLE";
    case SdpStatus::kIterationLimit:
      return "ITERATION_LIMIT";
    case SdpStatus::kNumericalFailure:
      return "NUMERICAL_FAILURE";
  }
  return "UNKNOWN";
}

LmiProblem::LmiProblem(int num_variables)
    : num_variables_(num_variables), c_(Vec::Zero(std::max(num_variables, 0))) {}

int LmiProblem::AddSdpBlock(int size) {
  block_size_.push_back(size);
  block_kind_.push_back(BlockKind::kSdp);
  return num_blocks() - 1;
}

int LmiProblem::AddDiagonalBlock(int size) {
  block_size_.push_back(size);
  block_kind_.push_back(BlockKind::kDiagonal);
  return num_blocks() - 1;
}

void LmiProblem::AddObjective(int var, double value) {
  // An out-of-range index is kept as an entry so that Validate() can name it.
  if (var >= 0 && var < num_variables_) {
    c_(var) += value;
  } else {
    entries_.push_back({var, -1, 0, 0, value});
  }
}

void LmiProblem::AddConstant(int block, int i, int j, double value) {
  entries_.push_back({-1, block, std::min(i, j), std::max(i, j), value});
}

void LmiProblem::AddCoefficient(int var, int block, int i, int j, double value) {
  // var == -1 would silently become a constant; keep it distinguishable for Validate().
  entries_.push_back({var < 0 ? -2 : var, block, std::min(i, j), std::max(i, j), value});
}

absl::Status LmiProblem::Validate() const {
  if (num_variables_ < 1) {
    return absl::InvalidArgumentError(
        absl::StrCat("num_variables: must be >= 1, got ", num_variables_));
  }
  if (block_size_.empty()) return absl::InvalidArgumentError("blocks: the problem has none");
  for (int l = 0; l < num_blocks(); ++l) {
    if (block_size_[l] < 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("blocks[", l, "]: size must be >= 1, got ", block_size_[l]));
    }
  }
  for (int i = 0; i < num_variables_; ++i) {
    if (!std::isfinite(c_(i))) {
      return absl::InvalidArgumentError(absl::StrCat("objective[", i, "]: non-finite value"));
    }
  }
  std::vector<bool> used(num_variables_, false);
  for (size_t e = 0; e < entries_.size(); ++e) {
    const Entry& en = entries_[e];
    if (en.block == -1) {
      return absl::InvalidArgumentError(
          absl::StrCat("objective: variable ", en.var, " out of range [0, ", num_variables_, ")"));
    }
    if (en.var < -1 || en.var >= num_variables_) {
      return absl::InvalidArgumentError(absl::StrCat("entry ", e, ": variable ", en.var,
                                                     " out of range [0, ", num_variables_, ")"));
    }
    if (en.block < 0 || en.block >= num_blocks()) {
      return absl::InvalidArgumentError(
          absl::StrCat("entry ", e, ": block ", en.block, " out of range [0, ", num_blocks(), ")"));
    }
    const int size = block_size_[en.block];
    if (en.i < 0 || en.j >= size) {
      return absl::InvalidArgumentError(absl::StrCat("entry ", e, ": index (", en.i, ", ", en.j,
                                                     ") outside block ", en.block, " of size ",
                                                     size));
    }
    if (block_kind_[en.block] == BlockKind::kDiagonal && en.i != en.j) {
      return absl::InvalidArgumentError(absl::StrCat("entry ", e, ": off-diagonal (", en.i, ", ",
                                                     en.j, ") in diagonal block ", en.block));
    }
    if (!std::isfinite(en.value)) {
      return absl::InvalidArgumentError(absl::StrCat("entry ", e, ": non-finite value"));
    }
    if (en.var >= 0 && en.value != 0.0) used[en.var] = true;
  }
  for (int i = 0; i < num_variables_; ++i) {
    // Both libraries reject (CSDP: exit(206)) a variable with an empty coefficient matrix.
    if (!used[i]) {
      return absl::InvalidArgumentError(absl::StrCat("variable ", i, " appears in no block"));
    }
  }
  return absl::OkStatus();
}

std::vector<LmiProblem::Entry> LmiProblem::Canonical() const {
  std::vector<Entry> sorted = entries_;
  std::sort(sorted.begin(), sorted.end(), [](const Entry& a, const Entry& b) {
    return std::tie(a.var, a.block, a.i, a.j) < std::tie(b.var, b.block, b.i, b.j);
  });
  std::vector<Entry> out;
  out.reserve(sorted.size());
  for (const Entry& e : sorted) {
    if (!out.empty() && out.back().var == e.var && out.back().block == e.block &&
        out.back().i == e.i && out.back().j == e.j) {
      out.back().value += e.value;
    } else {
      out.push_back(e);
    }
  }
  out.erase(std::remove_if(out.begin(), out.end(), [](const Entry& e) { return e.value == 0.0; }),
            out.end());
  return out;
}

Mat LmiProblem::Evaluate(int block, const Vec& x) const {
  const int size = block_size_[block];
  Mat G = Mat::Zero(size, size);
  for (const Entry& e : entries_) {
    if (e.block != block) continue;
    const double scale = e.var == -1 ? 1.0 : x(e.var);
    G(e.i, e.j) += scale * e.value;
    if (e.i != e.j) G(e.j, e.i) += scale * e.value;
  }
  return G;
}

absl::StatusOr<SdpSolution> SolveLmi(const LmiProblem& problem, const SdpOptions& options) {
  AB_RETURN_IF_ERROR(problem.Validate());
  if (options.max_iterations < 1) {
    return absl::InvalidArgumentError("options.max_iterations: must be >= 1");
  }
  if (!(options.tolerance > 0.0 && options.tolerance < 1.0)) {
    return absl::InvalidArgumentError("options.tolerance: must be in (0, 1)");
  }
  const std::vector<LmiProblem::Entry> entries = problem.Canonical();

  const auto start = std::chrono::steady_clock::now();
  absl::StatusOr<sdp_internal::RawResult> raw =
      options.library == SdpLibrary::kSdpa ? sdp_internal::SolveWithSdpa(problem, entries, options)
                                           : sdp_internal::SolveWithCsdp(problem, entries, options);
  const auto stop = std::chrono::steady_clock::now();
  if (!raw.ok()) return raw.status();

  SdpSolution out;
  out.status = raw->status;
  out.library_status = std::move(raw->library_status);
  out.x = std::move(raw->x);
  out.dual = std::move(raw->dual);
  // c'x from the returned point (both libraries agree with it; computed here so that the
  // meaning does not depend on which side a library calls primal).
  out.primal_objective = raw->x.size() == problem.num_variables() ? problem.objective().dot(raw->x)
                                                                  : raw->primal_objective;
  out.dual_objective = raw->dual_objective;
  out.iterations = raw->iterations;
  out.seconds = std::chrono::duration<double>(stop - start).count();

  // An independent check of the returned point: the least eigenvalue over the blocks.
  if (out.x.size() == problem.num_variables() && out.x.allFinite()) {
    out.min_eigenvalue = std::numeric_limits<double>::infinity();
    for (int l = 0; l < problem.num_blocks(); ++l) {
      const Mat G = problem.Evaluate(l, out.x);
      const Mat F0 = problem.Evaluate(l, Vec::Zero(problem.num_variables()));
      const double scale = std::max(1.0, F0.cwiseAbs().maxCoeff());
      const double lambda_min =
          problem.block_kind(l) == LmiProblem::BlockKind::kDiagonal
              ? G.diagonal().minCoeff()
              : Eigen::SelfAdjointEigenSolver<Mat>(G, Eigen::EigenvaluesOnly).eigenvalues()(0);
      out.min_eigenvalue = std::min(out.min_eigenvalue, lambda_min / scale);
    }
  } else {
    out.min_eigenvalue = std::numeric_limits<double>::quiet_NaN();
  }
  return out;
}

}  // namespace alicebench
