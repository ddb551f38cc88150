// The independent Python client (tests/e2e/python_client.py, Debian's python3-grpcio) against
// a server on loopback with a real SQLite file: submit, wait, curves checked against numpy,
// health SERVING, reflection, error details.
#include <sys/wait.h>

#include <cstdlib>
#include <string>

#include "absl/strings/str_cat.h"
#include "client/service_client.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/e2e/e2e_util.h"

namespace alicebench {
namespace {

TEST(PythonClientTest, SubmitsReadsCurvesAndSeesHealthServing) {
  testing::TempDir dir;
  ServerConfig c;
  c.listen = "127.0.0.1:0";
  c.db = dir.File("py.db");
  c.threads = 2;
  absl::StatusOr<std::unique_ptr<ServiceServer>> server = ServiceServer::Start(c);
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string src = ALICEBENCH_SOURCE_DIR;
  const std::string cmd =
      absl::StrCat(ALICEBENCH_PYTHON, " ", src, "/tests/e2e/python_client.py --address ",
                   (*server)->address(), " --proto-dir ", src, "/proto --work ", dir.path().string());
  const int rc = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(rc)) << cmd;
  EXPECT_EQ(WEXITSTATUS(rc), 0) << cmd;

  // What the Python client created is visible to this one.
  auto client = ServiceClient::Connect((*server)->address(), absl::Seconds(10));
  v1::ListJobsRequest req;
  req.set_filter("labels.client = python");
  absl::StatusOr<v1::ListJobsResponse> jobs = client->ListJobs(req);
  ASSERT_TRUE(jobs.ok()) << jobs.status();
  ASSERT_EQ(jobs->jobs_size(), 1);
  EXPECT_EQ(jobs->jobs(0).request_id(), "python-client");
  EXPECT_EQ(jobs->jobs(0).state(), v1::Job::SUCCEEDED);
}

// Every refusal of tests/data/bad_specs and tests/data/hostile_specs decodes in the Python
// client (details included) and fits gRPC's default 8 KiB of metadata (python_errors.py).
TEST(PythonClientTest, EveryRefusalDecodesAndFitsTheDefaultMetadataLimit) {
  testing::TempDir dir;
  ServerConfig c;
  c.listen = "127.0.0.1:0";
  c.db = dir.File("py_errors.db");
  c.threads = 1;
  absl::StatusOr<std::unique_ptr<ServiceServer>> server = ServiceServer::Start(c);
  ASSERT_TRUE(server.ok()) << server.status();
  const std::string src = ALICEBENCH_SOURCE_DIR;
  const std::string cmd = absl::StrCat(
      ALICEBENCH_PYTHON, " ", src, "/tests/e2e/python_errors.py --address ", (*server)->address(),
      " --proto-dir ", src, "/proto --work ", dir.path().string(), " ", src,
      "/tests/data/bad_specs ", src, "/tests/data/hostile_specs");
  const int rc = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(rc)) << cmd;
  EXPECT_EQ(WEXITSTATUS(rc), 0) << cmd;
}

}  // namespace
}  // namespace alicebench
