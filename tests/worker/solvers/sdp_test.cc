// worker/solvers/sdp.h against SDPs whose optimum is known in closed form, the statuses of infeasible
// and unbounded problems, call failures, the dual matrices, a random LMI against cvxopt
// (computed live by Debian's python), and concurrent calls.
#include "worker/solvers/sdp.h"

#include <dlfcn.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace alicebench {
namespace {

using ::testing::HasSubstr;

// SDPA often stops with pdFEAS (both sides feasible, gap not proven below its tolerance because
// it turned negative by rounding: "primal < dual") on tiny problems; the values are then as
// accurate, which the tests check.
bool Solved(const SdpSolution& s) {
  return s.status == SdpStatus::kOptimal || s.status == SdpStatus::kNearOptimal;
}

// Both libraries stop at a relative gap of 1e-7 (SdpOptions::tolerance); the optima below are
// O(1), so 1e-5 absolute leaves two orders of margin and still catches any real mistake.
constexpr double kTol = 1e-5;

class SdpLibraryTest : public ::testing::TestWithParam<SdpLibrary> {
 protected:
  SdpOptions Options() const {
    SdpOptions o;
    o.library = GetParam();
    return o;
  }
};

// min x0 + x1 s.t. [[x0, 1], [1, x1]] >= 0: optimum 2 at x = (1, 1) (x0 x1 >= 1, AM-GM), dual
// Y = [[1, -1], [-1, 1]] (<F_i, Y> = c_i, <Y, G(x)> = 0).
LmiProblem TwoByTwo() {
  LmiProblem p(2);
  const int b = p.AddSdpBlock(2);
  p.AddObjective(0, 1.0);
  p.AddObjective(1, 1.0);
  p.AddCoefficient(0, b, 0, 0, 1.0);
  p.AddCoefficient(1, b, 1, 1, 1.0);
  p.AddConstant(b, 0, 1, 1.0);
  return p;
}

TEST_P(SdpLibraryTest, TwoByTwoWithKnownPrimalAndDual) {
  absl::StatusOr<SdpSolution> s = SolveLmi(TwoByTwo(), Options());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_TRUE(Solved(*s)) << SdpStatusName(s->status) << " " << s->library_status;
  EXPECT_NEAR(s->primal_objective, 2.0, kTol);
  EXPECT_NEAR(s->dual_objective, 2.0, kTol);
  EXPECT_NEAR(s->x(0), 1.0, 1e-3);  // the optimum is a tangency: x converges like sqrt(gap)
  EXPECT_NEAR(s->x(1), 1.0, 1e-3);
  EXPECT_GT(s->min_eigenvalue, -kTol);
  ASSERT_EQ(s->dual.size(), 1u);
  Mat Y_expected(2, 2);
  Y_expected << 1, -1, -1, 1;
  EXPECT_LT((s->dual[0] - Y_expected).norm(), 1e-3) << s->dual[0];
}

int ThreadsOfThisProcess() {
  int n = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator("/proc/self/task")) ++n;
  return n;
}

// LimitBlasToOneThread (worker/solvers/sdp.h): OpenBLAS's worker threads are gone and stay gone through
// a solve with either library, and the solve is unchanged. Skipped when the BLAS is not
// OpenBLAS or the environment already sets OPENBLAS_NUM_THREADS (the call then does nothing).
TEST_P(SdpLibraryTest, BlasLimitedToOneThreadStopsItsThreadsAndStillSolves) {
  using GetThreads = int (*)();
  auto get_threads = reinterpret_cast<GetThreads>(dlsym(RTLD_DEFAULT, "openblas_get_num_threads"));
  if (get_threads == nullptr) GTEST_SKIP() << "the BLAS is not OpenBLAS";
  if (std::getenv("OPENBLAS_NUM_THREADS") != nullptr) GTEST_SKIP() << "OPENBLAS_NUM_THREADS is set";
  const int blas_threads = get_threads();  // OpenBLAS started blas_threads - 1 of its own
  const int before = ThreadsOfThisProcess();
  ASSERT_TRUE(LimitBlasToOneThread());
  EXPECT_EQ(get_threads(), 1);
  EXPECT_EQ(ThreadsOfThisProcess(), before - (blas_threads - 1));
  absl::StatusOr<SdpSolution> s = SolveLmi(TwoByTwo(), Options());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_TRUE(Solved(*s)) << SdpStatusName(s->status) << " " << s->library_status;
  EXPECT_NEAR(s->primal_objective, 2.0, kTol);
  EXPECT_EQ(ThreadsOfThisProcess(), before - (blas_threads - 1)) << "the solve restarted them";
}

// lambda_max(M) = min t s.t. t I - M >= 0.
TEST_P(SdpLibraryTest, LargestEigenvalue) {
  Mat M(4, 4);
  M << 2, -1, 0.5, 0, -1, 3, 0.2, 1, 0.5, 0.2, -1, 0.3, 0, 1, 0.3, 0.5;
  const double lambda_max = Eigen::SelfAdjointEigenSolver<Mat>(M).eigenvalues().maxCoeff();
  LmiProblem p(1);
  const int b = p.AddSdpBlock(4);
  p.AddObjective(0, 1.0);
  for (int i = 0; i < 4; ++i) {
    p.AddCoefficient(0, b, i, i, 1.0);
    for (int j = i; j < 4; ++j) p.AddConstant(b, i, j, -M(i, j));
  }
  absl::StatusOr<SdpSolution> s = SolveLmi(p, Options());
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_TRUE(Solved(*s)) << s->library_status;
  EXPECT_NEAR(s->x(0), lambda_max, kTol);
  // The dual is the top eigenprojector: trace 1, rank one along the top eigenvector.
  EXPECT_NEAR(s->dual[0].trace(), 1.0, kTol);
  EXPECT_NEAR((s->dual[0] * M).trace(), lambda_max, kTol);
}

// A diagonal (LP) block next to an SDP block: min x0 + 2 x1 s.t. x0 >= 1, x0 + x1 >= 3,
// [[x0, 0.5], [0.5, x1]] >= 0 (x0 x1 >= 1/4). Along x1 = 3 - x0 the objective 6 - x0 falls, along
// x1 = 1/(4 x0) it rises (x0 > 1/sqrt(2)), so the optimum is where they meet:
// 4 x0 (3 - x0) = 1, x0 = (3 + sqrt(8)) / 2.
TEST_P(SdpLibraryTest, DiagonalAndSdpBlocks) {
  LmiProblem p(2);
  const int lp = p.AddDiagonalBlock(2);
  const int sdp = p.AddSdpBlock(2);
  p.AddObjective(0, 1.0);
  p.AddObjective(1, 2.0);
  p.AddCoefficient(0, lp, 0, 0, 1.0);  // x0 - 1 >= 0
  p.AddConstant(lp, 0, 0, -1.0);
  p.AddCoefficient(0, lp, 1, 1, 1.0);  // x0 + x1 - 3 >= 0
  p.AddCoefficient(1, lp, 1, 1, 1.0);
  p.AddConstant(lp, 1, 1, -3.0);
  p.AddCoefficient(0, sdp, 0, 0, 1.0);
  p.AddCoefficient(1, sdp, 1, 1, 1.0);
  p.AddConstant(sdp, 0, 1, 0.5);
  absl::StatusOr<SdpSolution> s = SolveLmi(p, Options());
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_TRUE(Solved(*s)) << s->library_status;
  const double x0 = (3.0 + std::sqrt(8.0)) / 2.0;
  const double x1 = 3.0 - x0;
  EXPECT_NEAR(s->primal_objective, x0 + 2.0 * x1, kTol);
  EXPECT_NEAR(s->x(0), x0, 1e-3);
  EXPECT_NEAR(s->x(1), x1, 1e-3);
}

// The equality form through the dual: min <C, Y> s.t. Y_ii = 1, Y >= 0 with C = -(all ones):
// optimum -9 at Y = all ones (the elliptope's vertex).
TEST_P(SdpLibraryTest, EqualityFormThroughTheDual) {
  LmiProblem p(3);  // one variable per equality
  const int b = p.AddSdpBlock(3);
  for (int i = 0; i < 3; ++i) {
    p.AddCoefficient(i, b, i, i, 1.0);                         // A_i = e_i e_i'
    p.AddObjective(i, 1.0);                                    // b_i = 1
    for (int j = i; j < 3; ++j) p.AddConstant(b, i, j, -1.0);  // F_0 = C
  }
  absl::StatusOr<SdpSolution> s = SolveLmi(p, Options());
  ASSERT_TRUE(s.ok()) << s.status();
  ASSERT_TRUE(Solved(*s)) << s->library_status;
  EXPECT_NEAR(-s->primal_objective, -9.0, kTol);  // the equality form's optimum is -c'x
  EXPECT_LT((s->dual[0] - Mat::Ones(3, 3)).norm(), 1e-4) << s->dual[0];
}

TEST_P(SdpLibraryTest, InfeasibleDiagonal) {
  // x >= 1 and -x >= 1.
  LmiProblem p(1);
  const int b = p.AddDiagonalBlock(2);
  p.AddObjective(0, 1.0);
  p.AddCoefficient(0, b, 0, 0, 1.0);
  p.AddConstant(b, 0, 0, -1.0);
  p.AddCoefficient(0, b, 1, 1, -1.0);
  p.AddConstant(b, 1, 1, -1.0);
  absl::StatusOr<SdpSolution> s = SolveLmi(p, Options());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->status, SdpStatus::kInfeasible) << s->library_status;
}

TEST_P(SdpLibraryTest, InfeasibleSdp) {
  // [[x, 1], [1, -x]] >= 0 needs x >= 0, -x >= 0 and -x^2 >= 1.
  LmiProblem p(1);
  const int b = p.AddSdpBlock(2);
  p.AddObjective(0, 1.0);
  p.AddCoefficient(0, b, 0, 0, 1.0);
  p.AddCoefficient(0, b, 1, 1, -1.0);
  p.AddConstant(b, 0, 1, 1.0);
  absl::StatusOr<SdpSolution> s = SolveLmi(p, Options());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->status, SdpStatus::kInfeasible) << s->library_status;
}

TEST_P(SdpLibraryTest, Unbounded) {
  // min -x s.t. x >= 0.
  LmiProblem p(1);
  const int b = p.AddDiagonalBlock(1);
  p.AddObjective(0, -1.0);
  p.AddCoefficient(0, b, 0, 0, 1.0);
  absl::StatusOr<SdpSolution> s = SolveLmi(p, Options());
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->status, SdpStatus::kUnbounded) << s->library_status;
}

TEST_P(SdpLibraryTest, IterationCap) {
  LmiProblem p(1);
  const int b = p.AddSdpBlock(3);
  p.AddObjective(0, 1.0);
  for (int i = 0; i < 3; ++i) {
    p.AddCoefficient(0, b, i, i, 1.0);
    p.AddConstant(b, i, i, -static_cast<double>(i));
  }
  SdpOptions o = Options();
  o.max_iterations = 1;
  absl::StatusOr<SdpSolution> s = SolveLmi(p, o);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->status, SdpStatus::kIterationLimit) << s->library_status;
}

// The call fails (no solve) on malformed problems, naming what is wrong.
TEST_P(SdpLibraryTest, MalformedProblemsFailTheCall) {
  {
    LmiProblem p(2);
    const int b = p.AddSdpBlock(2);
    p.AddCoefficient(0, b, 0, 0, 1.0);  // variable 1 never appears
    absl::StatusOr<SdpSolution> s = SolveLmi(p, Options());
    EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(s.status().message(), HasSubstr("variable 1 appears in no block"));
  }
  {
    LmiProblem p(1);
    p.AddSdpBlock(2);
    p.AddCoefficient(0, 3, 0, 0, 1.0);
    EXPECT_THAT(SolveLmi(p, Options()).status().message(), HasSubstr("block 3 out of range"));
  }
  {
    LmiProblem p(1);
    const int b = p.AddSdpBlock(2);
    p.AddCoefficient(0, b, 0, 2, 1.0);
    EXPECT_THAT(SolveLmi(p, Options()).status().message(), HasSubstr("outside block"));
  }
  {
    LmiProblem p(1);
    const int b = p.AddDiagonalBlock(2);
    p.AddCoefficient(0, b, 0, 1, 1.0);
    EXPECT_THAT(SolveLmi(p, Options()).status().message(), HasSubstr("diagonal block"));
  }
  {
    LmiProblem p(1);
    const int b = p.AddSdpBlock(1);
    p.AddCoefficient(0, b, 0, 0, std::nan(""));
    EXPECT_THAT(SolveLmi(p, Options()).status().message(), HasSubstr("non-finite"));
  }
  {
    LmiProblem p(1);
    const int b = p.AddSdpBlock(1);
    p.AddCoefficient(5, b, 0, 0, 1.0);
    EXPECT_THAT(SolveLmi(p, Options()).status().message(), HasSubstr("variable 5 out of range"));
  }
  {
    LmiProblem p(1);
    const int b = p.AddSdpBlock(1);
    p.AddCoefficient(0, b, 0, 0, 1.0);
    SdpOptions o = Options();
    o.max_iterations = 0;
    EXPECT_THAT(SolveLmi(p, o).status().message(), HasSubstr("max_iterations"));
  }
}

// Two threads solving at once get the right answers (the libraries' static state is guarded).
TEST_P(SdpLibraryTest, ConcurrentCallsAreCorrect) {
  auto solve = [&](double shift, double* out) {
    LmiProblem p(1);
    const int b = p.AddSdpBlock(6);
    p.AddObjective(0, 1.0);
    for (int i = 0; i < 6; ++i) {
      p.AddCoefficient(0, b, i, i, 1.0);
      for (int j = i; j < 6; ++j) p.AddConstant(b, i, j, -(shift + 1.0 / (1.0 + i + j)));
    }
    absl::StatusOr<SdpSolution> s = SolveLmi(p, Options());
    *out = s.ok() && Solved(*s) ? s->x(0) : std::nan("");
  };
  // Reference: lambda_max of (shift J + Hilbert-like) by Eigen.
  auto reference = [](double shift) {
    Mat M(6, 6);
    for (int i = 0; i < 6; ++i)
      for (int j = 0; j < 6; ++j) M(i, j) = shift + 1.0 / (1.0 + i + j);
    return Eigen::SelfAdjointEigenSolver<Mat>(M).eigenvalues().maxCoeff();
  };
  constexpr int kRounds = 20;
  std::vector<double> a(kRounds), b(kRounds);
  std::thread t1([&] {
    for (int r = 0; r < kRounds; ++r) solve(0.1 * r, &a[r]);
  });
  std::thread t2([&] {
    for (int r = 0; r < kRounds; ++r) solve(-0.05 * r, &b[r]);
  });
  t1.join();
  t2.join();
  for (int r = 0; r < kRounds; ++r) {
    EXPECT_NEAR(a[r], reference(0.1 * r), kTol) << r;
    EXPECT_NEAR(b[r], reference(-0.05 * r), kTol) << r;
  }
}

std::string LibraryName(const ::testing::TestParamInfo<SdpLibrary>& p) {
  return SdpLibraryName(p.param);
}

INSTANTIATE_TEST_SUITE_P(Libraries, SdpLibraryTest,
                         ::testing::Values(SdpLibrary::kCsdp, SdpLibrary::kSdpa), LibraryName);

// A random strictly feasible, bounded LMI solved by both libraries and by cvxopt
// (cvxopt.solvers.sdp, run live by Debian's python): the optimal values agree.
TEST(SdpCrossCheck, RandomLmiMatchesCvxopt) {
  constexpr int kVars = 4, kSize = 5;
  // F_i symmetric with a fixed pattern; F_0 = I + 0.1 * pattern keeps x = 0 strictly feasible;
  // c = <F_i, Y0> for a PD Y0 makes the problem bounded (c'x >= -<F_0, Y0>).
  std::vector<Mat> F(kVars + 1, Mat::Zero(kSize, kSize));
  for (int k = 0; k <= kVars; ++k)
    for (int i = 0; i < kSize; ++i)
      for (int j = i; j < kSize; ++j) {
        // Nonlinear in k so that the F_i are linearly independent.
        const double v =
            std::sin(1.0 + 3.7 * k * (i + 1) + 1.3 * i + 0.7 * j * j + 0.37 * k * k * j);
        F[k](i, j) = F[k](j, i) = v;
      }
  F[0] = Mat::Identity(kSize, kSize) + 0.1 * F[0];
  Mat Y0 = Mat::Identity(kSize, kSize);
  Y0(0, 1) = Y0(1, 0) = 0.3;
  Vec c(kVars);
  for (int k = 0; k < kVars; ++k) c(k) = (F[k + 1] * Y0).trace();

  std::ostringstream script;
  script.precision(17);
  script << "import cvxopt, cvxopt.solvers as s\n"
            "s.options['show_progress']=False\ns.options['abstol']=1e-9\n"
            "s.options['reltol']=1e-9\ns.options['feastol']=1e-9\n";
  auto mat = [&](const Mat& M, double sign) {
    std::ostringstream o;
    o.precision(17);
    o << "[";
    for (int j = 0; j < kSize; ++j)
      for (int i = 0; i < kSize; ++i) o << sign * M(i, j) << ",";
    o << "]";
    return o.str();
  };
  // cvxopt: min c'x s.t. sum x_i G_i + S = h, S >= 0; ours F_0 + sum x_i F_i >= 0.
  script << "G=cvxopt.matrix([";
  for (int k = 1; k <= kVars; ++k) script << mat(F[k], -1.0) << ",";
  script << "],(" << kSize * kSize << "," << kVars << "))\n";
  script << "h=cvxopt.matrix(" << mat(F[0], 1.0) << ",(" << kSize << "," << kSize << "))\n";
  script << "c=cvxopt.matrix([";
  for (int k = 0; k < kVars; ++k) script << c(k) << ",";
  script << "])\nr=s.sdp(c,Gs=[G],hs=[h])\nprint(r['status'], repr(r['primal objective']))\n";
  const std::string path = ::testing::TempDir() + "/sdp_cvxopt_check.py";
  {
    std::ofstream f(path);
    f << script.str();
  }
  FILE* pipe = popen((std::string(ALICEBENCH_PYTHON) + " " + path).c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  char buf[256] = {0};
  std::string out;
  while (fgets(buf, sizeof buf, pipe) != nullptr) out += buf;
  ASSERT_EQ(pclose(pipe), 0) << out;
  std::istringstream in(out);
  std::string status;
  double reference = 0.0;
  in >> status >> reference;
  ASSERT_EQ(status, "optimal") << out;

  LmiProblem p(kVars);
  const int b = p.AddSdpBlock(kSize);
  for (int i = 0; i < kSize; ++i)
    for (int j = i; j < kSize; ++j) {
      p.AddConstant(b, i, j, F[0](i, j));
      for (int k = 0; k < kVars; ++k) p.AddCoefficient(k, b, i, j, F[k + 1](i, j));
    }
  for (int k = 0; k < kVars; ++k) p.AddObjective(k, c(k));
  for (SdpLibrary lib : {SdpLibrary::kCsdp, SdpLibrary::kSdpa}) {
    SdpOptions o;
    o.library = lib;
    absl::StatusOr<SdpSolution> s = SolveLmi(p, o);
    ASSERT_TRUE(s.ok()) << s.status();
    ASSERT_TRUE(Solved(*s)) << SdpLibraryName(lib) << " " << s->library_status;
    EXPECT_NEAR(s->primal_objective, reference, kTol * (1.0 + std::abs(reference)))
        << SdpLibraryName(lib);
  }
}

}  // namespace
}  // namespace alicebench
