// Issue 10, section 1 (c): whole trials of the paper's presets with every solve of Alice's
// Eq. (9) [k] certified (alice_solver.h: the objective recomputed in long double from K and a
// Lagrangian duality-gap bound within kCertificateTol), diverging trajectories included: they
// are where S becomes ill-conditioned (||x|| to 1e7 and beyond, up to the divergence cap).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include <gtest/gtest.h>

#include "worker/experiment/experiment.h"
#include "worker/model/spec_io.h"
#include "worker/runner/runner.h"

namespace alicebench {
namespace {

struct Preset {
  const char* file;
  int64_t trials;  // the first this many trials (each runs the preset's full horizon)
};

TEST(AliceTrialsCertifiedTest, EverySolveOfThePaperPresetsIsCertified) {
  const std::string src = ALICEBENCH_SOURCE_DIR;
  int64_t solves = 0, trials_run = 0, diverged = 0;
  double worst = 0.0, largest_x = 0.0;
  for (const Preset& preset : {Preset{"alice_exp1.toml", 40}, Preset{"alice_exp2.toml", 100},
                               Preset{"alice_exp3.toml", 500}}) {
    absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecFile(src + "/experiments/" + preset.file);
    ASSERT_TRUE(spec.ok()) << spec.status();
    absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(*spec);
    ASSERT_TRUE(e.ok()) << preset.file << ": " << e.status();
    for (int a = 0; a < static_cast<int>((*e)->algorithms().size()); ++a) {
      if ((*e)->algorithms()[a].spec.params_case() != v1::AlgorithmSpec::kAlice) continue;
      for (int64_t trial = 0; trial < preset.trials; ++trial) {
        Controller::DesignLog log;
        const TrialResult r = RunTrial(**e, a, trial, nullptr, &log);
        ++trials_run;
        if (r.outcome == Outcome::kDiverged) ++diverged;
        for (double x2 : r.x_norm2)
          if (std::isfinite(x2)) largest_x = std::max(largest_x, x2);
        const auto col = [&](const char* name) {
          return static_cast<size_t>(
              std::find(log.columns.begin(), log.columns.end(), name) - log.columns.begin());
        };
        const size_t certified = col("certified"), kkt = col("kkt_residual"), step = col("step");
        ASSERT_LT(certified, log.columns.size());
        for (const std::vector<std::string>& row : log.rows) {
          ++solves;
          ASSERT_EQ(row[certified], "1")
              << preset.file << " " << (*e)->algorithms()[a].label << " trial " << trial
              << " step " << row[step] << ": kkt_residual " << row[kkt];
          worst = std::max(worst, std::stod(row[kkt]));
        }
      }
    }
  }
  std::printf("%lld trials (%lld diverged), %lld solves certified; worst kkt_residual %.3g, "
              "largest ||x|| %.3g\n",
              static_cast<long long>(trials_run), static_cast<long long>(diverged),
              static_cast<long long>(solves), worst, largest_x);
  // The corpus reaches the ill-conditioned regime the issue is about.
  EXPECT_GT(largest_x, 1e6);
}

}  // namespace
}  // namespace alicebench
