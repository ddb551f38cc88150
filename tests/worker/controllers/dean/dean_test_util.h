// Helpers of the Dean baseline tests: JSON <-> Eigen, the python reference, the preset.
#ifndef ALICEBENCH_TESTS_WORKER_DEAN_TEST_UTIL_H_
#define ALICEBENCH_TESTS_WORKER_DEAN_TEST_UTIL_H_

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>
#include <random>
#include <string>

#include "worker/experiment/experiment.h"
#include "worker/linalg.h"
#include "worker/model/proto_eigen.h"
#include "worker/model/spec_io.h"

namespace alicebench::dean_test {

// A random symmetric PD d x d matrix with condition number `cond`: U diag(cond^(i/(d-1))) U'
// for a Haar-ish orthogonal U (QR of a Gaussian matrix drawn from `gen`).
inline Mat RandomPd(int d, double cond, std::mt19937_64& gen) {
  std::normal_distribution<double> g;
  Mat G(d, d);
  for (int i = 0; i < d; ++i)
    for (int j = 0; j < d; ++j) G(i, j) = g(gen);
  Eigen::HouseholderQR<Mat> qr(G);
  const Mat U = qr.householderQ();
  Vec w(d);
  for (int i = 0; i < d; ++i) w(i) = std::pow(cond, static_cast<double>(i) / (d - 1));
  return U * w.asDiagonal() * U.transpose();
}

inline nlohmann::json ToJson(const Mat& M) {
  nlohmann::json rows = nlohmann::json::array();
  for (int i = 0; i < M.rows(); ++i) {
    nlohmann::json row = nlohmann::json::array();
    for (int j = 0; j < M.cols(); ++j) row.push_back(M(i, j));
    rows.push_back(row);
  }
  return rows;
}

inline Mat FromJson(const nlohmann::json& j) {
  Mat M(j.size(), j[0].size());
  for (size_t i = 0; i < j.size(); ++i)
    for (size_t k = 0; k < j[i].size(); ++k) M(i, k) = j[i][k].get<double>();
  return M;
}

// Runs tests/reference/dean_reference.py (numpy/scipy) on `problems`.
inline nlohmann::json Reference(const nlohmann::json& problems) {
  static int counter = 0;
  const auto dir = std::filesystem::temp_directory_path();
  const std::string tag = std::to_string(getpid()) + "_" + std::to_string(counter++);
  const std::string in = (dir / ("dean_in_" + tag + ".json")).string();
  const std::string out = (dir / ("dean_out_" + tag + ".json")).string();
  std::ofstream(in) << problems.dump();
  const std::string cmd = std::string(ALICEBENCH_PYTHON) + " " + ALICEBENCH_SOURCE_DIR +
                          "/tests/reference/dean_reference.py " + in + " " + out;
  EXPECT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::ifstream f(out);
  nlohmann::json result = nlohmann::json::parse(f);
  std::filesystem::remove(in);
  std::filesystem::remove(out);
  return result;
}

inline Mat DeanA() {
  Mat A(3, 3);
  A << 1.01, 0.01, 0, 0.01, 1.01, 0.01, 0, 0.01, 1.01;
  return A;
}

// experiments/dean2018.toml, parsed.
inline v1::ExperimentSpec DeanPreset() {
  absl::StatusOr<v1::ExperimentSpec> spec =
      ParseSpecFile(std::string(ALICEBENCH_SOURCE_DIR) + "/experiments/dean2018.toml");
  EXPECT_TRUE(spec.ok()) << spec.status();
  return spec.ok() ? *spec : v1::ExperimentSpec();
}

inline std::shared_ptr<const Experiment> Create(const v1::ExperimentSpec& spec) {
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(spec);
  EXPECT_TRUE(e.ok()) << e.status();
  return e.ok() ? *e : nullptr;
}

}  // namespace alicebench::dean_test

#endif  // ALICEBENCH_TESTS_WORKER_DEAN_TEST_UTIL_H_
