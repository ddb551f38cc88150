#include "worker/solvers/riccati.h"

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

namespace alicebench {
namespace {

// scipy's solve_discrete_are (QZ-based) and our doubling agree to rounding on well-conditioned
// problems; 1e-8 relative leaves room for the conditioning of the random instances below
// (closed-loop spectral radii up to ~0.99) without hiding a wrong formula (errors there are O(1)).
constexpr double kScipyRelTol = 1e-8;
// Dean et al. 2018's check value, J* = tr(P) for their system, quoted to 4 decimals (SPEC 4).
constexpr double kDeanJStar = 32.8043;
constexpr double kDeanJStarTol = 5e-5;

Mat DeanA() {
  Mat A(3, 3);
  A << 1.01, 0.01, 0, 0.01, 1.01, 0.01, 0, 0.01, 1.01;
  return A;
}

nlohmann::json ToJson(const Mat& M) {
  nlohmann::json rows = nlohmann::json::array();
  for (int i = 0; i < M.rows(); ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (int j = 0; j < M.cols(); ++j) row.push_back(M(i, j));
    rows.push_back(row);
  }
  return rows;
}

Mat FromJson(const nlohmann::json& j) {
  Mat M(j.size(), j[0].size());
  for (size_t i = 0; i < j.size(); ++i)
    for (size_t k = 0; k < j[i].size(); ++k) M(i, k) = j[i][k].get<double>();
  return M;
}

// Runs tests/reference/riccati_scipy.py on `problems`.
nlohmann::json Scipy(const nlohmann::json& problems) {
  const auto dir = std::filesystem::temp_directory_path();
  const std::string in = (dir / ("riccati_in_" + std::to_string(getpid()) + ".json")).string();
  const std::string out = (dir / ("riccati_out_" + std::to_string(getpid()) + ".json")).string();
  std::ofstream(in) << problems.dump();
  const std::string cmd = std::string(ALICEBENCH_PYTHON) + " " + ALICEBENCH_SOURCE_DIR +
                          "/tests/reference/riccati_scipy.py " + in + " " + out;
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream f(out);
  nlohmann::json result = nlohmann::json::parse(f);
  std::filesystem::remove(in);
  std::filesystem::remove(out);
  return result;
}

void ExpectDareProperties(const Mat& A, const Mat& B, const Mat& Q, const Mat& R,
                          const DareSolution& s) {
  EXPECT_LE((s.P - s.P.transpose()).norm(), 1e-12 * s.P.norm());  // symmetric by construction
  Eigen::SelfAdjointEigenSolver<Mat> es(s.P);
  EXPECT_GE(es.eigenvalues().minCoeff(), -1e-10 * s.P.norm());  // PSD
  const Mat BtPB = B.transpose() * s.P * B;
  const Mat res = A.transpose() * s.P * A - s.P -
                  A.transpose() * s.P * B * (R + BtPB).inverse() * B.transpose() * s.P * A + Q;
  EXPECT_LE(res.norm(), 1e-9 * std::max(1.0, s.P.norm()));
  EXPECT_LT(SpectralRadius(A + B * s.K), 1.0);
}

TEST(DareTest, DeanSystemJStar) {
  const Mat A = DeanA(), B = Mat::Identity(3, 3), Q = 10 * Mat::Identity(3, 3),
            R = Mat::Identity(3, 3);
  absl::StatusOr<DareSolution> s = SolveDare(A, B, Q, R);
  ASSERT_TRUE(s.ok()) << s.status();
  ExpectDareProperties(A, B, Q, R, *s);
  // J* = tr(P W), W = sigma^2 I = I under DEAN.
  EXPECT_NEAR(s->P.trace(), kDeanJStar, kDeanJStarTol);
}

TEST(DareTest, ScalarClosedForm) {
  // A = 2, B = Q = R = 1: P^2 - 4P - 1 = 0, P = 2 + sqrt(5); K = -2P / (1 + P).
  Mat A(1, 1), B(1, 1), Q(1, 1), R(1, 1);
  A << 2;
  B << 1;
  Q << 1;
  R << 1;
  absl::StatusOr<DareSolution> s = SolveDare(A, B, Q, R);
  ASSERT_TRUE(s.ok()) << s.status();
  const double P = 2 + std::sqrt(5.0);
  EXPECT_NEAR(s->P(0, 0), P, 1e-12 * P);
  EXPECT_NEAR(s->K(0, 0), -2 * P / (1 + P), 1e-12);
}

TEST(DareTest, MatchesScipyOnRandomProblems) {
  std::mt19937_64 gen(7);
  std::normal_distribution<double> N(0.0, 1.0);
  std::vector<std::array<Mat, 4>> cases;
  nlohmann::json problems = nlohmann::json::array();
  for (int k = 0; k < 30; ++k) {
    const int n = 1 + k % 5, m = 1 + (k / 5) % 3;
    Mat A(n, n), B(n, m), Lq(n, n), Lr(m, m);
    for (int i = 0; i < A.size(); ++i) A.data()[i] = N(gen) * 0.7;  // some unstable modes
    for (int i = 0; i < B.size(); ++i) B.data()[i] = N(gen);
    for (int i = 0; i < Lq.size(); ++i) Lq.data()[i] = N(gen);
    for (int i = 0; i < Lr.size(); ++i) Lr.data()[i] = N(gen);
    const Mat Q = Lq * Lq.transpose() + 1e-3 * Mat::Identity(n, n);
    const Mat R = Lr * Lr.transpose() + 0.1 * Mat::Identity(m, m);
    cases.push_back({A, B, Q, R});
    problems.push_back({{"kind", "dare"}, {"A", ToJson(A)}, {"B", ToJson(B)}, {"Q", ToJson(Q)},
                        {"R", ToJson(R)}});
  }
  const nlohmann::json ref = Scipy(problems);
  ASSERT_EQ(ref.size(), cases.size());
  for (size_t k = 0; k < cases.size(); ++k) {
    const auto& [A, B, Q, R] = cases[k];
    absl::StatusOr<DareSolution> s = SolveDare(A, B, Q, R);
    ASSERT_TRUE(s.ok()) << "case " << k << ": " << s.status();
    ExpectDareProperties(A, B, Q, R, *s);
    const Mat P_ref = FromJson(ref[k]["P"]), K_ref = FromJson(ref[k]["K"]);
    EXPECT_LE((s->P - P_ref).norm(), kScipyRelTol * P_ref.norm()) << "case " << k;
    EXPECT_LE((s->K - K_ref).norm(), kScipyRelTol * std::max(1.0, K_ref.norm())) << "case " << k;
  }
}

TEST(DareTest, TypedFailures) {
  const Mat I = Mat::Identity(2, 2);
  Mat A(2, 2);
  A << 1.5, 0, 0, 0.5;
  Mat B(2, 1);
  B << 0, 1;  // the unstable mode 1.5 is not reachable
  Mat R1 = Mat::Identity(1, 1);
  absl::StatusOr<DareSolution> s = SolveDare(A, B, I, R1);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(s.status().message().find("stabilisable"), std::string::npos);
  // Stabilisable once the stable mode is the unreachable one.
  A << 0.5, 0, 0, 1.5;
  EXPECT_TRUE(SolveDare(A, B, I, R1).ok());

  Mat Qbad = -I;
  EXPECT_EQ(SolveDare(A, B, Qbad, R1).status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(SolveDare(A, B, I, Mat::Zero(1, 1)).status().code(),
            absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(SolveDare(A, B, Mat::Identity(3, 3), R1).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(DlyapTest, MatchesScipyAndFailsWhenUnstable) {
  std::mt19937_64 gen(11);
  std::normal_distribution<double> N(0.0, 1.0);
  std::vector<std::pair<Mat, Mat>> cases;
  nlohmann::json problems = nlohmann::json::array();
  for (int k = 0; k < 10; ++k) {
    const int n = 1 + k % 4;
    Mat A(n, n), L(n, n);
    for (int i = 0; i < A.size(); ++i) A.data()[i] = N(gen);
    A *= 0.95 / SpectralRadius(A);
    for (int i = 0; i < L.size(); ++i) L.data()[i] = N(gen);
    const Mat W = L * L.transpose();
    cases.emplace_back(A, W);
    problems.push_back({{"kind", "dlyap"}, {"A", ToJson(A)}, {"W", ToJson(W)}});
  }
  const nlohmann::json ref = Scipy(problems);
  for (size_t k = 0; k < cases.size(); ++k) {
    absl::StatusOr<Mat> X = SolveDlyap(cases[k].first, cases[k].second);
    ASSERT_TRUE(X.ok());
    const Mat X_ref = FromJson(ref[k]["X"]);
    EXPECT_LE((*X - X_ref).norm(), kScipyRelTol * X_ref.norm()) << "case " << k;
  }
  EXPECT_EQ(SolveDlyap(DeanA(), Mat::Identity(3, 3)).status().code(),
            absl::StatusCode::kFailedPrecondition);
}

}  // namespace
}  // namespace alicebench
