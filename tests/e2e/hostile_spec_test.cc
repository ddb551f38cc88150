// Hostile clients, part 1: what a request's spec can make the server do (issue 9, items 1, 2,
// 3 and 8). Over real loopback gRPC with a real SQLite file:
// - file references in every spelling are refused by the parser's option, and the server opens
//   no file a request names (inotify watches the files named: no open, no read);
// - grids, schedules and checkpoint lists that would cost without bound are refused before
//   they are paid (RESOURCE_EXHAUSTED naming the limit), and the per-step Riccati work of a
//   drifting A_t is done by the job, not by CreateJob;
// - errors quote a short escaped excerpt of the input: valid UTF-8, decodable details, and a
//   reply that fits the 8 KiB metadata limit of a default client;
// - the field of a time-varying system's error is the schedule's field.
// After each refusal the server still serves, and no job was stored.
#include <google/protobuf/stubs/common.h>
#include <sys/inotify.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "alicebench/v1/rpc_status.pb.h"
#include "alicebench/v1/service.grpc.pb.h"
#include "client/service_client.h"
#include "gmock/gmock.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "server/job_api.h"
#include "server/server.h"
#include "tests/e2e/e2e_util.h"

namespace alicebench {
namespace {

using ::testing::HasSubstr;
using testing::HealthStatus;
using testing::ReadFile;
using testing::SmallSpec;
using ::testing::StartsWith;
using testing::TempDir;

constexpr char kErrorInfoUrl[] = "type.googleapis.com/google.rpc.ErrorInfo";
constexpr char kBadRequestUrl[] = "type.googleapis.com/google.rpc.BadRequest";
// gRPC's default limit on the metadata a client accepts (GRPC_ARG_MAX_METADATA_SIZE): an error
// must fit in it with its message and details, or a default client sees RESOURCE_EXHAUSTED
// instead of the error.
constexpr size_t kDefaultMetadataLimit = 8 << 10;
// What one error message may take: a field path, a sentence and a quote or two of at most
// kMaxQuotedChars escaped characters (server/errors.cc caps every text at 512 bytes).
constexpr size_t kMaxMessageBytes = 600;
// A refusal is O(size of the request): this deadline is generous for any of them on a loaded
// machine, and far below what the unbounded cases took (minutes, or for ever for a FIFO).
constexpr auto kRefusalDeadline = std::chrono::seconds(20);

bool ValidUtf8(const std::string& s) {
  return google::protobuf::internal::IsStructurallyValidUTF8(s.data(), static_cast<int>(s.size()));
}

// What a default client received for one refused call.
struct Refusal {
  grpc::StatusCode code = grpc::StatusCode::OK;
  std::string message;
  std::string field;  // BadRequest.field_violations[0].field
  std::string reason;
};

class HostileSpecTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.db = dir_.File("hostile.db");
    c.threads = 1;
    absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = std::move(*s);
    // A channel with gRPC's defaults, as any client has: no raised metadata or message limits.
    stub_ = v1::Jobs::NewStub(
        grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials()));
  }

  // Sends `req` and checks what every refusal must be: the code, a decodable google.rpc.Status
  // in the details (ErrorInfo always, BadRequest for INVALID_ARGUMENT), valid UTF-8 in every
  // text, a short message, and the whole of it within the default metadata limit.
  Refusal Send(const v1::CreateJobRequest& req, const std::string& what) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + kRefusalDeadline);
    v1::Job job;
    const grpc::Status s = stub_->CreateJob(&ctx, req, &job);
    Refusal r;
    r.code = s.error_code();
    r.message = s.error_message();
    EXPECT_NE(r.code, grpc::StatusCode::OK) << what;
    EXPECT_NE(r.code, grpc::StatusCode::DEADLINE_EXCEEDED) << what << ": the refusal hung";
    EXPECT_LE(r.message.size(), kMaxMessageBytes) << what << ": " << r.message;
    EXPECT_TRUE(ValidUtf8(r.message)) << what;
    EXPECT_LT(r.message.size() + s.error_details().size(), kDefaultMetadataLimit / 2) << what;
    v1::RpcStatus st;
    EXPECT_TRUE(st.ParseFromString(s.error_details())) << what;
    EXPECT_EQ(st.code(), static_cast<int>(r.code)) << what;
    EXPECT_TRUE(ValidUtf8(st.message())) << what;
    for (const auto& any : st.details()) {
      if (any.type_url() == kErrorInfoUrl) {
        v1::ErrorInfo info;
        EXPECT_TRUE(info.ParseFromString(any.value())) << what;
        r.reason = info.reason();
        for (const auto& [k, v] : info.metadata()) EXPECT_TRUE(ValidUtf8(k) && ValidUtf8(v));
      } else if (any.type_url() == kBadRequestUrl) {
        v1::BadRequest bad;
        EXPECT_TRUE(bad.ParseFromString(any.value())) << what;
        if (bad.field_violations_size() > 0) r.field = bad.field_violations(0).field();
        for (const auto& v : bad.field_violations()) {
          EXPECT_TRUE(ValidUtf8(v.field())) << what;
          EXPECT_TRUE(ValidUtf8(v.description())) << what;
          EXPECT_LE(v.description().size(), kMaxMessageBytes) << what;
        }
      }
    }
    EXPECT_FALSE(r.reason.empty()) << what << ": no ErrorInfo";
    return r;
  }

  void ExpectStillServing(const std::string& after) {
    EXPECT_EQ(HealthStatus(server_->address()), 1) << "after " << after;
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + kRefusalDeadline);
    v1::CreateJobRequest ok;
    *ok.mutable_spec() = SmallSpec(2, 10);
    ok.set_validate_only(true);
    v1::Job job;
    EXPECT_TRUE(stub_->CreateJob(&ctx, ok, &job).ok()) << "after " << after;
  }

  int StoredJobs() {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + kRefusalDeadline);
    v1::ListJobsResponse resp;
    EXPECT_TRUE(stub_->ListJobs(&ctx, v1::ListJobsRequest(), &resp).ok());
    return resp.jobs_size();
  }

  static v1::CreateJobRequest Text(const std::string& text, bool json) {
    v1::CreateJobRequest req;
    req.mutable_spec_text()->set_text(text);
    req.mutable_spec_text()->set_format(json ? v1::SpecText::JSON : v1::SpecText::TOML);
    return req;
  }

  TempDir dir_;
  std::unique_ptr<ServiceServer> server_;
  std::unique_ptr<v1::Jobs::Stub> stub_;
};

TEST_F(HostileSpecTest, CorpusIsRefusedWithTheFieldAndABoundedDecodableError) {
  const std::string dir = std::string(ALICEBENCH_SOURCE_DIR) + "/tests/data/hostile_specs";
  const std::vector<testing::ManifestEntry> entries = testing::ReadManifest(dir);
  ASSERT_GE(entries.size(), 20u);
  for (const testing::ManifestEntry& e : entries) {
    const std::string text = ReadFile(dir + "/" + e.file);
    ASSERT_FALSE(text.empty()) << e.file;
    const Refusal r = Send(Text(text, absl::EndsWith(e.file, ".json")), e.file);
    // absl and gRPC share the canonical code numbering.
    EXPECT_EQ(static_cast<int>(r.code), static_cast<int>(e.code)) << e.file << ": " << r.message;
    EXPECT_THAT(r.field, StartsWith(e.field)) << e.file << ": " << r.message;
    // Nothing of the files named leaked (the first line of /etc/passwd is root's).
    EXPECT_THAT(r.message, ::testing::Not(HasSubstr("root:"))) << e.file;
    ExpectStillServing(e.file);
  }
  EXPECT_EQ(StoredJobs(), 0);
}

// inotify reports every open and read of a watched file, by any process: the files a request
// names must see neither. A valid CSV (which a resolving parser would load), a FIFO (which
// blocked a handler thread for ever) and a directory.
TEST_F(HostileSpecTest, NoFileARequestNamesIsOpened) {
  const std::string csv = dir_.File("w.csv");
  std::ofstream(csv) << "w1,w2,w3\n0.1,0.2,0.3\n";
  const std::string fifo = dir_.File("w.fifo");
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0) << std::strerror(errno);
  const int in = ::inotify_init1(IN_NONBLOCK | IN_CLOEXEC);
  ASSERT_GE(in, 0) << std::strerror(errno);
  for (const std::string& f : {csv, fifo}) {
    ASSERT_GE(::inotify_add_watch(in, f.c_str(), IN_OPEN | IN_ACCESS), 0) << std::strerror(errno);
  }
  const std::string toml_head = absl::StrCat(
      "horizon = 1\ntrials = 1\n[system]\nA = [[0.5, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, 0.0, 0.5]]\n"
      "B = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]\n[[algorithms]]\nlabel = \"o\"\n"
      "optimal = {}\n[disturbance]\nkind = \"EXPLICIT\"\nsigma = [1.0, 1.0, 1.0]\n");
  int sent = 0;
  for (const std::string& path : {csv, fifo, dir_.path().string()}) {
    for (const std::string& key : {std::string("csv_path"), std::string("csvPath"),
                                   std::string("\"csv\\u005fpath\""), std::string("'csv_path'")}) {
      const Refusal r =
          Send(Text(absl::StrCat(toml_head, key, " = \"", path, "\"\n"), false), key + " " + path);
      EXPECT_EQ(r.code, grpc::StatusCode::INVALID_ARGUMENT) << r.message;
      EXPECT_EQ(r.field, "spec_text.disturbance.csv_path") << r.message;
      ++sent;
    }
    for (const std::string& key : {std::string("csv_path"), std::string("csvPath"),
                                   std::string("csv\\u005Fpath"), std::string("csv\\u0050ath")}) {
      const Refusal r = Send(Text(absl::StrCat("{\"horizon\": 1, \"disturbance\": {\"kind\": "
                                               "\"EXPLICIT\", \"",
                                               key, "\": \"", path, "\"}}"),
                                  true),
                             key + " " + path);
      EXPECT_EQ(r.code, grpc::StatusCode::INVALID_ARGUMENT) << r.message;
      EXPECT_EQ(r.field, "spec_text.disturbance.csv_path") << r.message;
      ++sent;
    }
  }
  // The same through `spec`: a message that names a file is refused at validation.
  v1::CreateJobRequest req;
  *req.mutable_spec() = SmallSpec(1, 5);
  req.mutable_spec()->mutable_disturbance()->set_kind(v1::Disturbance::EXPLICIT);
  req.mutable_spec()->mutable_disturbance()->set_csv_path(csv);
  const Refusal r = Send(req, "spec with csv_path");
  EXPECT_EQ(r.code, grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(r.field, "spec.disturbance.csv_path") << r.message;
  EXPECT_EQ(sent, 24);

  // Control: the watch works. Reading the CSV here is seen.
  std::string events;
  char buf[4096];
  ssize_t got = ::read(in, buf, sizeof buf);
  EXPECT_EQ(got, -1) << "the server opened or read a file a request named";
  EXPECT_EQ(errno, EAGAIN);
  (void)ReadFile(csv);
  got = ::read(in, buf, sizeof buf);
  EXPECT_GT(got, 0) << "inotify did not see the control read: the check above proves nothing";
  ::close(in);
  ExpectStillServing("file references");
  EXPECT_EQ(StoredJobs(), 0);
}

// A DRIFT system of n = 64 over 10^6 steps: one DARE per step (hours, tens of GB) was paid
// inside CreateJob, even with validate_only. Refused before anything is solved.
TEST_F(HostileSpecTest, PerStepWorkBeyondTheBoundIsRefusedUpFront) {
  const int n = 64;
  std::string A = "[", D = "[", sigma = "[";
  for (int i = 0; i < n; ++i) {
    absl::StrAppend(&A, i ? ", [" : "[");
    absl::StrAppend(&D, i ? ", [" : "[");
    for (int j = 0; j < n; ++j) {
      absl::StrAppend(&A, j ? ", " : "", i == j ? "0.5" : "0.0");
      absl::StrAppend(&D, j ? ", " : "", i == j && i == 0 ? "1e-9" : "0.0");
    }
    absl::StrAppend(&A, "]");
    absl::StrAppend(&D, "]");
    absl::StrAppend(&sigma, i ? ", 1.0" : "1.0");
  }
  absl::StrAppend(&A, "]");
  absl::StrAppend(&D, "]");
  absl::StrAppend(&sigma, "]");
  for (const bool validate_only : {true, false}) {
    v1::CreateJobRequest req =
        Text(absl::StrCat("horizon = 1000000\ntrials = 1\n[system]\nA = ", A, "\nB = ", A,
                          "\n[system.schedule]\nkind = \"DRIFT\"\nD = ", D,
                          "\n[disturbance]\nsigma = ", sigma,
                          "\n[cost]\neta = 1.0\nbeta = 1.0\n[checkpoints]\ndense_until = "
                          "10\n[[algorithms]]\nlabel = \"o\"\n"
                          "optimal = {}\n"),
             false);
    req.set_validate_only(validate_only);
    const Refusal r = Send(req, "drift n = 64");
    EXPECT_EQ(r.code, grpc::StatusCode::RESOURCE_EXHAUSTED) << r.message;
    EXPECT_EQ(r.field, "spec_text.system.schedule") << r.message;
    EXPECT_THAT(r.message, HasSubstr("kMaxDriftWork")) << r.message;
    EXPECT_EQ(r.reason, "LIMIT_EXCEEDED");
  }
  ExpectStillServing("drift");
  EXPECT_EQ(StoredJobs(), 0);
}

// The per-step Riccati solutions of a drift belong to the job. A_t = A + t D whose middle steps
// have an unstable mode B cannot reach (the 2x2 block [[0, 2.4 (1 - s)], [2.4 s, 0]] has
// spectral radius 2.4 sqrt(s (1 - s)), s = t / 10: 0 at both ends, >= 1 for t = 3..7): the
// first and last steps, which CreateJob solves, are fine, so the job is accepted; its first
// task finds step 3 and the job FAILS naming the field and the step.
TEST_F(HostileSpecTest, DriftIsSolvedByTheJobAndItsFailureNamesFieldAndStep) {
  const std::string text =
      "horizon = 11\ntrials = 2\n[system]\n"
      "A = [[0.0, 2.4, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]]\n"
      "B = [[0.0], [0.0], [1.0]]\n[system.schedule]\nkind = \"DRIFT\"\n"
      "D = [[0.0, -0.24, 0.0], [0.24, 0.0, 0.0], [0.0, 0.0, 0.0]]\n"
      "[disturbance]\nsigma = [1.0, 1.0, 1.0]\n[cost]\neta = 1.0\nbeta = 1.0\n"
      "[[algorithms]]\nlabel = \"o\"\noptimal = {}\n";
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + kRefusalDeadline);
  v1::Job job;
  const grpc::Status s = stub_->CreateJob(&ctx, Text(text, false), &job);
  ASSERT_TRUE(s.ok()) << s.error_message();
  std::unique_ptr<ServiceClient> client =
      ServiceClient::Connect(server_->address(), absl::Seconds(30));
  v1::Job done;
  for (int i = 0; i < 20; ++i) {
    absl::StatusOr<v1::Job> w = client->WaitJob(job.name(), absl::Seconds(5));
    ASSERT_TRUE(w.ok()) << w.status();
    done = *w;
    if (done.state() == v1::Job::FAILED || done.state() == v1::Job::SUCCEEDED) break;
  }
  ASSERT_EQ(done.state(), v1::Job::FAILED);
  EXPECT_THAT(done.error().message(),
              StartsWith("spec.system.schedule.D: A_t at t = 3: no LQR comparator: "))
      << done.error().message();
}

// Item 8: a switch whose new A is not stabilisable names the schedule's field.
TEST_F(HostileSpecTest, ScheduleErrorsNameTheScheduleField) {
  v1::CreateJobRequest req;
  *req.mutable_spec() = SmallSpec(2, 20);
  v1::System* sys = req.mutable_spec()->mutable_system();
  v1::Schedule* sc = sys->mutable_schedule();
  sc->set_kind(v1::Schedule::SWITCH);
  sc->set_switch_time(10);
  // B = e1 e1' reaches only the first coordinate; A_switch has 1.5 on the third.
  v1::Matrix* B = sys->mutable_b();
  for (int i = 0; i < 9; ++i) B->set_data(i, i == 0 ? 1.0 : 0.0);
  v1::Matrix* As = sc->mutable_a_switch();
  *As = sys->a();
  for (int i = 0; i < 9; ++i) As->set_data(i, i % 4 == 0 ? 0.5 : 0.0);
  As->set_data(8, 1.5);
  for (int i = 0; i < 9; ++i) sys->mutable_a()->set_data(i, i % 4 == 0 ? 0.5 : 0.0);
  req.mutable_spec()->mutable_algorithms()->DeleteSubrange(0, 1);  // optimal only: Alice needs B
  const Refusal r = Send(req, "switch");
  EXPECT_EQ(r.code, grpc::StatusCode::INVALID_ARGUMENT) << r.message;
  EXPECT_EQ(r.field, "spec.system.schedule.A_switch") << r.message;
  EXPECT_THAT(r.message, StartsWith("spec.system.schedule.A_switch: A_t at t = 10: no LQR"));
}

// A deadline that has passed when validation ends stores nothing.
TEST_F(HostileSpecTest, AnAbandonedCreateJobStoresNothing) {
  v1::CreateJobRequest req;
  *req.mutable_spec() = SmallSpec(2, 10);
  absl::StatusOr<v1::Job> r = job_api::CreateJob(*server_->jobs(), req, [] { return true; });
  EXPECT_EQ(r.status().code(), absl::StatusCode::kCancelled) << r.status();
  EXPECT_EQ(StoredJobs(), 0);
  EXPECT_TRUE(job_api::CreateJob(*server_->jobs(), req, [] { return false; }).ok());
  EXPECT_EQ(StoredJobs(), 1);
}

}  // namespace
}  // namespace alicebench
