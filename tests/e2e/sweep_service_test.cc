// A swept spec through the service (real loopback gRPC, a real SQLite file): the server expands
// the sweep of a spec text, stores and runs the expanded spec, and GetCurves answers for every
// expanded label; an invalid sweep point is refused naming its expanded entry.
#include <set>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/service_client.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/e2e/e2e_util.h"
#include "worker/model/spec_io.h"
#include "worker/model/sweep.h"

namespace alicebench {
namespace {

using testing::SmallSpecToml;
using testing::TempDir;

constexpr int64_t kTrials = 6;
constexpr int64_t kHorizon = 60;

// alice (swept: 2 x 2) and optimal.
std::string SweptToml(const std::string& gammas) {
  return SmallSpecToml(kTrials, kHorizon) + absl::StrCat(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
values = )",
                                                         gammas, R"(
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.deadband_action"
values = ["ZERO", "HOLD"]
)");
}

class SweepServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.db = dir_.File("sweep.db");
    c.threads = 2;
    c.watch_interval_ms = 20;
    absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = std::move(*s);
    client_ = ServiceClient::Connect(server_->address(), absl::Seconds(30));
  }
  void TearDown() override {
    client_.reset();
    if (server_) server_->Shutdown(absl::Seconds(2));
  }

  absl::StatusOr<v1::Job> Submit(const std::string& toml) {
    v1::CreateJobRequest req;
    req.mutable_spec_text()->set_text(toml);
    req.mutable_spec_text()->set_format(v1::SpecText::TOML);
    return client_->CreateJob(req);
  }

  TempDir dir_;
  std::unique_ptr<ServiceServer> server_;
  std::unique_ptr<ServiceClient> client_;
};

TEST_F(SweepServiceTest, ASweptSpecYieldsCurvesForEveryExpandedLabel) {
  const std::string toml = SweptToml("[1.2, 1.5]");
  absl::StatusOr<v1::Job> job = Submit(toml);
  ASSERT_TRUE(job.ok()) << job.status();
  const std::vector<std::string> want = {
      "alice[gamma=1.2,deadband_action=ZERO]", "alice[gamma=1.2,deadband_action=HOLD]",
      "alice[gamma=1.5,deadband_action=ZERO]", "alice[gamma=1.5,deadband_action=HOLD]", "optimal"};
  // The stored spec is the expanded one: its hash is the expanded spec's.
  absl::StatusOr<v1::ExperimentSpec> parsed = ParseSpec(toml, SpecFormat::kToml);
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  absl::StatusOr<SweepExpansion> expanded = ExpandSweeps(*parsed);
  ASSERT_TRUE(expanded.ok()) << expanded.status();
  EXPECT_EQ(job->spec_hash(), absl::StrFormat("%016x", SpecHash(expanded->spec)));
  EXPECT_EQ(job->progress().trials_total(), kTrials * static_cast<int64_t>(want.size()));

  absl::StatusOr<v1::JobProgress> last =
      client_->WatchJob(job->name(), [](const v1::JobProgress&) {});
  ASSERT_TRUE(last.ok()) << last.status();
  ASSERT_EQ(last->state(), v1::Job::SUCCEEDED);

  v1::GetCurvesRequest req;
  req.set_job(job->name());
  req.set_metric(v1::REGRET_PATH);
  absl::StatusOr<v1::GetCurvesResponse> curves = client_->GetCurves(req);
  ASSERT_TRUE(curves.ok()) << curves.status();
  std::vector<std::string> got;
  for (const v1::AlgorithmCurve& c : curves->curves()) {
    got.push_back(c.label());
    EXPECT_EQ(c.trials(), kTrials) << c.label();
    EXPECT_GT(c.steps_size(), 0) << c.label();
  }
  EXPECT_EQ(got, want);

  // One expanded label on its own.
  req.add_algorithms(want[2]);
  curves = client_->GetCurves(req);
  ASSERT_TRUE(curves.ok()) << curves.status();
  ASSERT_EQ(curves->curves_size(), 1);
  EXPECT_EQ(curves->curves(0).label(), want[2]);
}

TEST_F(SweepServiceTest, AnInvalidPointIsRefusedNamingItsExpandedEntry) {
  absl::StatusOr<v1::Job> job = Submit(SweptToml("[1.2, 0.5]"));
  ASSERT_FALSE(job.ok());
  EXPECT_EQ(job.status().code(), absl::StatusCode::kInvalidArgument) << job.status();
  // The path is the expanded spec's (the third entry); the message names the sweep point.
  EXPECT_EQ(ErrorField(job.status()), "spec_text.algorithms[2].alice.gamma") << job.status();
  EXPECT_NE(std::string(job.status().message())
                .find("(algorithms[2] is alice[gamma=0.5,deadband_action=ZERO]: point 3 of 4 "
                      "of sweeps[0], over algorithms[0])"),
            std::string::npos)
      << job.status();

  // Past the cap of entries: RESOURCE_EXHAUSTED naming the sweeps.
  std::string many = "[";
  for (int i = 0; i < 40; ++i) absl::StrAppend(&many, i == 0 ? "" : ", ", 1.5 + 0.01 * i);
  job = Submit(SweptToml(many + "]"));
  ASSERT_FALSE(job.ok());
  EXPECT_EQ(job.status().code(), absl::StatusCode::kResourceExhausted) << job.status();
  EXPECT_EQ(ErrorField(job.status()), "spec_text.sweeps") << job.status();
}

}  // namespace
}  // namespace alicebench
