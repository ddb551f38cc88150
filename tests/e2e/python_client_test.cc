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

const std::string kSource = ALICEBENCH_SOURCE_DIR;

// Starts a server on 127.0.0.1:0 with its database in `dir`, then runs the Python `script`
// (tests/e2e/) against it with --address, --proto-dir and --work, and `args` after them; the
// script must exit 0.
std::unique_ptr<ServiceServer> RunScriptAgainstServer(const testing::TempDir& dir, int threads,
                                                      const std::string& script,
                                                      const std::string& args = "") {
  ServerConfig c;
  c.listen = "127.0.0.1:0";
  c.db = dir.File("py.db");
  c.threads = threads;
  absl::StatusOr<std::unique_ptr<ServiceServer>> server = ServiceServer::Start(c);
  EXPECT_TRUE(server.ok()) << server.status();
  if (!server.ok()) return nullptr;
  const std::string cmd = absl::StrCat(ALICEBENCH_PYTHON, " ", kSource, "/tests/e2e/", script,
                                       " --address ", (*server)->address(), " --proto-dir ",
                                       kSource, "/proto --work ", dir.path().string(), " ", args);
  const int rc = std::system(cmd.c_str());
  EXPECT_TRUE(WIFEXITED(rc)) << cmd;
  EXPECT_EQ(WEXITSTATUS(rc), 0) << cmd;
  return *std::move(server);
}

TEST(PythonClientTest, SubmitsReadsCurvesAndSeesHealthServing) {
  testing::TempDir dir;
  const std::unique_ptr<ServiceServer> server = RunScriptAgainstServer(dir, 2, "python_client.py");
  ASSERT_NE(server, nullptr);

  // What the Python client created is visible to this one.
  auto client = ServiceClient::Connect(server->address(), absl::Seconds(10));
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
  EXPECT_NE(RunScriptAgainstServer(dir, 1, "python_errors.py",
                                   absl::StrCat(kSource, "/tests/data/bad_specs ", kSource,
                                                "/tests/data/hostile_specs")),
            nullptr);
}

}  // namespace
}  // namespace alicebench
