#include "worker/model/rng.h"

#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include <gtest/gtest.h>

namespace alicebench {
namespace {

// A correct generator fails a KS test at this level once in 10^4 runs; a wrong distribution
// (normal instead of t_5, a missing scale) gives p-values below 1e-20 at 100k samples.
constexpr double kKsMinPValue = 1e-4;
constexpr int kSamples = 100000;

double KsPValue(const std::vector<double>& x, const std::string& dist_and_args) {
  const std::string path = (std::filesystem::temp_directory_path() /
                            ("rng_ks_" + std::to_string(getpid()) + ".txt"))
                               .string();
  {
    std::ofstream f(path);
    f.precision(17);
    for (double v : x) f << v << "\n";
  }
  const std::string cmd = std::string(ALICEBENCH_PYTHON) + " " + ALICEBENCH_SOURCE_DIR +
                          "/tests/reference/ks_scipy.py " + path + " " + dist_and_args;
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(popen(cmd.c_str(), "r"), pclose);
  char buf[128] = {0};
  EXPECT_NE(fgets(buf, sizeof buf, pipe.get()), nullptr) << cmd;
  std::filesystem::remove(path);
  return std::atof(buf);
}

TEST(RngTest, DrawsArePureFunctionsOfTheirCoordinates) {
  const RandomStream a(1, 2, 3), b(1, 2, 3);
  Vec x(5), y(5);
  a.Normals(10, &x);
  b.Normals(10, &y);
  EXPECT_EQ(x, y);
  // Any coordinate changes the draw: step, slot, stream, trial, seed.
  Vec z(5);
  a.Normals(11, &z);
  EXPECT_NE(x, z);
  a.Normals(10, &z, 1);
  EXPECT_NE(x, z);
  RandomStream(1, 2, 4).Normals(10, &z);
  EXPECT_NE(x, z);
  RandomStream(1, 3, 3).Normals(10, &z);
  EXPECT_NE(x, z);
  RandomStream(2, 2, 3).Normals(10, &z);
  EXPECT_NE(x, z);
  // A longer vector extends a shorter one (blocks of four per counter).
  Vec longer(9);
  a.Normals(10, &longer);
  EXPECT_EQ(longer.head(5), x);
  EXPECT_NE(StreamIdForLabel("alice"), StreamIdForLabel("optimal"));
  EXPECT_NE(StreamIdForLabel(""), kEnvironmentStream);
}

TEST(RngTest, NormalsAreStandardNormal) {
  const RandomStream s(42, 0, kEnvironmentStream);
  std::vector<double> x;
  Vec v(3);
  for (int t = 0; x.size() < kSamples; ++t) {
    s.Normals(t, &v);
    for (int j = 0; j < 3; ++j) x.push_back(v(j));
  }
  EXPECT_GT(KsPValue(x, "norm"), kKsMinPValue);
}

TEST(RngTest, StudentTHasTheTDistribution) {
  const double dof = 5.0;
  const RandomStream s(7, 1, kEnvironmentStream);
  std::vector<double> x;
  Vec v(3);
  for (int t = 0; x.size() < kSamples; ++t) {
    s.StudentT(t, dof, &v);
    for (int j = 0; j < 3; ++j) x.push_back(v(j));
  }
  EXPECT_GT(KsPValue(x, "t 5"), kKsMinPValue);
  // And it is not a normal: the test has the power to tell them apart.
  EXPECT_LT(KsPValue(x, "norm"), kKsMinPValue);
}

TEST(RngTest, UniformsAreOpenAndUniform) {
  const RandomStream s(9, 0, 5);
  std::vector<double> x;
  for (int t = 0; t < kSamples; ++t) {
    const double u = s.Uniform(t, t % 7);
    ASSERT_GT(u, 0.0);
    ASSERT_LT(u, 1.0);
    x.push_back(u);
  }
  EXPECT_GT(KsPValue(x, "uniform"), kKsMinPValue);
}

}  // namespace
}  // namespace alicebench
