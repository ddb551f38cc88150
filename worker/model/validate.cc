// ValidateSpec (worker/model/validate.h): every rule of docs/spec-format.md section "Validation",
// in the order the checks run. The first violation is returned as "field.path: what is wrong".
//
// Paths use proto field names and 0-based indices (algorithms[1].alice.alpha); rows, columns
// and matrix entries inside messages are counted from 1, as in mathematics.
#include "worker/model/validate.h"

#include <google/protobuf/descriptor.h>

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"
#include "worker/model/proto_eigen.h"
#include "worker/model/quote.h"
#include "worker/model/spec_io.h"

namespace alicebench {
namespace {

// Symmetry is checked entrywise: |M_ij - M_ji| <= kSymmetryRelTol * max(1, max |M|). Matrices are
// written out by hand or printed by a program; 1e-12 forgives round-off in a printed symmetric
// matrix (17 significant digits are exact, 13 are within it) but no real asymmetry.
constexpr double kSymmetryRelTol = 1e-12;
// PSD: the least eigenvalue of the symmetrised matrix must be >= -kPsdRelTol * max(1, ||M||_2).
// A PSD matrix written with ~10 significant digits (a covariance, a Gram matrix) can come out
// slightly indefinite at that level; Eigen's symmetric eigensolver itself errs by about
// n * eps * ||M|| (< 1.5e-14 for n <= 64), far below this.
constexpr double kPsdRelTol = 1e-9;
// PD (R): the least eigenvalue must exceed kPdRelTol * ||R||_2, i.e. cond(R) < 1e12. Beyond it
// the R^-1 inside the DARE and the Alice step has lost every significant digit.
constexpr double kPdRelTol = 1e-12;
// An algorithm's label (algorithms[i].label) is stored with every result and shown in every
// table. Not the server's job labels (server/store.h).
constexpr size_t kMaxAlgorithmLabelLength = 128;

template <typename... Args>
absl::Status Invalid(const std::string& path, const Args&... args) {
  return FieldError(absl::StatusCode::kInvalidArgument, path, absl::StrCat(args...));
}

template <typename... Args>
absl::Status Exhausted(const std::string& path, const Args&... args) {
  return FieldError(absl::StatusCode::kResourceExhausted, path, absl::StrCat(args...));
}

std::string Num(double x) {
  char buf[32];
  snprintf(buf, sizeof buf, "%.10g", x);
  return buf;
}

std::string Shape(uint64_t rows, uint64_t cols) { return absl::StrCat(rows, "x", cols); }

bool Finite(double x) { return std::isfinite(x); }

// data_size == rows * cols, then every entry finite.
absl::Status CheckData(const v1::Matrix& M, const std::string& path) {
  const uint64_t need = static_cast<uint64_t>(M.rows()) * M.cols();
  if (static_cast<uint64_t>(M.data_size()) != need) {
    return Invalid(path, "has ", M.data_size(),
                   " entries, but rows x cols = ", Shape(M.rows(), M.cols()), " needs ", need);
  }
  for (int k = 0; k < M.data_size(); ++k) {
    if (!Finite(M.data(k))) {
      return Invalid(path, "entry (", k / M.cols() + 1, ",", k % M.cols() + 1, ") is not finite");
    }
  }
  return absl::OkStatus();
}

// A matrix of exactly rows x cols (consistent and finite).
absl::Status CheckShape(const v1::Matrix& M, const std::string& path, uint64_t rows,
                        uint64_t cols) {
  const uint64_t need = static_cast<uint64_t>(M.rows()) * M.cols();
  if (static_cast<uint64_t>(M.data_size()) != need) return CheckData(M, path);
  if (M.rows() != rows || M.cols() != cols) {
    return Invalid(path, "expected ", Shape(rows, cols), ", got ", Shape(M.rows(), M.cols()));
  }
  return CheckData(M, path);
}

absl::Status Require(bool present, const std::string& path, uint64_t rows, uint64_t cols) {
  if (!present) return Invalid(path, "required (a ", Shape(rows, cols), " matrix)");
  return absl::OkStatus();
}

bool Equal(const v1::Matrix& a, const v1::Matrix& b) {
  if (a.rows() != b.rows() || a.cols() != b.cols() || a.data_size() != b.data_size()) return false;
  for (int k = 0; k < a.data_size(); ++k) {
    if (a.data(k) != b.data(k)) return false;
  }
  return true;
}

// REQUIRES: M square, consistent and finite.
absl::Status CheckSymmetric(const v1::Matrix& M, const std::string& path) {
  const Mat X = FromProto(M);
  const double scale = std::max(1.0, X.cwiseAbs().maxCoeff());
  for (int i = 0; i < X.rows(); ++i) {
    for (int j = i + 1; j < X.cols(); ++j) {
      if (std::fabs(X(i, j) - X(j, i)) > kSymmetryRelTol * scale) {
        return Invalid(path, "not symmetric: entry (", i + 1, ",", j + 1, ") = ", Num(X(i, j)),
                       " but (", j + 1, ",", i + 1, ") = ", Num(X(j, i)));
      }
    }
  }
  return absl::OkStatus();
}

// Symmetric and positive semidefinite (or definite), with the tolerances above.
absl::Status CheckSymmetricPsd(const v1::Matrix& M, const std::string& path, bool definite) {
  AB_RETURN_IF_ERROR(CheckSymmetric(M, path));
  const Mat X = FromProto(M);
  const Mat S = 0.5 * (X + X.transpose());
  const Eigen::SelfAdjointEigenSolver<Mat> eig(S, Eigen::EigenvaluesOnly);
  const double lo = eig.eigenvalues().minCoeff();
  const double norm = eig.eigenvalues().cwiseAbs().maxCoeff();
  if (definite) {
    if (!(lo > kPdRelTol * norm)) {
      return Invalid(path, "not positive definite (least eigenvalue ", Num(lo),
                     ", largest |eigenvalue| ", Num(norm), "; needs > ", Num(kPdRelTol),
                     " x the largest)");
    }
  } else if (lo < -kPsdRelTol * std::max(1.0, norm)) {
    return Invalid(path, "not positive semidefinite (least eigenvalue ", Num(lo), ")");
  }
  return absl::OkStatus();
}

bool IsMultipleOfIdentity(const v1::Matrix& M) {
  if (M.rows() != M.cols() || M.rows() == 0) return false;
  const int n = static_cast<int>(M.rows());
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const double v = M.data(i * n + j);
      if (i == j ? v != M.data(0) : v != 0.0) return false;
    }
  }
  return true;
}

absl::Status CheckVector(const google::protobuf::RepeatedField<double>& v, const std::string& path,
                         int n) {
  if (v.size() != n) return Invalid(path, "expected length ", n, ", got ", v.size());
  for (int i = 0; i < v.size(); ++i) {
    if (!Finite(v.Get(i))) return Invalid(absl::StrCat(path, "[", i, "]"), "not finite");
  }
  return absl::OkStatus();
}

// A square matrix that fixes n (system.A, or segments[0].A under PIECEWISE).
absl::Status CheckDimensionMatrix(const v1::Matrix& M, const std::string& path, int* n) {
  const uint64_t need = static_cast<uint64_t>(M.rows()) * M.cols();
  if (static_cast<uint64_t>(M.data_size()) != need) return CheckData(M, path);
  if (M.rows() == 0 || M.cols() == 0) return Invalid(path, "empty matrix");
  if (M.rows() != M.cols()) {
    return Invalid(path, "must be square (n x n), got ", Shape(M.rows(), M.cols()));
  }
  if (M.rows() > static_cast<uint32_t>(kMaxDimension)) {
    return Exhausted(path, "n = ", M.rows(), " exceeds the limit kMaxDimension = ", kMaxDimension);
  }
  *n = static_cast<int>(M.rows());
  return CheckData(M, path);
}

// The schedule of `sys` (at `path`.schedule) for dimension n and horizon T.
absl::Status CheckSchedule(const v1::System& sys, const std::string& path, int n, int64_t T) {
  const v1::Schedule& s = sys.schedule();
  const std::string sp = absl::StrCat(path, ".schedule");
  const v1::Schedule::Kind kind = s.kind();
  const bool is_switch = kind == v1::Schedule::SWITCH;
  const bool is_drift = kind == v1::Schedule::DRIFT;
  const bool is_piecewise = kind == v1::Schedule::PIECEWISE;

  // Fields of another kind must be absent.
  if (!is_switch && s.switch_time() != 0) return Invalid(sp + ".switch_time", "only for SWITCH");
  if (!is_switch && s.has_a_switch()) return Invalid(sp + ".A_switch", "only for SWITCH");
  if (!is_drift && s.has_d()) return Invalid(sp + ".D", "only for DRIFT");
  if (!is_piecewise && s.segments_size() > 0)
    return Invalid(sp + ".segments", "only for PIECEWISE");

  if (is_switch) {
    if (s.switch_time() < 0 || s.switch_time() > T) {
      return Invalid(sp + ".switch_time", "must be in [0, T] = [0, ", T, "], got ",
                     s.switch_time());
    }
    AB_RETURN_IF_ERROR(Require(s.has_a_switch(), sp + ".A_switch", n, n));
    AB_RETURN_IF_ERROR(CheckShape(s.a_switch(), sp + ".A_switch", n, n));
  } else if (is_drift) {
    AB_RETURN_IF_ERROR(Require(s.has_d(), sp + ".D", n, n));
    AB_RETURN_IF_ERROR(CheckShape(s.d(), sp + ".D", n, n));
  } else if (is_piecewise) {
    if (s.segments_size() == 0) return Invalid(sp + ".segments", "required for PIECEWISE");
    for (int i = 0; i < s.segments_size(); ++i) {
      const v1::Segment& seg = s.segments(i);
      const std::string gp = absl::StrCat(sp, ".segments[", i, "]");
      if (i == 0 && seg.start() != 0) {
        return Invalid(gp + ".start", "the first segment must start at 0, got ", seg.start());
      }
      if (i > 0 && seg.start() <= s.segments(i - 1).start()) {
        return Invalid(gp + ".start", "must be greater than segments[", i - 1,
                       "].start = ", s.segments(i - 1).start(), ", got ", seg.start());
      }
      if (seg.start() >= T) {
        return Invalid(gp + ".start", "must be < T = ", T, ", got ", seg.start());
      }
      AB_RETURN_IF_ERROR(Require(seg.has_a(), gp + ".A", n, n));
      AB_RETURN_IF_ERROR(CheckShape(seg.a(), gp + ".A", n, n));
      if (seg.has_d()) AB_RETURN_IF_ERROR(CheckShape(seg.d(), gp + ".D", n, n));
    }
    if (sys.has_a() && !Equal(sys.a(), s.segments(0).a())) {
      return Invalid(path + ".A",
                     "must be absent or equal to schedule.segments[0].A under PIECEWISE");
    }
  }
  return absl::OkStatus();
}

// The experiment's system (reference == nullptr: sets *n and *m) or an algorithm's own system
// (checked against the experiment's n, m and B).
absl::Status CheckSystem(const v1::System& sys, const std::string& path, int64_t T,
                         const v1::System* reference, int* n, int* m) {
  const v1::Schedule::Kind kind = sys.schedule().kind();
  if (!v1::Schedule::Kind_IsValid(kind)) {
    return Invalid(path + ".schedule.kind", "unknown value ", static_cast<int>(kind));
  }
  const bool is_piecewise = kind == v1::Schedule::PIECEWISE;

  // A (n x n), or under PIECEWISE segments[0].A when A is absent.
  const v1::Matrix* dim_source = nullptr;
  std::string dim_path;
  if (sys.has_a()) {
    dim_source = &sys.a();
    dim_path = path + ".A";
  } else if (is_piecewise && sys.schedule().segments_size() > 0 &&
             sys.schedule().segments(0).has_a()) {
    dim_source = &sys.schedule().segments(0).a();
    dim_path = path + ".schedule.segments[0].A";
  } else if (is_piecewise && reference == nullptr) {
    if (sys.schedule().segments_size() == 0) {
      return Invalid(path + ".schedule.segments", "required for PIECEWISE");
    }
    return Invalid(path + ".schedule.segments[0].A", "required (sets n when system.A is absent)");
  } else if (!is_piecewise) {
    return Invalid(path + ".A", "required (the n x n matrix A)");
  }
  if (reference == nullptr) {
    AB_RETURN_IF_ERROR(CheckDimensionMatrix(*dim_source, dim_path, n));
  } else if (dim_source != nullptr) {
    AB_RETURN_IF_ERROR(CheckShape(*dim_source, dim_path, *n, *n));
  }

  // B (n x m): the experiment's sets m; an algorithm's must be absent or equal.
  if (reference == nullptr) {
    if (!sys.has_b()) return Invalid(path + ".B", "required (the n x m matrix B)");
    const v1::Matrix& B = sys.b();
    const uint64_t need = static_cast<uint64_t>(B.rows()) * B.cols();
    if (static_cast<uint64_t>(B.data_size()) != need) return CheckData(B, path + ".B");
    if (B.rows() != static_cast<uint32_t>(*n) || B.cols() == 0) {
      return Invalid(path + ".B", "expected ", *n, "xm with m >= 1, got ",
                     Shape(B.rows(), B.cols()));
    }
    if (B.cols() > static_cast<uint32_t>(kMaxDimension)) {
      return Exhausted(path + ".B", "m = ", B.cols(),
                       " exceeds the limit kMaxDimension = ", kMaxDimension);
    }
    AB_RETURN_IF_ERROR(CheckData(B, path + ".B"));
    *m = static_cast<int>(B.cols());
  } else if (sys.has_b() && !Equal(sys.b(), reference->b())) {
    return Invalid(path + ".B", "must be absent or equal to system.B");
  }
  return CheckSchedule(sys, path, *n, T);
}

absl::Status CheckInitialState(const v1::InitialState& x0, int n) {
  const v1::InitialState::Kind kind = x0.kind();
  if (!v1::InitialState::Kind_IsValid(kind)) {
    return Invalid("x0.kind", "unknown value ", static_cast<int>(kind));
  }
  if (kind == v1::InitialState::GAUSSIAN) {
    if (x0.value_size() > 0) return Invalid("x0.value", "only for FIXED");
    AB_RETURN_IF_ERROR(CheckVector(x0.mean(), "x0.mean", n));
    AB_RETURN_IF_ERROR(Require(x0.has_cov(), "x0.cov", n, n));
    AB_RETURN_IF_ERROR(CheckShape(x0.cov(), "x0.cov", n, n));
    return CheckSymmetricPsd(x0.cov(), "x0.cov", /*definite=*/false);
  }
  if (x0.mean_size() > 0) return Invalid("x0.mean", "only for GAUSSIAN");
  if (x0.has_cov()) return Invalid("x0.cov", "only for GAUSSIAN");
  if (x0.value_size() == 0) return absl::OkStatus();  // the zero vector
  return CheckVector(x0.value(), "x0.value", n);
}

absl::Status CheckDisturbance(const v1::Disturbance& d, int n, int64_t T) {
  const v1::Disturbance::Kind kind = d.kind();
  if (!v1::Disturbance::Kind_IsValid(kind)) {
    return Invalid("disturbance.kind", "unknown value ", static_cast<int>(kind));
  }
  if (d.sigma_size() == 0) {
    if (kind != v1::Disturbance::ZERO) {
      return Invalid("disturbance.sigma", "required (length n = ", n, ")");
    }
  } else {
    if (d.sigma_size() != n) {
      return Invalid("disturbance.sigma", "expected length ", n, ", got ", d.sigma_size());
    }
    for (int i = 0; i < n; ++i) {
      if (!Finite(d.sigma(i)) || d.sigma(i) < 0) {
        return Invalid(absl::StrCat("disturbance.sigma[", i, "]"), "must be finite and >= 0, got ",
                       Num(d.sigma(i)));
      }
    }
  }
  if (kind == v1::Disturbance::STUDENT_T) {
    if (!Finite(d.dof()) || !(d.dof() > 2)) {
      return Invalid("disturbance.dof", "STUDENT_T needs a finite dof > 2, got ", Num(d.dof()));
    }
  } else if (d.dof() != 0) {
    return Invalid("disturbance.dof", "only for STUDENT_T");
  }
  if (kind == v1::Disturbance::EXPLICIT) {
    if (!d.csv_path().empty()) {
      return Invalid("disturbance.csv_path", "not resolved; the client loads the file");
    }
    if (!d.has_sequence()) {
      return Invalid("disturbance.sequence", "required for EXPLICIT (T rows of n columns)");
    }
    const v1::Matrix& w = d.sequence();
    const uint64_t need = static_cast<uint64_t>(w.rows()) * w.cols();
    if (static_cast<uint64_t>(w.data_size()) != need) return CheckData(w, "disturbance.sequence");
    if (w.cols() != static_cast<uint32_t>(n)) {
      return Invalid("disturbance.sequence", "expected ", n, " columns (n), got ", w.cols());
    }
    if (static_cast<int64_t>(w.rows()) < T) {
      return Invalid("disturbance.sequence", "has ", w.rows(), " rows; the horizon T = ", T,
                     " needs at least ", T);
    }
    return CheckData(w, "disturbance.sequence");
  }
  if (d.has_sequence()) return Invalid("disturbance.sequence", "only for EXPLICIT");
  if (!d.csv_path().empty()) return Invalid("disturbance.csv_path", "only for EXPLICIT");
  return absl::OkStatus();
}

absl::Status CheckCost(const v1::Cost& c, int n, int m) {
  if (!v1::Cost::Convention_IsValid(c.convention())) {
    return Invalid("cost.convention", "unknown value ", static_cast<int>(c.convention()));
  }
  if (c.has_q() && c.has_eta()) return Invalid("cost.eta", "give cost.Q or cost.eta, not both");
  if (c.has_q()) {
    AB_RETURN_IF_ERROR(CheckShape(c.q(), "cost.Q", n, n));
    AB_RETURN_IF_ERROR(CheckSymmetricPsd(c.q(), "cost.Q", /*definite=*/false));
  } else if (c.has_eta()) {
    if (!Finite(c.eta()) || !(c.eta() > 0)) {
      return Invalid("cost.eta", "must be finite and > 0, got ", Num(c.eta()));
    }
  } else {
    return Invalid("cost.Q", "required (or cost.eta for Q = eta I)");
  }
  if (c.has_r() && c.has_beta()) return Invalid("cost.beta", "give cost.R or cost.beta, not both");
  if (c.has_r()) {
    AB_RETURN_IF_ERROR(CheckShape(c.r(), "cost.R", m, m));
    AB_RETURN_IF_ERROR(CheckSymmetricPsd(c.r(), "cost.R", /*definite=*/true));
  } else if (c.has_beta()) {
    if (!Finite(c.beta()) || !(c.beta() > 0)) {
      return Invalid("cost.beta", "must be finite and > 0, got ", Num(c.beta()));
    }
  } else {
    return Invalid("cost.R", "required (or cost.beta for R = beta I)");
  }
  if (c.convention() == v1::Cost::ALICE) {
    // Eq. (3) [ft]: f_t = eta/2 ||x_t||^2 + beta/2 ||u_{t-1}||^2, i.e. Q = eta I, R = beta I.
    if (c.has_q() && !IsMultipleOfIdentity(c.q())) {
      return Invalid("cost.Q", "convention ALICE needs Q = eta I (a multiple of the identity)");
    }
    if (c.has_r() && !IsMultipleOfIdentity(c.r())) {
      return Invalid("cost.R", "convention ALICE needs R = beta I (a multiple of the identity)");
    }
  }
  return absl::OkStatus();
}

absl::Status CheckCheckpoints(const v1::CheckpointGrid& g, int64_t T) {
  if (g.has_dense_until() && g.dense_until() < 0) {
    return Invalid("checkpoints.dense_until", "must be >= 0, got ", g.dense_until());
  }
  if (g.has_log_points() && g.log_points() < 0) {
    return Invalid("checkpoints.log_points", "must be >= 0, got ", g.log_points());
  }
  if (g.steps_size() > 0 && (g.has_dense_until() || g.has_log_points())) {
    return Invalid("checkpoints.steps",
                   "an explicit list replaces dense_until and log_points; "
                   "give one or the other");
  }
  // The grid's size, before it is built: every step to dense_until, then at most log_points.
  if (g.steps_size() > kMaxCheckpoints) {
    return Exhausted("checkpoints.steps", g.steps_size(),
                     " checkpoints exceed the limit kMaxCheckpoints = ", kMaxCheckpoints);
  }
  // The geometric grid is computed point by point (Experiment::Create): bound the loop itself,
  // whatever T is.
  if (g.has_log_points() && g.log_points() > kMaxCheckpoints) {
    return Exhausted("checkpoints.log_points", g.log_points(),
                     " points exceed the limit kMaxCheckpoints = ", kMaxCheckpoints);
  }
  if (g.steps_size() == 0) {
    const int64_t dense =
        std::min(T, g.has_dense_until() ? g.dense_until() : kDefaultDenseCheckpoints);
    const int64_t log_points = g.has_log_points() ? g.log_points() : kDefaultLogCheckpoints;
    const int64_t count = dense + (dense < T ? std::min(log_points, T - dense) : 0);
    if (count > kMaxCheckpoints) {
      return Exhausted(
          dense > kMaxCheckpoints ? "checkpoints.dense_until" : "checkpoints.log_points",
          "the grid has ", dense, " dense + ", count - dense, " log-spaced = ", count,
          " checkpoints; the limit is kMaxCheckpoints = ", kMaxCheckpoints);
    }
  }
  for (int i = 0; i < g.steps_size(); ++i) {
    const std::string p = absl::StrCat("checkpoints.steps[", i, "]");
    if (g.steps(i) < 1 || g.steps(i) > T) {
      return Invalid(p, "must be in [1, T] = [1, ", T, "], got ", g.steps(i));
    }
    if (i > 0 && g.steps(i) <= g.steps(i - 1)) {
      return Invalid(p, "must be greater than steps[", i - 1, "] = ", g.steps(i - 1), ", got ",
                     g.steps(i));
    }
  }
  return absl::OkStatus();
}

absl::Status CheckAlice(const v1::AliceParams& a, const std::string& path, const v1::Cost& cost,
                        int m, int64_t T) {
  const double gamma = a.has_gamma() ? a.gamma() : kAliceDefaultGamma;
  const double alpha = a.has_alpha() ? a.alpha() : kAliceDefaultAlpha;
  const double lambda = a.has_lambda() ? a.lambda() : kAliceDefaultLambda;
  const int64_t t_w = a.has_t_w() ? a.t_w() : kAliceDefaultTw;
  const int64_t t_c = a.has_t_c() ? a.t_c() : kAliceDefaultTc;
  const double explore = a.has_explore_scale() ? a.explore_scale() : kAliceDefaultExploreScale;
  if (!Finite(gamma) || !(gamma > 1)) {
    return Invalid(path + ".gamma", "must be finite and > 1, got ", Num(gamma));
  }
  // The contraction factor of the constraint in Eq. (9) [k]; alpha > 1/gamma (paper Section 3).
  if (!Finite(alpha) || !(alpha > 1 / gamma) || !(alpha < 1)) {
    return Invalid(path + ".alpha", "must be in (1/gamma, 1) = (", Num(1 / gamma), ", 1), got ",
                   Num(alpha));
  }
  if (!Finite(lambda) || !(lambda >= 0)) {
    return Invalid(path + ".lambda", "must be finite and >= 0, got ", Num(lambda));
  }
  if (t_w < 1) return Invalid(path + ".t_w", "must be >= 1, got ", t_w);
  // Warm-up steps past the horizon are never played; warmup_actions has t_w rows.
  if (t_w > T) return Invalid(path + ".t_w", "must be <= the horizon T = ", T, ", got ", t_w);
  if (t_c < 1) return Invalid(path + ".t_c", "must be >= 1, got ", t_c);
  if (!Finite(explore) || !(explore >= 0)) {
    return Invalid(path + ".explore_scale", "must be finite and >= 0, got ", Num(explore));
  }
  if (!v1::AliceParams::DeadbandAction_IsValid(a.deadband_action())) {
    return Invalid(path + ".deadband_action", "unknown value ",
                   static_cast<int>(a.deadband_action()));
  }
  if (!v1::AliceParams::LambdaNorm_IsValid(a.lambda_norm())) {
    return Invalid(path + ".lambda_norm", "unknown value ", static_cast<int>(a.lambda_norm()));
  }
  if (a.has_warmup_actions()) {
    AB_RETURN_IF_ERROR(CheckShape(a.warmup_actions(), path + ".warmup_actions",
                                  static_cast<uint64_t>(t_w), static_cast<uint64_t>(m)));
  }
  if (a.has_eta()) {
    if (!Finite(a.eta()) || !(a.eta() > 0)) {
      return Invalid(path + ".eta", "must be finite and > 0, got ", Num(a.eta()));
    }
  } else if (!cost.has_eta() &&
             !(cost.has_q() && IsMultipleOfIdentity(cost.q()) && cost.q().data(0) > 0)) {
    return Invalid(path + ".eta", "required when cost.Q is not a positive multiple of I");
  }
  if (a.has_beta()) {
    if (!Finite(a.beta()) || !(a.beta() > 0)) {
      return Invalid(path + ".beta", "must be finite and > 0, got ", Num(a.beta()));
    }
  } else if (!cost.has_beta() && !(cost.has_r() && IsMultipleOfIdentity(cost.r()))) {
    return Invalid(path + ".beta", "required when cost.R is not a multiple of I");
  }
  return absl::OkStatus();
}

bool ValidLabelChar(char c) {
  return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
         c == '.' || c == '-';
}

// A label: LABEL of ValidLabelChar, then optionally the point of a sweep that made it
// ("alice[gamma=1.2,t_w=5]", worker/model/sweep.h): [name=value,...] with names of
// A-Z a-z 0-9 _ and values of ValidLabelChar or '+' (std::to_chars writes 1e+20).
bool ValidLabel(const std::string& label) {
  const size_t open = label.find('[');
  const std::string base = label.substr(0, open);
  if (base.empty() || !std::all_of(base.begin(), base.end(), ValidLabelChar)) return false;
  if (open == std::string::npos) return true;
  if (label.size() < open + 2 || label.back() != ']') return false;
  const std::string inner = label.substr(open + 1, label.size() - open - 2);
  for (absl::string_view item : absl::StrSplit(inner, ',')) {
    const size_t eq = item.find('=');
    if (eq == absl::string_view::npos || eq == 0 || eq + 1 == item.size()) return false;
    for (size_t k = 0; k < item.size(); ++k) {
      const char c = item[k];
      const bool ok = k < eq ? ValidLabelChar(c) && c != '.' && c != '-'
                             : k == eq || ValidLabelChar(c) || c == '+';
      if (!ok) return false;
    }
  }
  return true;
}

// A label's length and characters (a `label` or a `stream_label`).
absl::Status CheckLabelText(const std::string& label, const std::string& path) {
  if (label.size() > kMaxAlgorithmLabelLength) {
    return Invalid(path, "at most ", kMaxAlgorithmLabelLength, " characters, got ", label.size());
  }
  if (!ValidLabel(label)) {
    return Invalid(path, QuoteInput(label),
                   " may contain only A-Z a-z 0-9 _ . -, then a sweep point's [name=value,...]");
  }
  return absl::OkStatus();
}

absl::Status CheckAlgorithms(const v1::ExperimentSpec& spec, int n, int m) {
  std::unordered_map<std::string, int> labels;
  for (int i = 0; i < spec.algorithms_size(); ++i) {
    const v1::AlgorithmSpec& a = spec.algorithms(i);
    const std::string path = absl::StrCat("algorithms[", i, "]");
    if (a.label().empty()) return Invalid(path + ".label", "required (non-empty)");
    AB_RETURN_IF_ERROR(CheckLabelText(a.label(), path + ".label"));
    if (!a.stream_label().empty()) {
      AB_RETURN_IF_ERROR(CheckLabelText(a.stream_label(), path + ".stream_label"));
    }
    if (const auto [it, inserted] = labels.emplace(a.label(), i); !inserted) {
      return Invalid(path + ".label", QuoteInput(a.label()), " is already used by algorithms[",
                     it->second, "]");
    }
    if (a.params_case() == v1::AlgorithmSpec::PARAMS_NOT_SET) {
      std::vector<std::string> kinds;
      const google::protobuf::OneofDescriptor* o =
          v1::AlgorithmSpec::descriptor()->FindOneofByName("params");
      for (int k = 0; k < o->field_count(); ++k) kinds.push_back(o->field(k)->name());
      return Invalid(path, "no parameters; set one of: ", absl::StrJoin(kinds, ", "));
    }
    if (a.has_system()) {
      int own_n = n, own_m = m;
      AB_RETURN_IF_ERROR(CheckSystem(a.system(), path + ".system", spec.horizon(), &spec.system(),
                                     &own_n, &own_m));
    }
    switch (a.params_case()) {
      case v1::AlgorithmSpec::kAlice:
        AB_RETURN_IF_ERROR(CheckAlice(a.alice(), path + ".alice", spec.cost(), m, spec.horizon()));
        break;
      case v1::AlgorithmSpec::kOptimal:
        break;  // no parameters
      default:
        break;  // other kinds: their factories validate their own parameters
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status ValidateSpec(const v1::ExperimentSpec& spec) {
  // A spec that reaches the engine is self-contained: any field marked (file_reference) in
  // spec.proto, set, is refused (the client resolves files; the server never does).
  AB_RETURN_IF_ERROR(RefuseFileReferences(spec));
  // Sweeps are expanded into ordinary entries before validation (worker/model/sweep.h).
  if (spec.sweeps_size() > 0) {
    return Invalid("sweeps",
                   "not expanded; ExpandSweeps (worker/model/sweep.h) runs before "
                   "ValidateSpec");
  }
  // Sizes and caps first: they are cheap and refuse an oversized job before any matrix work.
  const int64_t T = spec.horizon();
  if (T < 1) return Invalid("horizon", "must be >= 1, got ", T);
  if (T > kMaxHorizon) {
    return Exhausted("horizon", T, " exceeds the limit kMaxHorizon = ", kMaxHorizon);
  }
  if (spec.trials() < 1) return Invalid("trials", "must be >= 1, got ", spec.trials());
  if (spec.trials() > kMaxTrials) {
    return Exhausted("trials", spec.trials(), " exceeds the limit kMaxTrials = ", kMaxTrials);
  }
  if (spec.algorithms_size() == 0)
    return Invalid("algorithms", "at least one algorithm is required");
  if (spec.algorithms_size() > kMaxAlgorithms) {
    return Exhausted("algorithms", spec.algorithms_size(),
                     " entries exceed the limit kMaxAlgorithms = ", kMaxAlgorithms);
  }
  // At most 1e5 * 1e7 * 64 = 6.4e13: no overflow in int64.
  const int64_t steps = spec.trials() * T * spec.algorithms_size();
  if (steps > kMaxTrialSteps) {
    return Exhausted("trials", "trials x horizon x algorithms = ", spec.trials(), " x ", T, " x ",
                     spec.algorithms_size(), " = ", steps,
                     " exceeds the limit kMaxTrialSteps = ", kMaxTrialSteps);
  }

  int n = 0, m = 0;
  AB_RETURN_IF_ERROR(CheckSystem(spec.system(), "system", T, nullptr, &n, &m));
  AB_RETURN_IF_ERROR(CheckInitialState(spec.x0(), n));
  AB_RETURN_IF_ERROR(CheckDisturbance(spec.disturbance(), n, T));
  AB_RETURN_IF_ERROR(CheckCost(spec.cost(), n, m));
  if (spec.has_divergence_cap() &&
      (!Finite(spec.divergence_cap()) || !(spec.divergence_cap() > 0))) {
    return Invalid("divergence_cap", "must be finite and > 0, got ", Num(spec.divergence_cap()));
  }
  AB_RETURN_IF_ERROR(CheckCheckpoints(spec.checkpoints(), T));
  return CheckAlgorithms(spec, n, m);
}

}  // namespace alicebench
