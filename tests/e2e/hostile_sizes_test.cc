// Hostile and careless clients over real loopback gRPC (issue 9): oversized requests and
// strings, listings that must stay readable by a client with gRPC's default 4 MB receive limit,
// DeleteJob, ResumeJob after a full database, backups confined to the backup directory, the
// labels.KEY:* filter, an empty database file, and the one listening socket.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "absl/strings/str_split.h"
#include "client/service_client.h"
#include "google/protobuf/util/json_util.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/e2e/e2e_util.h"
#include "worker/common/loopback.h"

namespace alicebench {
namespace {

namespace fs = std::filesystem;
using testing::HealthStatus;
using testing::ReadFile;
using testing::SmallSpec;
using testing::SmallSpecToml;
using testing::TempDir;

bool Terminal(v1::Job::State s) {
  return s == v1::Job::SUCCEEDED || s == v1::Job::FAILED || s == v1::Job::CANCELLED;
}

class HostileTest : public ::testing::Test {
 protected:
  void Start(ServerConfig c = {}) {
    c.listen = "127.0.0.1:0";
    c.db = dir_.File("hostile.db");
    if (c.threads == 0) c.threads = 1;
    absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = std::move(*s);
    client_ = ServiceClient::Connect(server_->address(), absl::Seconds(60));
  }
  void TearDown() override {
    client_.reset();
    if (server_) server_->Shutdown(absl::Seconds(2));
    server_.reset();
  }

  void ExpectStillServing(const std::string& after) {
    EXPECT_EQ(HealthStatus(server_->address()), 1) << "after " << after;
    v1::CreateJobRequest ok;
    *ok.mutable_spec() = SmallSpec(2, 10);
    ok.set_validate_only(true);
    EXPECT_TRUE(client_->CreateJob(ok).ok()) << "after " << after;
  }

  // `code`, and the field when one is given; the server still serves afterwards.
  void Expect(const absl::Status& s, absl::StatusCode code, const std::string& field,
              const std::string& what) {
    EXPECT_EQ(s.code(), code) << what << ": " << s;
    if (!field.empty()) {
      EXPECT_EQ(ErrorField(s), field) << what << ": " << s;
    }
    ExpectStillServing(what);
  }

  v1::Job WaitDone(const std::string& name) {
    for (int i = 0; i < 40; ++i) {
      absl::StatusOr<v1::Job> j = client_->WaitJob(name, absl::Seconds(30));
      EXPECT_TRUE(j.ok()) << j.status();
      if (!j.ok() || Terminal(j->state())) return j.ok() ? *j : v1::Job();
    }
    ADD_FAILURE() << name << " did not finish";
    return v1::Job();
  }

  v1::Job Create(const v1::ExperimentSpec& spec, std::map<std::string, std::string> labels = {}) {
    v1::CreateJobRequest req;
    *req.mutable_spec() = spec;
    for (auto& [k, v] : labels) (*req.mutable_labels())[k] = v;
    absl::StatusOr<v1::Job> j = client_->CreateJob(req);
    EXPECT_TRUE(j.ok()) << j.status();
    return j.ok() ? *j : v1::Job();
  }

  // A client with gRPC's defaults (4 MB receive limit), as any third-party client has.
  std::unique_ptr<v1::Jobs::Stub> DefaultStub() {
    return v1::Jobs::NewStub(
        grpc::CreateChannel(server_->address(), grpc::InsecureChannelCredentials()));
  }

  TempDir dir_;
  std::unique_ptr<ServiceServer> server_;
  std::unique_ptr<ServiceClient> client_;
};

v1::CreateJobRequest SpecText(const std::string& text, v1::SpecText::Format format) {
  v1::CreateJobRequest req;
  req.mutable_spec_text()->set_text(text);
  req.mutable_spec_text()->set_format(format);
  req.set_validate_only(true);
  return req;
}

// A valid TOML spec padded with a comment to exactly `bytes` bytes.
std::string PaddedToml(size_t bytes) {
  std::string text = SmallSpecToml(2, 10);
  const std::string comment = "# padding ";
  if (text.size() + comment.size() + 1 < bytes) {
    text += comment + std::string(bytes - text.size() - comment.size() - 1, 'x') + "\n";
  }
  return text;
}

// ---- Sizes

TEST_F(HostileTest, SpecTextAndRequestsBeyondTheirLimitsAreRefused) {
  ServerConfig c;
  Start(c);
  // At the limit: parsed and valid.
  absl::StatusOr<v1::Job> at = client_->CreateJob(SpecText(PaddedToml(c.max_spec_text_bytes),
                                                           v1::SpecText::TOML));
  ASSERT_TRUE(at.ok()) << at.status();
  // One byte more, a little more, and past the request cap: refused before any parsing, the
  // first ones naming the field, in both formats.
  for (size_t bytes : {static_cast<size_t>(c.max_spec_text_bytes) + 1,
                       static_cast<size_t>(c.max_spec_text_bytes) * 2}) {
    absl::Status s = client_->CreateJob(SpecText(PaddedToml(bytes), v1::SpecText::TOML)).status();
    EXPECT_EQ(ErrorReason(s), "LIMIT_EXCEEDED") << s;
    EXPECT_TRUE(absl::StrContains(s.message(), "limits.max_spec_text_bytes")) << s;
    Expect(s, absl::StatusCode::kResourceExhausted, "spec_text.text",
           absl::StrCat(bytes, " bytes of TOML"));
    std::string json(bytes, ' ');
    json.front() = '{';
    json.back() = '}';
    Expect(client_->CreateJob(SpecText(json, v1::SpecText::JSON)).status(),
           absl::StatusCode::kResourceExhausted, "spec_text.text",
           absl::StrCat(bytes, " bytes of JSON"));
  }
  // Larger than the whole request may be (gRPC refuses it before the handler runs): spec_text
  // or a parsed spec alike.
  const size_t huge = static_cast<size_t>(c.max_request_bytes) + 1024;
  Expect(client_->CreateJob(SpecText(PaddedToml(huge), v1::SpecText::TOML)).status(),
         absl::StatusCode::kResourceExhausted, "", "a request past max_request_bytes");
  v1::CreateJobRequest big;
  *big.mutable_spec() = SmallSpec(2, 10);
  big.mutable_spec()->set_description(std::string(huge, 'd'));
  Expect(client_->CreateJob(big).status(), absl::StatusCode::kResourceExhausted, "",
         "a spec past max_request_bytes");
}

TEST_F(HostileTest, MaxRequestBytesIsConfigurable) {
  ServerConfig c;
  c.max_request_bytes = 16 << 20;  // e.g. for a spec with an explicit disturbance sequence
  Start(c);
  // 6 MB of explicit disturbance (250 000 steps x 3 coordinates): refused at the default,
  // accepted here (validate_only: nothing runs).
  v1::ExperimentSpec spec = SmallSpec(1, 250'000);
  auto* d = spec.mutable_disturbance();
  d->set_kind(v1::Disturbance::EXPLICIT);
  auto* seq = d->mutable_sequence();
  seq->set_rows(250'000);
  seq->set_cols(3);
  for (int i = 0; i < 750'000; ++i) seq->add_data(0.001 * (i % 7));
  v1::CreateJobRequest req;
  *req.mutable_spec() = spec;
  req.set_validate_only(true);
  ASSERT_GT(req.ByteSizeLong(), size_t{4} << 20);
  absl::StatusOr<v1::Job> j = client_->CreateJob(req);
  EXPECT_TRUE(j.ok()) << j.status();
}

TEST_F(HostileTest, LongNamesDescriptionsAndLabelsAreRefusedNamingTheField) {
  Start();
  struct Case {
    std::string what;
    v1::CreateJobRequest req;
    std::string field;
  };
  std::vector<Case> cases;
  auto with_spec = [](auto edit) {
    v1::CreateJobRequest r;
    *r.mutable_spec() = SmallSpec(2, 10);
    r.set_validate_only(true);
    edit(&r);
    return r;
  };
  cases.push_back({"257-byte name", with_spec([](auto* r) {
                     r->mutable_spec()->set_name(std::string(257, 'n'));
                   }),
                   "spec.name"});
  cases.push_back({"3 MB name", with_spec([](auto* r) {
                     r->mutable_spec()->set_name(std::string(3 << 20, 'n'));
                   }),
                   "spec.name"});
  cases.push_back({"4097-byte description", with_spec([](auto* r) {
                     r->mutable_spec()->set_description(std::string(4097, 'd'));
                   }),
                   "spec.description"});
  cases.push_back({"129-byte label value", with_spec([](auto* r) {
                     (*r->mutable_labels())["suite"] = std::string(129, 'v');
                   }),
                   "labels[\"suite\"]"});
  cases.push_back({"1 MB label value", with_spec([](auto* r) {
                     (*r->mutable_labels())["suite"] = std::string(1 << 20, 'v');
                   }),
                   "labels[\"suite\"]"});
  cases.push_back({"33 labels", with_spec([](auto* r) {
                     for (int i = 0; i < 33; ++i) (*r->mutable_labels())[absl::StrCat("k", i)] = "v";
                   }),
                   "labels"});
  // The same strings in a spec text, TOML and JSON: found after parsing, named as spec_text.
  std::string toml = SmallSpecToml(2, 10);
  const std::string long_name = std::string(300, 'n');
  const std::string toml_name =
      absl::StrReplaceAll(toml, {{"name = \"e2e\"", absl::StrCat("name = \"", long_name, "\"")}});
  cases.push_back({"long name in TOML", SpecText(toml_name, v1::SpecText::TOML), "spec_text.name"});
  const std::string toml_desc = absl::StrCat("description = \"", std::string(5000, 'd'), "\"\n", toml);
  cases.push_back(
      {"long description in TOML", SpecText(toml_desc, v1::SpecText::TOML), "spec_text.description"});
  std::string json;
  v1::ExperimentSpec named = SmallSpec(2, 10);
  named.set_name(long_name);
  ASSERT_TRUE(google::protobuf::util::MessageToJsonString(named, &json).ok());
  cases.push_back({"long name in JSON", SpecText(json, v1::SpecText::JSON), "spec_text.name"});

  for (const Case& c : cases) {
    absl::Status s = client_->CreateJob(c.req).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << c.what << ": " << s;
    EXPECT_EQ(ErrorField(s), c.field) << c.what << ": " << s;
    EXPECT_LT(s.message().size(), 1000u) << c.what << ": the message does not echo the input";
    ExpectStillServing(c.what);
  }
  // At the limits: accepted.
  v1::CreateJobRequest ok = with_spec([](auto* r) {
    r->mutable_spec()->set_name(std::string(256, 'n'));
    r->mutable_spec()->set_description(std::string(4096, 'd'));
    (*r->mutable_labels())["suite"] = std::string(122, 'v');  // "suite=" + 122 = 128
  });
  EXPECT_TRUE(client_->CreateJob(ok).ok()) << client_->CreateJob(ok).status();
}

// Jobs stored before the caps (an older server) with names of 400 kB: 12 of them are 4.8 MB,
// more than a default client can receive in one reply. Every page stays under the budget, the
// listing is complete, and the jobs can be deleted.
TEST_F(HostileTest, ListJobsPagesFitADefaultClientAndOldHugeJobsCanBeDeleted) {
  Start();
  v1::Job small = WaitDone(Create(SmallSpec(2, 10), {{"suite", "small"}}).name());
  ASSERT_EQ(small.state(), v1::Job::SUCCEEDED);
  const v1::ExperimentSpec spec = SmallSpec(2, 10);
  std::set<std::string> huge;
  for (int i = 0; i < 12; ++i) {
    JobRecord rec;
    rec.name = std::string(400'000, static_cast<char>('a' + i));
    rec.labels = {"suite=huge"};
    rec.spec_bytes = spec.SerializeAsString();
    rec.code_version = "older";
    rec.state = JobState::kSucceeded;
    rec.trials_total = 4;
    absl::StatusOr<JobRecord> stored = server_->store()->CreateJob(rec);
    ASSERT_TRUE(stored.ok()) << stored.status();
    huge.insert(JobName(stored->id));
  }
  auto stub = DefaultStub();
  for (v1::JobView view : {v1::BASIC, v1::FULL}) {
    v1::ListJobsRequest req;
    req.set_page_size(1000);
    req.set_view(view);
    std::set<std::string> seen;
    int pages = 0;
    for (; pages < 100; ++pages) {
      grpc::ClientContext ctx;
      ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
      v1::ListJobsResponse resp;
      grpc::Status s = stub->ListJobs(&ctx, req, &resp);
      ASSERT_TRUE(s.ok()) << s.error_message();
      ASSERT_GE(resp.jobs_size(), 1);
      // The budget, or one job alone.
      EXPECT_TRUE(resp.ByteSizeLong() <= (size_t{1} << 20) + 64 || resp.jobs_size() == 1)
          << resp.ByteSizeLong() << " bytes in " << resp.jobs_size() << " jobs";
      for (const v1::Job& j : resp.jobs()) EXPECT_TRUE(seen.insert(j.name()).second) << j.name();
      if (resp.next_page_token().empty()) break;
      req.set_page_token(resp.next_page_token());
    }
    EXPECT_EQ(seen.size(), 13u) << "every job exactly once";
    EXPECT_GE(pages, 4) << "4.8 MB cannot come in fewer pages of 1 MiB";
  }
  // Deleted, one by one, with the CLI's RPC; then the listing is small again.
  for (const std::string& name : huge) {
    absl::Status s = client_->DeleteJob(name);
    EXPECT_TRUE(s.ok()) << name << ": " << s;
  }
  absl::StatusOr<v1::ListJobsResponse> rest = client_->ListJobs(v1::ListJobsRequest());
  ASSERT_TRUE(rest.ok()) << rest.status();
  ASSERT_EQ(rest->jobs_size(), 1);
  EXPECT_EQ(rest->jobs(0).name(), small.name());
}

// ---- DeleteJob

TEST_F(HostileTest, DeleteJobRemovesAFinishedJobAndRefusesAnUnfinishedOne) {
  Start();
  v1::Job done = WaitDone(Create(SmallSpec(4, 20), {{"suite", "a"}}).name());
  ASSERT_EQ(done.state(), v1::Job::SUCCEEDED);
  v1::Job keep = WaitDone(Create(SmallSpec(4, 20, 8), {{"suite", "a"}}).name());
  // A job that runs for a while: FAILED_PRECONDITION while queued or running, and while a
  // cancel is still stopping it; deletable once it has ended.
  v1::Job running = Create(SmallSpec(2000, 2000, 9));
  Expect(client_->DeleteJob(running.name()), absl::StatusCode::kFailedPrecondition, "",
         "deleting a running job");
  ASSERT_TRUE(client_->CancelJob(running.name()).ok());
  v1::Job cancelled = WaitDone(running.name());
  ASSERT_EQ(cancelled.state(), v1::Job::CANCELLED);
  EXPECT_TRUE(client_->DeleteJob(running.name()).ok());

  ASSERT_TRUE(client_->DeleteJob(done.name()).ok());
  Expect(client_->GetJob(done.name()).status(), absl::StatusCode::kNotFound, "", "get deleted");
  v1::GetCurvesRequest curves;
  curves.set_job(done.name());
  Expect(client_->GetCurves(curves).status(), absl::StatusCode::kNotFound, "",
         "curves of a deleted job");
  v1::ListTrialsRequest trials;
  trials.set_job(done.name());
  Expect(client_->ListTrials(trials).status(), absl::StatusCode::kNotFound, "",
         "trials of a deleted job");
  Expect(client_->DeleteJob(done.name()), absl::StatusCode::kNotFound, "", "deleted twice");
  Expect(client_->DeleteJob("jobs/job-0000000000000000"), absl::StatusCode::kNotFound, "",
         "never existed");
  Expect(client_->DeleteJob("jobs/../x"), absl::StatusCode::kInvalidArgument, "name",
         "not a job name");
  // The other job with the same label is untouched, results and all.
  v1::ListJobsRequest by_label;
  by_label.set_filter("labels.suite = a");
  absl::StatusOr<v1::ListJobsResponse> left = client_->ListJobs(by_label);
  ASSERT_TRUE(left.ok()) << left.status();
  ASSERT_EQ(left->jobs_size(), 1);
  EXPECT_EQ(left->jobs(0).name(), keep.name());
  curves.set_job(keep.name());
  absl::StatusOr<v1::GetCurvesResponse> kept = client_->GetCurves(curves);
  ASSERT_TRUE(kept.ok()) << kept.status();
  EXPECT_EQ(kept->curves(0).trials(), 4);
}

// ---- A full database: the job fails, keeps its trials, and resumes once there is space.

TEST_F(HostileTest, AJobThatFailedOnAFullDatabaseResumesToTheSameTrials) {
  ServerConfig c;
  c.threads = 2;
  Start(c);
  // The reference: the same spec, run without trouble.
  const v1::ExperimentSpec spec = SmallSpec(48, 200, 11);
  v1::Job ref = WaitDone(Create(spec).name());
  ASSERT_EQ(ref.state(), v1::Job::SUCCEEDED);
  // Room for the job row and a few results, not for 96 trials.
  ASSERT_TRUE(server_->store()->SetMaxPageCountForTesting(3).ok());
  v1::Job job = Create(spec);
  ASSERT_FALSE(job.name().empty());
  // It fails (or, if even its end could not be stored, stops being run).
  v1::Job failed;
  for (int i = 0; i < 600; ++i) {
    absl::StatusOr<v1::Job> j = client_->GetJob(job.name());
    ASSERT_TRUE(j.ok()) << j.status();
    failed = *j;
    if (failed.state() == v1::Job::FAILED || server_->jobs()->ActiveJobsForTesting() == 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  // FAILED, saying why and that it resumes; or, when the full file refused even that state, left
  // RUNNING in the store with no task running it (what a restart resumes, and ResumeJob takes).
  if (failed.state() == v1::Job::FAILED) {
    EXPECT_TRUE(absl::StrContains(failed.error().message(), "full")) << failed.error().message();
    EXPECT_TRUE(absl::StrContains(failed.error().message(), "jobs resume"))
        << failed.error().message();
  } else {
    EXPECT_EQ(failed.state(), v1::Job::RUNNING) << failed.DebugString();
    EXPECT_EQ(server_->jobs()->ActiveJobsForTesting(), 0);
  }
  EXPECT_LT(failed.progress().trials_done(), failed.progress().trials_total());
  // Space again: the job resumes and ends with exactly the reference's trials.
  ASSERT_TRUE(server_->store()->SetMaxPageCountForTesting(-1).ok());
  absl::StatusOr<v1::Job> resumed = client_->ResumeJob(job.name());
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  // QUEUED, or RUNNING when a task has started already.
  EXPECT_TRUE(resumed->state() == v1::Job::QUEUED || resumed->state() == v1::Job::RUNNING)
      << resumed->DebugString();
  v1::Job end = WaitDone(job.name());
  ASSERT_EQ(end.state(), v1::Job::SUCCEEDED) << end.DebugString();
  EXPECT_EQ(end.progress().trials_done(), 96);
  auto digests = [&](const std::string& name) {
    std::map<std::pair<std::string, int64_t>, std::string> out;
    v1::ListTrialsRequest req;
    req.set_job(name);
    req.set_page_size(1000);
    absl::StatusOr<v1::ListTrialsResponse> r = client_->ListTrials(req);
    EXPECT_TRUE(r.ok()) << r.status();
    if (r.ok()) {
      for (const auto& t : r->trials()) out[{t.algorithm(), t.trial()}] = t.digest();
    }
    return out;
  };
  const auto want = digests(ref.name());
  EXPECT_EQ(want.size(), 96u);
  EXPECT_EQ(digests(job.name()), want);
  // Nothing else resumes.
  Expect(client_->ResumeJob(job.name()).status(), absl::StatusCode::kFailedPrecondition, "",
         "resuming a succeeded job");
  Expect(client_->ResumeJob("jobs/job-0000000000000000").status(), absl::StatusCode::kNotFound,
         "", "resuming an unknown job");
}

// ---- Backups

TEST_F(HostileTest, BackupsGoOnlyIntoTheBackupDirectory) {
  Start();
  WaitDone(Create(SmallSpec(2, 10)).name());
  const std::string outside = dir_.File("outside.db");
  for (const std::string& bad :
       {outside, std::string("../outside.db"), std::string(".."), std::string("."),
        std::string("a/b.db"), std::string(".hidden"), std::string(""), std::string(129, 'b'),
        std::string("a b.db"), std::string("x\n"), std::string("/etc/passwd"),
        std::string("backups/../../x")}) {
    Expect(client_->Backup(bad).status(), absl::StatusCode::kInvalidArgument, "destination",
           absl::StrCat("backup to \"", bad, "\""));
  }
  EXPECT_FALSE(fs::exists(outside));
  EXPECT_FALSE(fs::exists(dir_.File("x")));

  // A planted DEST.tmp and its SQLite companions are neither used nor removed.
  const fs::path backups = dir_.path() / "backups";
  fs::create_directories(backups);
  for (const char* suffix : {".tmp", ".tmp-journal", ".tmp-wal", ".tmp-shm"}) {
    std::ofstream(backups / absl::StrCat("one.db", suffix)) << "not yours";
  }
  absl::StatusOr<v1::BackupResponse> b = client_->Backup("one.db");
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(fs::path(b->destination()), backups / "one.db");
  EXPECT_GT(b->bytes(), 0);
  for (const char* suffix : {".tmp", ".tmp-journal", ".tmp-wal", ".tmp-shm"}) {
    EXPECT_EQ(ReadFile((backups / absl::StrCat("one.db", suffix)).string()), "not yours")
        << suffix;
  }
  Expect(client_->Backup("one.db").status(), absl::StatusCode::kAlreadyExists, "destination",
         "backup over a backup");

  // Four at once to one name: one backup, the others told why; none a misleading I/O error,
  // and nothing left behind but the backup and the planted files.
  std::vector<absl::Status> results(4);
  std::vector<std::thread> threads;
  for (size_t i = 0; i < results.size(); ++i) {
    threads.emplace_back([&, i] { results[i] = client_->Backup("four.db").status(); });
  }
  for (std::thread& t : threads) t.join();
  int ok = 0;
  for (const absl::Status& s : results) {
    if (s.ok()) {
      ++ok;
    } else {
      EXPECT_TRUE(s.code() == absl::StatusCode::kAlreadyExists ||
                  s.code() == absl::StatusCode::kAborted)
          << s;
    }
  }
  EXPECT_EQ(ok, 1);
  std::set<std::string> files;
  for (const auto& e : fs::directory_iterator(backups)) files.insert(e.path().filename().string());
  EXPECT_EQ(files, (std::set<std::string>{"four.db", "one.db", "one.db.tmp", "one.db.tmp-journal",
                                          "one.db.tmp-shm", "one.db.tmp-wal"}));
  // The backups are stores with the job.
  for (const char* name : {"one.db", "four.db"}) {
    absl::StatusOr<std::unique_ptr<Store>> copy = Store::Open((backups / name).string());
    ASSERT_TRUE(copy.ok()) << copy.status();
    absl::StatusOr<JobPage> jobs = (*copy)->ListJobs(std::nullopt, "", 0, "");
    ASSERT_TRUE(jobs.ok()) << jobs.status();
    EXPECT_EQ(jobs->jobs.size(), 1u) << name;
  }
}

TEST_F(HostileTest, BackupDirIsConfigurable) {
  ServerConfig c;
  c.backup_dir = dir_.File("elsewhere/deeper");
  Start(c);
  absl::StatusOr<v1::BackupResponse> b = client_->Backup("snap.db");
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(fs::path(b->destination()), fs::path(c.backup_dir) / "snap.db");
  EXPECT_TRUE(fs::exists(b->destination()));
  EXPECT_EQ(fs::status(c.backup_dir).permissions() & fs::perms::all, fs::perms::owner_all);
}

// ---- The labels.KEY:* filter (service.proto documents it)

TEST_F(HostileTest, FilterByLabelKey) {
  Start();
  const std::string a = Create(SmallSpec(2, 10), {{"suite", "paper"}}).name();
  const std::string b = Create(SmallSpec(2, 10), {{"suite", "x"}, {"team", "t"}}).name();
  const std::string c = Create(SmallSpec(2, 10), {{"suites", "y"}, {"suit", "z"}}).name();
  const std::string d = Create(SmallSpec(2, 10)).name();
  for (const std::string& n : {a, b, c, d}) WaitDone(n);
  auto names = [&](const std::string& filter, int page_size) {
    std::vector<std::string> out;
    v1::ListJobsRequest req;
    req.set_filter(filter);
    req.set_page_size(page_size);
    for (int i = 0; i < 20; ++i) {
      absl::StatusOr<v1::ListJobsResponse> r = client_->ListJobs(req);
      EXPECT_TRUE(r.ok()) << filter << ": " << r.status();
      if (!r.ok()) break;
      for (const v1::Job& j : r->jobs()) out.push_back(j.name());
      if (r->next_page_token().empty()) break;
      req.set_page_token(r->next_page_token());
    }
    return out;
  };
  EXPECT_EQ(names("labels.suite:*", 0), (std::vector<std::string>{b, a}));
  EXPECT_EQ(names("labels.suite:*", 1), (std::vector<std::string>{b, a})) << "paged";
  EXPECT_EQ(names("labels.suite : *", 0), (std::vector<std::string>{b, a}));
  EXPECT_EQ(names("labels.team:*", 0), (std::vector<std::string>{b}));
  EXPECT_EQ(names("labels.suit:*", 0), (std::vector<std::string>{c}));
  EXPECT_EQ(names("labels.nope:*", 0), (std::vector<std::string>{}));
  EXPECT_EQ(names("labels.suite:* AND state = SUCCEEDED AND labels.team = t", 0),
            (std::vector<std::string>{b}));
  EXPECT_EQ(names("state = SUCCEEDED AND labels.suite:*", 0), (std::vector<std::string>{b, a}));
  // A token of one filter is not a token of another.
  v1::ListJobsRequest first;
  first.set_filter("labels.suite:*");
  first.set_page_size(1);
  absl::StatusOr<v1::ListJobsResponse> p1 = client_->ListJobs(first);
  ASSERT_TRUE(p1.ok()) << p1.status();
  ASSERT_FALSE(p1->next_page_token().empty());
  first.set_filter("labels.team:*");
  first.set_page_token(p1->next_page_token());
  Expect(client_->ListJobs(first).status(), absl::StatusCode::kInvalidArgument, "page_token",
         "a token of another has-filter");
  for (const char* bad : {"labels.suite:", "labels.suite:x", "state:*", "labels.suite = *",
                          "labels.suite:* AND labels.team:*", "labels.:*", ":*"}) {
    v1::ListJobsRequest r;
    r.set_filter(bad);
    Expect(client_->ListJobs(r).status(), absl::StatusCode::kInvalidArgument, "filter", bad);
  }
}

// ---- The database file

TEST_F(HostileTest, AnEmptyDatabaseFileIsRefusedNotInitialised) {
  const std::string db = dir_.File("empty.db");
  std::ofstream(db).close();
  ASSERT_EQ(fs::file_size(db), 0u);
  ServerConfig c;
  c.listen = "127.0.0.1:0";
  c.db = db;
  c.threads = 1;
  absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kDataLoss) << s.status();
  EXPECT_TRUE(absl::StrContains(s.status().message(), db)) << s.status();
  EXPECT_TRUE(absl::StrContains(s.status().message(), "empty")) << s.status();
  EXPECT_EQ(fs::file_size(db), 0u) << "left as it was";
  // A file that does not exist is created, and then is a store.
  c.db = dir_.File("new.db");
  s = ServiceServer::Start(c);
  ASSERT_TRUE(s.ok()) << s.status();
  (*s)->Shutdown(absl::Seconds(1));
  s->reset();
  EXPECT_GT(fs::file_size(c.db), 0u);
  s = ServiceServer::Start(c);
  EXPECT_TRUE(s.ok()) << s.status();
}

// ---- Listening

// The inodes of the TCP sockets in LISTEN state (IPv4 and IPv6) with their ports.
std::map<std::string, int> ListeningSockets() {
  std::map<std::string, int> out;
  for (const char* table : {"/proc/net/tcp", "/proc/net/tcp6"}) {
    std::ifstream in(table);
    std::string line;
    std::getline(in, line);  // header
    while (std::getline(in, line)) {
      std::vector<std::string> f = absl::StrSplit(line, ' ', absl::SkipEmpty());
      if (f.size() < 10 || f[3] != "0A") continue;  // 0A: LISTEN
      const std::string& local = f[1];
      const int port = std::stoi(local.substr(local.rfind(':') + 1), nullptr, 16);
      out[f[9]] = port;
    }
  }
  return out;
}

// The listening sockets this process holds: their ports.
std::multiset<int> OwnListeningPorts() {
  const std::map<std::string, int> listening = ListeningSockets();
  std::multiset<int> ports;
  for (const auto& e : fs::directory_iterator("/proc/self/fd")) {
    std::error_code ec;
    const fs::path target = fs::read_symlink(e.path(), ec);
    if (ec) continue;
    const std::string t = target.string();
    if (!absl::StartsWith(t, "socket:[")) continue;
    auto it = listening.find(t.substr(8, t.size() - 9));
    if (it != listening.end()) ports.insert(it->second);
  }
  return ports;
}

TEST_F(HostileTest, TheServerListensOnTheAnnouncedPortOnly) {
  const std::multiset<int> before = OwnListeningPorts();
  Start();
  std::multiset<int> after = OwnListeningPorts();
  for (int p : before) {
    auto it = after.find(p);
    if (it != after.end()) after.erase(it);
  }
  EXPECT_EQ(after, (std::multiset<int>{server_->port()}))
      << "one listening socket, on the port " << server_->address() << " announces";
  EXPECT_EQ(server_->address(), absl::StrCat("127.0.0.1:", server_->port()));
  // No other socket can share the port: with SO_REUSEPORT on the server's socket, a second
  // listener (this process's, or any of the same user's) bound it too and took a share of the
  // connections, serving the API unannounced.
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(fd, 0);
  const int one = 1;
  ASSERT_EQ(::setsockopt(fd, SOL_SOCKET, SO_REUSEPORT, &one, sizeof(one)), 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(server_->port()));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  const int rc = ::bind(fd, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr));
  const int bind_errno = errno;
  ::close(fd);
  EXPECT_EQ(rc, -1) << "a second socket bound the server's port";
  EXPECT_EQ(bind_errno, EADDRINUSE);
}

TEST(ListenAddressTest, SaysWhatItBindsAndWhetherItIsLoopback) {
  EXPECT_EQ(BoundAddress("127.0.0.1:0", 4242), "127.0.0.1:4242");
  EXPECT_EQ(BoundAddress("0.0.0.0:0", 4242), "0.0.0.0:4242");
  EXPECT_EQ(BoundAddress("[::]:0", 4242), "[::]:4242");
  EXPECT_EQ(BoundAddress(":7340", 7340), "[::]:7340");
  EXPECT_EQ(BoundAddress("localhost:0", 1), "localhost:1");
  for (const char* loopback : {"127.0.0.1:0", "127.1.2.3:80", "localhost:0", "[::1]:0"}) {
    EXPECT_TRUE(IsLoopbackListen(loopback)) << loopback;
  }
  for (const char* exposed : {"0.0.0.0:0", "[::]:0", ":7340", "10.0.0.1:7340", "example.org:1",
                              "[2001:db8::1]:1", "1270.0.0.1:1"}) {
    EXPECT_FALSE(IsLoopbackListen(exposed)) << exposed;
  }
}

}  // namespace
}  // namespace alicebench
