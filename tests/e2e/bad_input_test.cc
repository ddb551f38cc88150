// Bad input over the wire: every spec of tests/data/bad_specs (MANIFEST) sent to CreateJob as
// spec_text is refused with the expected code and a BadRequest field, and the server still
// serves after each (health SERVING, a valid job still runs). Also malformed proto specs that
// no spec file can produce (inconsistent Matrix rows/cols/data, huge declared sizes).
#include <cmath>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/service_client.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/e2e/e2e_util.h"
#include "worker/model/validate.h"

namespace alicebench {
namespace {

using testing::HealthStatus;
using testing::ReadFile;
using testing::SmallSpec;
using testing::TempDir;

class BadInputTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.db = dir_.File("bad.db");
    c.threads = 1;
    absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = std::move(*s);
    client_ = ServiceClient::Connect(server_->address(), absl::Seconds(30));
  }
  void ExpectStillServing(const std::string& after) {
    EXPECT_EQ(HealthStatus(server_->address()), 1) << "after " << after;
    v1::CreateJobRequest ok;
    *ok.mutable_spec() = SmallSpec(2, 10);
    ok.set_validate_only(true);
    EXPECT_TRUE(client_->CreateJob(ok).ok()) << "after " << after;
  }
  void Expect(const v1::CreateJobRequest& req, absl::StatusCode code, const std::string& field,
              const std::string& what) {
    absl::Status s = client_->CreateJob(req).status();
    EXPECT_EQ(s.code(), code) << what << ": " << s;
    EXPECT_TRUE(absl::StartsWith(ErrorField(s), field))
        << what << ": field \"" << ErrorField(s) << "\", expected \"" << field << "...\" (" << s
        << ")";
    EXPECT_FALSE(ErrorReason(s).empty()) << what;
    ExpectStillServing(what);
  }

  TempDir dir_;
  std::unique_ptr<ServiceServer> server_;
  std::unique_ptr<ServiceClient> client_;
};

TEST_F(BadInputTest, CorpusOfMalformedSpecFiles) {
  const std::string dir = std::string(ALICEBENCH_SOURCE_DIR) + "/tests/data/bad_specs";
  const std::vector<testing::ManifestEntry> entries = testing::ReadManifest(dir);
  ASSERT_GE(entries.size(), 20u);
  for (const testing::ManifestEntry& e : entries) {
    v1::CreateJobRequest req;
    req.mutable_spec_text()->set_text(ReadFile(dir + "/" + e.file));
    req.mutable_spec_text()->set_format(absl::EndsWith(e.file, ".json") ? v1::SpecText::JSON
                                                                         : v1::SpecText::TOML);
    Expect(req, e.code, e.field, e.file);
  }
  // Nothing was stored.
  absl::StatusOr<v1::ListJobsResponse> jobs = client_->ListJobs(v1::ListJobsRequest());
  ASSERT_TRUE(jobs.ok());
  EXPECT_EQ(jobs->jobs_size(), 0);
}

TEST_F(BadInputTest, HugeDimensionsAreRefusedByTheCap) {
  // A 65 x 65 system: one above kMaxDimension.
  const int n = 65;
  std::string A = "[", B = "[", sigma = "[";
  for (int i = 0; i < n; ++i) {
    absl::StrAppend(&A, i ? ", [" : "[");
    absl::StrAppend(&B, i ? ", [" : "[");
    for (int j = 0; j < n; ++j) {
      absl::StrAppend(&A, j ? ", " : "", i == j ? "0.5" : "0.0");
      absl::StrAppend(&B, j ? ", " : "", i == j ? "1.0" : "0.0");
    }
    absl::StrAppend(&A, "]");
    absl::StrAppend(&B, "]");
    absl::StrAppend(&sigma, i ? ", 1.0" : "1.0");
  }
  absl::StrAppend(&A, "]");
  absl::StrAppend(&B, "]");
  absl::StrAppend(&sigma, "]");
  v1::CreateJobRequest req;
  req.mutable_spec_text()->set_text(absl::StrCat(
      "horizon = 10\ntrials = 2\n[system]\nA = ", A, "\nB = ", B, "\n[disturbance]\nsigma = ",
      sigma, "\n[cost]\neta = 1.0\nbeta = 1.0\n[[algorithms]]\nlabel = \"optimal\"\noptimal = {}\n"));
  Expect(req, absl::StatusCode::kResourceExhausted, "spec_text.system", "65x65 system");
}

TEST_F(BadInputTest, MalformedProtoMatrices) {
  // Specs sent as messages can say things no file can: rows x cols != data, sizes near 2^32.
  struct Case {
    const char* what;
    void (*mutate)(v1::ExperimentSpec*);
    const char* field;
  };
  const Case cases[] = {
      {"rows x cols != data",
       [](v1::ExperimentSpec* s) { s->mutable_system()->mutable_a()->add_data(1.0); },
       "spec.system.A"},
      {"declared 4294967295 x 4294967295",
       [](v1::ExperimentSpec* s) {
         s->mutable_system()->mutable_a()->set_rows(4294967295u);
         s->mutable_system()->mutable_a()->set_cols(4294967295u);
       },
       "spec.system"},
      {"empty B", [](v1::ExperimentSpec* s) { s->mutable_system()->clear_b(); }, "spec.system.B"},
      {"NaN in B",
       [](v1::ExperimentSpec* s) { s->mutable_system()->mutable_b()->set_data(0, std::nan("")); },
       "spec.system.B"},
      {"+inf sigma",
       [](v1::ExperimentSpec* s) { s->mutable_disturbance()->set_sigma(1, HUGE_VAL); },
       "spec.disturbance.sigma"},
      {"zero horizon", [](v1::ExperimentSpec* s) { s->set_horizon(0); }, "spec.horizon"},
      {"label with no algorithm params",
       [](v1::ExperimentSpec* s) { s->mutable_algorithms(0)->clear_alice(); },
       "spec.algorithms[0]"},
  };
  for (const Case& c : cases) {
    v1::CreateJobRequest req;
    *req.mutable_spec() = SmallSpec(2, 10);
    c.mutate(req.mutable_spec());
    absl::Status s = client_->CreateJob(req).status();
    EXPECT_TRUE(s.code() == absl::StatusCode::kInvalidArgument ||
                s.code() == absl::StatusCode::kResourceExhausted)
        << c.what << ": " << s;
    EXPECT_TRUE(absl::StartsWith(ErrorField(s), c.field))
        << c.what << ": field \"" << ErrorField(s) << "\" (" << s << ")";
    ExpectStillServing(c.what);
  }
}

}  // namespace
}  // namespace alicebench
