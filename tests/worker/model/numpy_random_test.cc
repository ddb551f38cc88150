// worker/model/numpy_random.h against numpy itself (Debian's python3-numpy): the integer outputs,
// random_sample() and the legacy standard_normal() of RandomState(seed), bit for bit, for
// several seeds and lengths (odd lengths end on a cached polar value); and the Dean protocol's
// NUMPY_LEGACY prime equals the prime replayed from numpy's draws given explicitly.
#include "worker/model/numpy_random.h"

#include <cstdint>
#include <cstdio>
#include <cstring>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "worker/experiment/experiment.h"
#include "worker/experiment/prime.h"
#include "worker/model/spec_io.h"

namespace alicebench {
namespace {

// The reference: numpy prints each double's 64 bits as hex (no decimal round trip involved).
std::vector<uint64_t> NumpyBits(const std::string& program) {
  const std::string cmd = absl::StrCat(ALICEBENCH_PYTHON, " -c '", program, "'");
  std::unique_ptr<FILE, int (*)(FILE*)> p(popen(cmd.c_str(), "r"), pclose);
  EXPECT_NE(p, nullptr) << cmd;
  std::vector<uint64_t> out;
  if (p == nullptr) return out;
  char line[64];
  while (std::fgets(line, sizeof line, p.get()) != nullptr) {
    out.push_back(std::stoull(line, nullptr, 16));
  }
  return out;
}

uint64_t Bits(double x) {
  uint64_t b;
  std::memcpy(&b, &x, sizeof b);
  return b;
}

// `body` run after `r = np.random.RandomState(seed)`, printing each double's bits in hex.
std::vector<uint64_t> RandomStateBits(uint32_t seed, const std::string& body) {
  return NumpyBits(absl::StrCat("import numpy as np\nr = np.random.RandomState(", seed, ")\n",
                                body));
}

// Seeds at the ends of numpy's range, their notebook's prime seed, and two others.
const uint32_t kSeeds[] = {0u, 1u, 45727u, 123456789u, 4294967295u};

TEST(NumpyRandomTest, IntegersMatchNumpy) {
  for (const uint32_t seed : kSeeds) {
    const std::vector<uint64_t> ref = RandomStateBits(
        seed, "for v in r.randint(0, 2**32, size=1000, dtype=np.uint64): print(\"%x\" % v)");
    ASSERT_EQ(ref.size(), 1000u) << seed;
    NumpyRandomState rs(seed);
    for (size_t i = 0; i < ref.size(); ++i) ASSERT_EQ(rs.NextUint32(), ref[i]) << seed << " " << i;
  }
}

TEST(NumpyRandomTest, RandomSampleMatchesNumpyBitForBit) {
  for (const uint32_t seed : kSeeds) {
    const std::vector<uint64_t> ref =
        RandomStateBits(seed, "for v in r.random_sample(777).view(np.uint64): print(\"%x\" % v)");
    ASSERT_EQ(ref.size(), 777u) << seed;
    NumpyRandomState rs(seed);
    for (size_t i = 0; i < ref.size(); ++i) {
      ASSERT_EQ(Bits(rs.RandomSample()), ref[i]) << seed << " " << i;
    }
  }
}

TEST(NumpyRandomTest, StandardNormalMatchesNumpyBitForBit) {
  for (const uint32_t seed : kSeeds) {
    for (const int length : {1, 2, 7, 600, 1001}) {
      // normal(size=k) in pieces, as their prime draws it, and standard_normal in one go.
      const std::vector<uint64_t> ref = RandomStateBits(
          seed, absl::StrCat(
          "a = [r.normal(size=3) for _ in range(", length / 3, ")]\n"
          "b = r.standard_normal(", length % 3, ")\n"
          "for v in np.concatenate(a + [b]).view(np.uint64): print(\"%x\" % v)"));
      ASSERT_EQ(ref.size(), static_cast<size_t>(length)) << seed;
      NumpyRandomState rs(seed);
      for (int i = 0; i < length; ++i) {
        ASSERT_EQ(Bits(rs.StandardNormal()), ref[i]) << seed << " " << length << " " << i;
      }
    }
  }
}

// dean2018's protocol with NUMPY_LEGACY, against the same protocol with numpy's draws written
// out as explicit draws: the same prime, bit for bit.
TEST(NumpyRandomTest, NumpyPrimeIsTheirNotebooksPrime) {
  const std::string head = R"(
horizon = 5
trials = 2
[system]
A = [[1.01, 0.01, 0.0], [0.01, 1.01, 0.01], [0.0, 0.01, 1.01]]
B = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
[disturbance]
sigma = [1.0, 1.0, 1.0]
[cost]
eta = 10.0
beta = 1.0
[[algorithms]]
label = "optimal"
optimal = {}
[protocol.prime]
length = 100
seed = 45727
)";
  const std::vector<uint64_t> ref = NumpyBits(
      "import numpy as np\n"
      "r = np.random.RandomState(45727)\n"
      "g, h = [], []\n"
      "for s in range(100):\n"
      "    g.append(r.normal(size=3)); h.append(r.normal(size=3))\n"
      "for v in np.concatenate(g + h).view(np.uint64): print(\"%x\" % v)");
  ASSERT_EQ(ref.size(), 600u);
  auto rows = [&](size_t offset) {
    std::ostringstream os;
    os.precision(17);
    os << "[";
    for (int s = 0; s < 100; ++s) {
      os << (s ? ", [" : "[");
      for (int j = 0; j < 3; ++j) {
        double v;
        std::memcpy(&v, &ref[offset + 3 * s + j], sizeof v);
        os << (j ? ", " : "") << v;
      }
      os << "]";
    }
    os << "]";
    return os.str();
  };
  absl::StatusOr<v1::ExperimentSpec> numpy =
      ParseSpec(head + "generator = \"NUMPY_LEGACY\"\n", SpecFormat::kToml);
  absl::StatusOr<v1::ExperimentSpec> given = ParseSpec(
      head + "excitation_draws = " + rows(0) + "\nnoise_draws = " + rows(300) + "\n",
      SpecFormat::kToml);
  ASSERT_TRUE(numpy.ok()) << numpy.status();
  ASSERT_TRUE(given.ok()) << given.status();
  absl::StatusOr<std::shared_ptr<const Experiment>> e1 = Experiment::Create(*numpy);
  absl::StatusOr<std::shared_ptr<const Experiment>> e2 = Experiment::Create(*given);
  ASSERT_TRUE(e1.ok()) << e1.status();
  ASSERT_TRUE(e2.ok()) << e2.status();
  PriorData p1, p2;
  (*e1)->prime()->Run(0, 0, &p1);
  (*e2)->prime()->Run(0, 1, &p2);
  ASSERT_EQ(p1.length(), 100);
  EXPECT_EQ(p1.X, p2.X);
  EXPECT_EQ(p1.U, p2.U);
  EXPECT_EQ(p1.X_next, p2.X_next);
  // A PHILOX prime with the same seed is another prime.
  absl::StatusOr<v1::ExperimentSpec> philox = ParseSpec(head, SpecFormat::kToml);
  ASSERT_TRUE(philox.ok());
  PriorData p3;
  (*Experiment::Create(*philox))->prime()->Run(0, 0, &p3);
  EXPECT_NE(p1.U, p3.U);
}

TEST(NumpyRandomTest, NumpyPrimeIsValidated) {
  const std::string head = R"(
horizon = 5
trials = 2
[system]
A = [[1.01]]
B = [[1.0]]
[disturbance]
sigma = [1.0]
[cost]
eta = 10.0
beta = 1.0
[[algorithms]]
label = "optimal"
optimal = {}
[protocol.prime]
generator = "NUMPY_LEGACY"
)";
  auto error = [&](const std::string& extra) {
    absl::StatusOr<v1::ExperimentSpec> s = ParseSpec(head + extra, SpecFormat::kToml);
    EXPECT_TRUE(s.ok()) << s.status();
    return std::string(Experiment::Create(*s).status().message());
  };
  EXPECT_EQ(error("").rfind("protocol.prime.seed: NUMPY_LEGACY needs a seed", 0), 0u);
  EXPECT_EQ(error("seed = 4294967296\n").rfind("protocol.prime.seed:", 0), 0u);
  EXPECT_EQ(error("seed = 1\nseeding = \"PER_TRIAL\"\n").rfind("protocol.prime.generator:", 0), 0u);
  EXPECT_EQ(error("seed = 1\nlength = 600000\n").rfind("protocol.prime.length:", 0), 0u);
  EXPECT_EQ(error("seed = 4294967295\n"), "");
}

}  // namespace
}  // namespace alicebench
