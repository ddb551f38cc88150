#include "worker/model/trial.h"

#include <cmath>
#include <limits>

#include <gtest/gtest.h>

namespace alicebench {
namespace {

TrialResult Sample() {
  TrialResult r;
  r.cum_cost = {1.0, 2.5};
  r.cum_comparator_cost = {1.0, 2.0};
  r.x_norm2 = {0.5, 0.25};
  r.x_norminf = {0.5, 0.2};
  r.u_norm2 = {0.1, 0.0};
  r.counters.resize(2);
  return r;
}

TEST(DigestTest, ChangesWithAnyBitOfAnySeries) {
  const TrialResult base = Sample();
  const uint64_t d = ComputeDigest(base);
  EXPECT_EQ(d, ComputeDigest(Sample()));

  TrialResult r = Sample();
  r.u_norm2[1] = -0.0;  // same value, different bits: the digest is bit-exact
  EXPECT_NE(d, ComputeDigest(r));
  r = Sample();
  r.cum_cost[0] = std::nextafter(1.0, 2.0);
  EXPECT_NE(d, ComputeDigest(r));
  r = Sample();
  r.counters[1].infeasible_steps = 1;
  EXPECT_NE(d, ComputeDigest(r));
  r = Sample();
  r.outcome = Outcome::kDiverged;
  EXPECT_NE(d, ComputeDigest(r));
}

TEST(OutcomeTest, Names) {
  EXPECT_STREQ(OutcomeName(Outcome::kOk), "OK");
  EXPECT_STREQ(OutcomeName(Outcome::kDiverged), "DIVERGED");
  EXPECT_STREQ(OutcomeName(Outcome::kAlgorithmFailed), "ALGORITHM_FAILED");
}

}  // namespace
}  // namespace alicebench
