// The Regress service end to end (proto/alicebench/v1/regress.proto): a small suite over a
// server on a loopback port, runs idempotent on (suite, slot) also when raced and across a
// restart, blessings that require a reason, request and suite-file errors that name their
// field, ListRuns pages, a cell's history, CompareRuns' baselines, and the speed tier against an
// algorithm a test hook slows down.
#include <sqlite3.h>

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "client/service_client.h"
#include "client/suite_file.h"
#include "gtest/gtest.h"
#include "server/job_manager.h"
#include "server/server.h"
#include "server/store.h"
#include "tests/e2e/e2e_util.h"
#include "worker/common/clock.h"
#include "worker/common/field_error.h"
#include "worker/model/spec_io.h"

namespace alicebench {
namespace {

using testing::SmallSpec;
using testing::TempDir;

// Small on purpose: each spec runs in well under a second.
constexpr int64_t kTrials = 4;
constexpr int64_t kHorizon = 20;

class RegressServiceTest : public ::testing::Test {
 protected:
  void Start() {
    ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.db = dir_.File("regress.db");
    c.threads = threads_;
    if (block_size_ > 0) c.block_size = block_size_;
    absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = std::move(*s);
    client_ = ServiceClient::Connect(server_->address(), absl::Seconds(30));
  }
  void Stop() {
    client_.reset();
    if (server_) server_->Shutdown(absl::Seconds(2));
    server_.reset();
  }
  void SetUp() override { Start(); }
  void TearDown() override { Stop(); }

  static v1::Suite SmallSuite(const std::string& name) {
    v1::Suite s;
    s.set_name(name);
    v1::SuiteSpec* a = s.add_specs();
    a->set_name("a");
    *a->mutable_spec() = SmallSpec(kTrials, kHorizon, 7);
    v1::SuiteSpec* b = s.add_specs();
    b->set_name("b");
    *b->mutable_spec() = SmallSpec(kTrials, kHorizon, 8);
    v1::Cell* c = s.add_cells();
    c->set_spec("a");
    c->set_algorithm("alice");
    c->set_metric(v1::REGRET_PATH);
    c->set_delta(0.05);
    c->set_alpha(0.05);
    return s;
  }

  v1::Suite CreateOrDie(const v1::Suite& s) {
    v1::CreateSuiteRequest req;
    *req.mutable_suite() = s;
    absl::StatusOr<v1::Suite> r = client_->CreateSuite(req);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? *r : v1::Suite();
  }

  absl::StatusOr<v1::Run> StartRun(const std::string& suite, const std::string& slot) {
    v1::StartRunRequest req;
    req.set_suite(suite);
    req.set_slot(slot);
    return client_->StartRun(req);
  }

  // The jobs labelled with the run.
  int JobsOfRun(const std::string& run_name) {
    v1::ListJobsRequest req;
    req.set_filter(absl::StrCat("labels.run = \"", run_name.substr(5), "\""));
    absl::StatusOr<v1::ListJobsResponse> r = client_->ListJobs(req);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? r->jobs_size() : -1;
  }

  v1::Run WaitRun(const std::string& name) {
    absl::StatusOr<v1::Run> run = client_->GetRun(name);
    EXPECT_TRUE(run.ok()) << run.status();
    if (!run.ok()) return v1::Run();
    for (const v1::RunJob& j : run->jobs()) {
      absl::StatusOr<v1::Job> job = client_->WaitJob(j.job(), absl::Seconds(30));
      EXPECT_TRUE(job.ok()) << job.status();
    }
    run = client_->GetRun(name);
    EXPECT_TRUE(run.ok()) << run.status();
    return run.ok() ? *run : v1::Run();
  }

  TempDir dir_;
  int threads_ = 2;         // the server's trial threads at the next Start
  int64_t block_size_ = 0;  // > 0: the server's block_size at the next Start
  std::unique_ptr<ServiceServer> server_;
  std::unique_ptr<ServiceClient> client_;
};

TEST_F(RegressServiceTest, ASuiteIsStoredWithItsSpecsAndIsImmutable) {
  const v1::Suite s = CreateOrDie(SmallSuite("small"));
  EXPECT_EQ(s.name(), "suites/small");
  ASSERT_EQ(s.specs_size(), 2);
  EXPECT_EQ(s.specs(0).spec_hash().size(), 16u);
  EXPECT_EQ(s.specs(0).spec().trials(), kTrials);
  ASSERT_EQ(s.cells_size(), 1);
  EXPECT_EQ(s.cells(0).checkpoint(), kHorizon);  // 0 is the horizon
  EXPECT_EQ(s.cells(0).delta(), 0.05);
  EXPECT_EQ(s.cells(0).alpha(), 0.05);
  EXPECT_EQ(s.cells(0).key(), absl::StrCat("a/alice/REGRET_PATH@", kHorizon));
  EXPECT_EQ(s.reference_arms(0), "optimal");
  EXPECT_EQ(CreateOrDie(SmallSuite("small")).digest(), s.digest());
  v1::Suite changed = SmallSuite("small");
  changed.mutable_cells(0)->set_delta(0.1);
  v1::CreateSuiteRequest req;
  *req.mutable_suite() = changed;
  EXPECT_EQ(client_->CreateSuite(req).status().code(), absl::StatusCode::kAlreadyExists);
  absl::StatusOr<v1::Suite> got = client_->GetSuite("small");
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->digest(), s.digest());
  EXPECT_EQ(client_->GetSuite("suites/none").status().code(), absl::StatusCode::kNotFound);
}

TEST_F(RegressServiceTest, BadSuitesNameTheField) {
  struct Case {
    std::string what;
    std::function<void(v1::Suite*)> edit;
    std::string field;
  };
  const std::vector<Case> cases = {
      {"name", [](v1::Suite* s) { s->set_name("Bad Name"); }, "suite.name"},
      {"spec name", [](v1::Suite* s) { s->mutable_specs(1)->set_name("a"); },
       "suite.specs[1].name"},
      {"spec", [](v1::Suite* s) { s->mutable_specs(1)->mutable_spec()->set_horizon(-3); },
       "suite.specs[1].spec.horizon"},
      {"cell spec", [](v1::Suite* s) { s->mutable_cells(0)->set_spec("zz"); },
       "suite.cells[0].spec"},
      {"algorithm", [](v1::Suite* s) { s->mutable_cells(0)->set_algorithm("nope"); },
       "suite.cells[0].algorithm"},
      {"metric", [](v1::Suite* s) { s->mutable_cells(0)->set_metric(static_cast<v1::Metric>(99)); },
       "suite.cells[0].metric"},
      {"checkpoint", [](v1::Suite* s) { s->mutable_cells(0)->set_checkpoint(kHorizon + 1); },
       "suite.cells[0].checkpoint"},
      {"delta", [](v1::Suite* s) { s->mutable_cells(0)->set_delta(0.0); }, "suite.cells[0].delta"},
      {"alpha", [](v1::Suite* s) { s->mutable_cells(0)->set_alpha(0.7); }, "suite.cells[0].alpha"},
      {"arm", [](v1::Suite* s) { s->add_reference_arms("ghost"); }, "suite.reference_arms[0]"},
  };
  for (const Case& c : cases) {
    v1::Suite s = SmallSuite("bad");
    c.edit(&s);
    v1::CreateSuiteRequest req;
    *req.mutable_suite() = s;
    absl::StatusOr<v1::Suite> r = client_->CreateSuite(req);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << c.what;
    EXPECT_EQ(ErrorField(r.status()), c.field) << c.what << ": " << r.status();
  }
  absl::StatusOr<v1::ListSuitesResponse> none = client_->ListSuites({});
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(none->suites_size(), 0);  // nothing was stored
}

TEST_F(RegressServiceTest, SuiteFileErrorsNameTheField) {
  const std::string spec = dir_.File("small.toml");
  { std::ofstream(spec) << testing::SmallSpecToml(kTrials, kHorizon); }
  auto parse = [&](const std::string& text) {
    return ParseSuite(text, dir_.path().string(), ParseSpecFile);
  };
  const std::string head = "name = \"f\"\n[[specs]]\nfile = \"small.toml\"\ntrials = 2\n";
  absl::StatusOr<v1::Suite> ok =
      parse(head +
            "[[cells]]\nspec = \"small\"\nalgorithm = \"alice\"\n[[cells]]\nspec = \"small\"\n"
            "algorithm = \"optimal\"\nmetric = \"state_norm2\"\ncheckpoint = 10\n");
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->specs(0).name(), "small");  // the file's stem
  EXPECT_EQ(ok->specs(0).spec().trials(), 2);
  EXPECT_EQ(ok->specs(0).spec().horizon(), kHorizon);
  EXPECT_EQ(ok->cells(1).metric(), v1::STATE_NORM2);

  struct Case {
    std::string text;
    std::string field;
  };
  const std::vector<Case> cases = {
      {head + "[[cells]]\nspec = \"small\"\nalgorithm = \"alice\"\n[[cells]]\nspec = \"small\"\n"
              "algorithm = \"alice\"\n[[cells]]\nspec = \"small\"\nalgorithm = \"alice\"\n"
              "metric = \"regret\"\n",
       "cells[2].metric"},
      {head + "[[cells]]\nalgorithm = \"alice\"\n", "cells[0].spec"},
      {head + "[[cells]]\nspec = \"small\"\nalgorithm = \"alice\"\ndelta = \"big\"\n",
       "cells[0].delta"},
      {head + "[[cells]]\nspec = \"small\"\nalgorithm = \"alice\"\nthreshold = 1\n",
       "cells[0].threshold"},
      {"name = \"f\"\n[[specs]]\nfile = \"missing.toml\"\n[[cells]]\nspec = \"x\"\n"
       "algorithm = \"alice\"\n",
       "specs[0].file"},
      {"name = \"f\"\n[[cells]]\nspec = \"x\"\nalgorithm = \"alice\"\n", "specs"},
      {head, "cells"},
      {"[[specs]]\nfile = \"small.toml\"\n", "name"},
  };
  for (const Case& c : cases) {
    absl::StatusOr<v1::Suite> r = parse(c.text);
    ASSERT_FALSE(r.ok()) << c.field;
    std::optional<FieldErrorInfo> f = GetFieldError(r.status());
    ASSERT_TRUE(f.has_value()) << r.status();
    EXPECT_EQ(f->path, c.field) << r.status();
  }
}

TEST_F(RegressServiceTest, StartRunIsIdempotentOnTheSlotAlsoWhenRacedAndAfterARestart) {
  CreateOrDie(SmallSuite("small"));
  absl::StatusOr<v1::Run> first = StartRun("small", "daily-2026-12-17");
  ASSERT_TRUE(first.ok()) << first.status();
  ASSERT_EQ(first->jobs_size(), 2);
  EXPECT_EQ(first->slot(), "daily-2026-12-17");
  EXPECT_FALSE(first->code_version().empty());
  EXPECT_EQ(first->platform_digest().size(), 16u);
  for (const char* key : {"blas", "compiler", "cpu.isa_level", "cpu.model", "cxx_flags", "eigen",
                          "sdp.csdp", "sdp.sdpa", "tbb"}) {
    EXPECT_EQ(first->platform().count(key), 1u) << key;
  }
  absl::StatusOr<v1::Run> second = StartRun("suites/small", "daily-2026-12-17");
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ(second->name(), first->name());
  EXPECT_EQ(second->jobs(0).job(), first->jobs(0).job());
  EXPECT_EQ(JobsOfRun(first->name()), 2);

  // Each job carries the run's labels.
  absl::StatusOr<v1::Job> job = client_->GetJob(first->jobs(1).job());
  ASSERT_TRUE(job.ok()) << job.status();
  EXPECT_EQ(job->labels().at("suite"), "small");
  EXPECT_EQ(job->labels().at("slot"), "daily-2026-12-17");
  EXPECT_EQ(job->labels().at("spec"), "b");
  EXPECT_EQ(job->labels().at("run"), first->name().substr(5));

  // Racing triggers of a new slot: one run, one job per spec.
  std::vector<std::string> names(4);
  std::vector<std::thread> threads;
  for (size_t i = 0; i < names.size(); ++i) {
    threads.emplace_back([&, i] {
      absl::StatusOr<v1::Run> r = StartRun("small", "raced");
      names[i] = r.ok() ? r->name() : r.status().ToString();
    });
  }
  for (std::thread& t : threads) t.join();
  ASSERT_EQ(std::set<std::string>(names.begin(), names.end()).size(), 1u) << names[0];
  EXPECT_EQ(JobsOfRun(names[0]), 2);

  // An empty slot is a run of its own.
  absl::StatusOr<v1::Run> manual = StartRun("small", "");
  ASSERT_TRUE(manual.ok()) << manual.status();
  EXPECT_EQ(manual->slot(), absl::StrCat("manual-", manual->name().substr(5)));

  const v1::Run done = WaitRun(first->name());
  EXPECT_EQ(done.state(), v1::Job::SUCCEEDED);
  WaitRun(names[0]);
  WaitRun(manual->name());
  Stop();
  Start();
  absl::StatusOr<v1::Run> after = StartRun("small", "daily-2026-12-17");
  ASSERT_TRUE(after.ok()) << after.status();
  EXPECT_EQ(after->name(), first->name());
  EXPECT_EQ(after->state(), v1::Job::SUCCEEDED);
  EXPECT_EQ(JobsOfRun(first->name()), 2);

  for (const std::string& bad :
       {std::string("has space"), std::string(65, 'x'), std::string("a,b")}) {
    EXPECT_EQ(ErrorField(StartRun("small", bad).status()), "slot") << bad;
  }
  EXPECT_EQ(StartRun("nope", "x").status().code(), absl::StatusCode::kNotFound);
}

TEST_F(RegressServiceTest, BlessRequiresAReasonAndASucceededRun) {
  CreateOrDie(SmallSuite("small"));
  absl::StatusOr<v1::Run> run = StartRun("small", "s1");
  ASSERT_TRUE(run.ok()) << run.status();
  WaitRun(run->name());
  v1::BlessRunRequest req;
  req.set_name(run->name());
  req.set_who("ann");
  absl::StatusOr<v1::Blessing> no_reason = client_->BlessRun(req);
  EXPECT_EQ(no_reason.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ErrorField(no_reason.status()), "reason");
  req.set_reason("first baseline");
  req.set_who("");
  EXPECT_EQ(ErrorField(client_->BlessRun(req).status()), "who");
  req.set_who("ann");
  absl::StatusOr<v1::Blessing> b = client_->BlessRun(req);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(b->run(), run->name());
  absl::StatusOr<v1::Suite> suite = client_->GetSuite("small");
  ASSERT_TRUE(suite.ok());
  EXPECT_EQ(suite->baseline(), run->name());
  absl::StatusOr<v1::Run> got = client_->GetRun(run->name());
  ASSERT_TRUE(got.ok());
  ASSERT_EQ(got->blessings_size(), 1);
  EXPECT_EQ(got->blessings(0).reason(), "first baseline");

  // A run whose job was cancelled cannot be a baseline.
  absl::StatusOr<v1::Run> other = StartRun("small", "s2");
  ASSERT_TRUE(other.ok());
  for (const v1::RunJob& j : other->jobs()) ASSERT_TRUE(client_->CancelJob(j.job()).ok());
  const v1::Run cancelled = WaitRun(other->name());
  if (cancelled.state() != v1::Job::SUCCEEDED) {  // the jobs may have finished before the cancel
    req.set_name(other->name());
    EXPECT_EQ(client_->BlessRun(req).status().code(), absl::StatusCode::kFailedPrecondition);
  }
  req.set_name("runs/run-0000000000000000");
  EXPECT_EQ(client_->BlessRun(req).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(RegressServiceTest, ListRunsPagesAndTheCellHistoryFollowsTheRuns) {
  CreateOrDie(SmallSuite("small"));
  std::vector<std::string> made;
  for (int i = 0; i < 3; ++i) {
    absl::StatusOr<v1::Run> r = StartRun("small", absl::StrCat("slot-", i));
    ASSERT_TRUE(r.ok()) << r.status();
    made.push_back(r->name());
  }
  std::vector<std::string> listed;
  v1::ListRunsRequest req;
  req.set_suite("small");
  req.set_page_size(2);
  int pages = 0;
  for (;;) {
    absl::StatusOr<v1::ListRunsResponse> page = client_->ListRuns(req);
    ASSERT_TRUE(page.ok()) << page.status();
    ++pages;
    for (const v1::Run& r : page->runs()) listed.push_back(r.name());
    if (page->next_page_token().empty() || pages > 5) break;
    req.set_page_token(page->next_page_token());
  }
  EXPECT_EQ(pages, 2);
  EXPECT_EQ(listed, std::vector<std::string>(made.rbegin(), made.rend()));
  req.set_page_token("garbage");
  EXPECT_EQ(ErrorField(client_->ListRuns(req).status()), "page_token");

  for (const std::string& name : made) WaitRun(name);
  v1::GetCellHistoryRequest h;
  h.set_suite("small");
  h.set_cell(absl::StrCat("a/alice/REGRET_PATH@", kHorizon));
  absl::StatusOr<v1::GetCellHistoryResponse> history = client_->GetCellHistory(h);
  ASSERT_TRUE(history.ok()) << history.status();
  ASSERT_EQ(history->points_size(), 3);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(history->points(i).run(), made[i]);  // oldest first
    EXPECT_EQ(history->points(i).trials(), kTrials);
    // The same spec on the same build: the same median, exactly.
    EXPECT_EQ(history->points(i).median(), history->points(0).median());
  }
  h.set_cell("a/alice/REGRET_PATH@3");
  EXPECT_EQ(ErrorField(client_->GetCellHistory(h).status()), "cell");
}

// CompareRuns with a pinned code version as the baseline (baseline_code_version): the
// suite's latest blessed run of that version, else its latest succeeded one, never the
// candidate itself; FAILED_PRECONDITION naming the field when the version has no such run,
// INVALID_ARGUMENT naming it when a baseline run is given too. Every run here is built by this
// server, so two of them are relabelled "0.9.0-pinned" in the database while it is stopped (the
// version a build bakes in cannot be chosen at run time).
TEST_F(RegressServiceTest, APinnedCodeVersionIsItsLatestBlessedElseLatestSucceededRun) {
  CreateOrDie(SmallSuite("pin"));
  std::vector<std::string> runs;  // "runs/run-..."
  for (const char* slot : {"old-1", "old-2", "new"}) {
    absl::StatusOr<v1::Run> r = StartRun("pin", slot);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(WaitRun(r->name()).state(), v1::Job::SUCCEEDED);
    runs.push_back(r->name());
  }
  const std::string pinned = "0.9.0-pinned";
  Stop();
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open(dir_.File("regress.db").c_str(), &db), SQLITE_OK);
    sqlite3_stmt* st = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(db, "UPDATE runs SET code_version = ?1 WHERE id IN (?2, ?3)", -1,
                                 &st, nullptr),
              SQLITE_OK);
    sqlite3_bind_text(st, 1, pinned.c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(st, 2, runs[0].substr(5).c_str(), -1, SQLITE_TRANSIENT);
    sqlite3_bind_text(st, 3, runs[1].substr(5).c_str(), -1, SQLITE_TRANSIENT);
    EXPECT_EQ(sqlite3_step(st), SQLITE_DONE);
    EXPECT_EQ(sqlite3_changes(db), 2);
    sqlite3_finalize(st);
    sqlite3_close(db);
  }
  Start();

  v1::CompareRunsRequest req;
  req.set_run(runs[2]);
  req.set_baseline_code_version(pinned);
  absl::StatusOr<v1::CompareRunsResponse> latest = client_->CompareRuns(req);
  ASSERT_TRUE(latest.ok()) << latest.status();
  EXPECT_EQ(latest->baseline(), runs[1]);  // nothing blessed: the newer of the two
  EXPECT_EQ(latest->baseline_code_version(), pinned);
  EXPECT_NE(latest->run_code_version(), pinned);

  v1::BlessRunRequest bless;
  bless.set_name(runs[0]);
  bless.set_reason("the pinned release");
  bless.set_who("gtest");
  ASSERT_TRUE(client_->BlessRun(bless).ok());
  absl::StatusOr<v1::CompareRunsResponse> blessed = client_->CompareRuns(req);
  ASSERT_TRUE(blessed.ok()) << blessed.status();
  EXPECT_EQ(blessed->baseline(), runs[0]);  // blessed beats newer
  ASSERT_EQ(blessed->cells_size(), 1);
  EXPECT_EQ(blessed->cells(0).verdict(), v1::CellVerdict::SAME);  // the same build, in truth

  // The candidate is the only run of its own version: it is not its own baseline.
  req.set_baseline_code_version(latest->run_code_version());
  absl::Status own = client_->CompareRuns(req).status();
  EXPECT_EQ(own.code(), absl::StatusCode::kFailedPrecondition) << own;
  EXPECT_EQ(ErrorField(own), "baseline_code_version");
  req.set_baseline_code_version("0.0.0-never-built");
  absl::Status none = client_->CompareRuns(req).status();
  EXPECT_EQ(none.code(), absl::StatusCode::kFailedPrecondition) << none;
  EXPECT_EQ(ErrorField(none), "baseline_code_version");
  EXPECT_NE(none.message().find("0.0.0-never-built"), absl::string_view::npos) << none;

  req.set_baseline_code_version(pinned);
  req.set_baseline(runs[1]);
  absl::Status both = client_->CompareRuns(req).status();
  EXPECT_EQ(both.code(), absl::StatusCode::kInvalidArgument) << both;
  EXPECT_EQ(ErrorField(both), "baseline_code_version");
}

// CompareRuns (tier 1 through the service): the same suite run twice is SAME in every cell, by
// digests; a candidate suite whose alice has lambda 1.1e-3 instead of 1e-3 changes alice's cell,
// localised to its first changed trial, and leaves the reference arm's cell SAME; without a
// blessed run there is no default baseline, and a baseline without the cell is refused.
TEST_F(RegressServiceTest, CompareRunsIsSameByDigestsAndLocalisesAChangedSpec) {
  v1::Suite base = SmallSuite("cmp");
  v1::Cell* reference = base.add_cells();
  reference->set_spec("a");
  reference->set_algorithm("optimal");
  reference->set_metric(v1::CUM_COST);
  reference->set_delta(0.05);
  reference->set_alpha(0.05);
  CreateOrDie(base);
  v1::Suite candidate = base;
  candidate.set_name("cmp-lambda");
  v1::AlgorithmSpec* alice = candidate.mutable_specs(0)->mutable_spec()->mutable_algorithms(0);
  ASSERT_EQ(alice->label(), "alice");
  alice->mutable_alice()->set_lambda(1.1e-3);  // the default is 1e-3
  CreateOrDie(candidate);

  absl::StatusOr<v1::Run> one = StartRun("cmp", "one");
  absl::StatusOr<v1::Run> two = StartRun("cmp", "two");
  absl::StatusOr<v1::Run> changed = StartRun("cmp-lambda", "one");
  ASSERT_TRUE(one.ok() && two.ok() && changed.ok());
  for (const v1::Run* r : {&*one, &*two, &*changed}) {
    ASSERT_EQ(WaitRun(r->name()).state(), v1::Job::SUCCEEDED);
  }

  v1::CompareRunsRequest req;
  req.set_run(two->name());
  EXPECT_EQ(ErrorField(client_->CompareRuns(req).status()), "baseline");  // nothing blessed

  req.set_baseline(one->name());
  absl::StatusOr<v1::CompareRunsResponse> same = client_->CompareRuns(req);
  ASSERT_TRUE(same.ok()) << same.status();
  EXPECT_TRUE(same->same_platform());
  ASSERT_EQ(same->cells_size(), 2);
  for (const v1::CellVerdict& c : same->cells()) {
    EXPECT_EQ(c.verdict(), v1::CellVerdict::SAME) << c.cell().key() << ": " << c.reason();
    EXPECT_EQ(c.common_trials(), kTrials);
    EXPECT_EQ(c.identical_trials(), kTrials);
    EXPECT_EQ(c.changed_trials(), 0);
    EXPECT_FALSE(c.localised());
  }

  req.set_run(changed->name());
  absl::StatusOr<v1::CompareRunsResponse> diff = client_->CompareRuns(req);
  ASSERT_TRUE(diff.ok()) << diff.status();
  ASSERT_EQ(diff->cells_size(), 2);
  const v1::CellVerdict& a = diff->cells(0);
  EXPECT_EQ(a.cell().algorithm(), "alice");
  EXPECT_NE(a.verdict(), v1::CellVerdict::SAME) << a.reason();
  EXPECT_GT(a.changed_trials(), 0);
  ASSERT_TRUE(a.localised()) << a.reason();
  ASSERT_GT(a.first_changed_trials_size(), 0);
  EXPECT_EQ(a.first_difference_trial(), a.first_changed_trials(0));
  EXPECT_GE(a.first_difference_step(), 1);
  EXPECT_LE(a.first_difference_step(), kHorizon);
  const v1::CellVerdict& opt = diff->cells(1);
  EXPECT_EQ(opt.cell().algorithm(), "optimal");
  EXPECT_EQ(opt.verdict(), v1::CellVerdict::SAME) << opt.reason();  // its streams are its own

  // The baseline's suite must have the candidate's cells.
  v1::Suite other = SmallSuite("cmp-other");
  other.mutable_cells(0)->set_algorithm("optimal");
  CreateOrDie(other);
  absl::StatusOr<v1::Run> other_run = StartRun("cmp-other", "one");
  ASSERT_TRUE(other_run.ok()) << other_run.status();
  WaitRun(other_run->name());
  req.set_baseline(other_run->name());
  EXPECT_EQ(ErrorField(client_->CompareRuns(req).status()), "baseline");
  req.set_baseline("runs/run-0000000000000000");
  absl::Status unknown = client_->CompareRuns(req).status();
  EXPECT_EQ(unknown.code(), absl::StatusCode::kNotFound) << unknown;
  EXPECT_EQ(ErrorField(unknown), "baseline");
}

// The speed tier (tier 3): the task time hook slows one algorithm's tasks down by about 2x in one
// run. CPU time of the task's thread is what is compared, as a ratio to the reference arm of
// the same block, so a loaded machine changes neither verdict below.
std::atomic<int> g_slowed_algorithm{-1};

// JobManager::TaskTimeHook: burns as much CPU again as the slowed algorithm's RunBlock took, on
// the task's thread inside the measured region, so that algorithm's stored CPU time doubles.
void BurnCpuOfSlowedAlgorithm(const std::string& /*job_id*/, int algorithm, int64_t cpu_ns) {
  if (algorithm != g_slowed_algorithm.load()) return;
  const int64_t start = ThreadCpuNs();
  // The clock is read every ~50 us (a system call each time), so the burn is arithmetic, not
  // kernel entries that could disturb the next task; it overshoots by at most that.
  volatile double sink = 1.0;
  while (ThreadCpuNs() - start < cpu_ns) {
    for (int i = 0; i < 20000; ++i) sink = sink * 1.0000001;
  }
}

// Three Alice arms and the optimal gain, in this order: alice, optimal, alice_b, alice_ref. The
// reference arm is an Alice arm (alice_ref): the ratio cancels what the machine does to both arms
// of a block only as far as they do the same kind of work, and the optimal gain, a few hundred
// ns a step, is moved far more by a busy neighbour than an arm that solves a cone program per
// step (on this 2-core machine its share of a block moved by up to 1.4x between runs of the
// same build). One cell per Alice arm, with `threshold` as its delta.
v1::Suite SpeedSuite(int64_t trials, int64_t horizon, double threshold) {
  v1::Suite suite;
  suite.set_name("speed");
  suite.add_reference_arms("alice_ref");
  v1::SuiteSpec* spec = suite.add_specs();
  spec->set_name("a");
  absl::StatusOr<v1::ExperimentSpec> parsed =
      ParseSpec(testing::SmallSpecToml(trials, horizon, 7,
                                       "[[algorithms]]\nlabel = \"alice_b\"\n[algorithms.alice]\n"
                                       "lambda = 0.002\n[[algorithms]]\nlabel = \"alice_ref\"\n"
                                       "[algorithms.alice]\nlambda = 0.0005\n"),
                SpecFormat::kToml);
  EXPECT_TRUE(parsed.ok()) << parsed.status();
  if (parsed.ok()) *spec->mutable_spec() = *parsed;
  for (const char* algorithm : {"alice", "alice_b", "alice_ref"}) {
    v1::Cell* c = suite.add_cells();
    c->set_spec("a");
    c->set_algorithm(algorithm);
    c->set_metric(v1::CUM_COST);
    c->set_delta(threshold);
    c->set_alpha(0.05);
  }
  return suite;
}

TEST_F(RegressServiceTest, ASlowedAlgorithmIsSlowerInItsCellOnly) {
  // 16 blocks per algorithm and run: enough for Mann-Whitney and the shift's interval to place a
  // 2x slowdown far beyond the 10% threshold, while the three runs take a few seconds.
  constexpr int64_t kSpeedTrials = 128;
  constexpr int64_t kSpeedBlock = 8;
  constexpr int64_t kSpeedHorizon = 500;
  // The threshold of every cell: the speed tier's default (worker/regress/speed.h).
  constexpr double kThreshold = 0.10;
  // One trial thread: the tasks then never share the machine with one another, so the slowed
  // arm's burning cannot land beside one arm of a block more often than beside another (with
  // two threads the unslowed alice_b moved by up to 1.24x against its reference that way).
  Stop();
  threads_ = 1;
  block_size_ = kSpeedBlock;
  Start();
  const v1::Suite suite = SpeedSuite(kSpeedTrials, kSpeedHorizon, kThreshold);
  const v1::ExperimentSpec* parsed = &suite.specs(0).spec();
  CreateOrDie(suite);
  const std::vector<std::string> labels = {"alice", "optimal", "alice_b", "alice_ref"};
  ASSERT_EQ(parsed->algorithms_size(), static_cast<int>(labels.size()));
  for (size_t a = 0; a < labels.size(); ++a) {
    ASSERT_EQ(parsed->algorithms(static_cast<int>(a)).label(), labels[a]);  // the spec's order
  }
  constexpr int kAlice = 0;

  JobManager::SetTaskTimeHookForTesting(&BurnCpuOfSlowedAlgorithm);
  auto run = [&](const std::string& slot, int slowed) {
    g_slowed_algorithm.store(slowed);
    absl::StatusOr<v1::Run> r = StartRun("speed", slot);
    EXPECT_TRUE(r.ok()) << r.status();
    v1::Run done = r.ok() ? WaitRun(r->name()) : v1::Run();
    g_slowed_algorithm.store(-1);
    EXPECT_EQ(done.state(), v1::Job::SUCCEEDED);
    return done;
  };
  const v1::Run base = run("base", -1);
  const v1::Run same = run("same", -1);
  const v1::Run slowed = run("slowed", kAlice);
  JobManager::SetTaskTimeHookForTesting(nullptr);
  ASSERT_EQ(slowed.jobs_size(), 1);

  // Every task stored its time, one row per block, and the median CPU per block is printed.
  for (const v1::Run* r : {&base, &same, &slowed}) {
    const std::string job = r->jobs(0).job().substr(5);  // "jobs/{id}"
    std::string line = absl::StrCat("speed test: run ", r->slot(), ": median CPU per block");
    for (size_t a = 0; a < labels.size(); ++a) {
      absl::StatusOr<std::vector<TaskTime>> times =
          server_->store()->LoadTaskTimes(job, static_cast<int>(a));
      ASSERT_TRUE(times.ok()) << times.status();
      ASSERT_EQ(static_cast<int64_t>(times->size()), kSpeedTrials / kSpeedBlock) << labels[a];
      std::vector<int64_t> cpu;
      for (size_t b = 0; b < times->size(); ++b) {
        EXPECT_EQ((*times)[b].first_trial, static_cast<int64_t>(b) * kSpeedBlock);
        EXPECT_EQ((*times)[b].trials, kSpeedBlock);
        EXPECT_GT((*times)[b].cpu_ns, 0);
        EXPECT_GT((*times)[b].wall_ns, 0);
        cpu.push_back((*times)[b].cpu_ns);
      }
      std::sort(cpu.begin(), cpu.end());
      absl::StrAppendFormat(&line, " %s %.3f ms", labels[a], 1e-6 * cpu[cpu.size() / 2]);
    }
    std::printf("%s\n", line.c_str());
  }

  auto compare = [&](const v1::Run& candidate) {
    v1::CompareRunsRequest req;
    req.set_run(candidate.name());
    req.set_baseline(base.name());
    absl::StatusOr<v1::CompareRunsResponse> r = client_->CompareRuns(req);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? *r : v1::CompareRunsResponse();
  };
  auto print = [](const char* what, const v1::CellVerdict& c) {
    std::printf("speed test: %s %s: %s\n", what, c.cell().algorithm().c_str(),
                c.speed().reason().c_str());
  };
  // The same build twice: no cell is flagged, and the reference arm is not measured against
  // itself.
  const v1::CompareRunsResponse unslowed = compare(same);
  ASSERT_EQ(unslowed.cells_size(), 3);
  for (const v1::CellVerdict& c : unslowed.cells()) {
    print("unslowed", c);
    EXPECT_EQ(c.verdict(), v1::CellVerdict::SAME) << c.reason();  // tiers 1-2: the same bits
    EXPECT_EQ(c.speed().reference_arm(), "alice_ref");
    if (c.cell().algorithm() == "alice_ref") {
      EXPECT_EQ(c.speed().verdict(), v1::SpeedVerdict::UNMEASURED);
      EXPECT_NE(c.speed().reason().find("reference arm"), std::string::npos) << c.speed().reason();
      continue;
    }
    EXPECT_EQ(c.speed().verdict(), v1::SpeedVerdict::SAME) << c.speed().reason();
    EXPECT_EQ(c.speed().baseline_blocks(), kSpeedTrials / kSpeedBlock);
    EXPECT_EQ(c.speed().candidate_blocks(), kSpeedTrials / kSpeedBlock);
    EXPECT_EQ(c.speed().threshold(), kThreshold);
  }

  // alice slowed: its cell alone is SLOWER, by a factor whose whole interval is beyond the
  // threshold; the results are still bit-identical.
  const v1::CompareRunsResponse slower = compare(slowed);
  ASSERT_EQ(slower.cells_size(), 3);
  for (const v1::CellVerdict& c : slower.cells()) {
    print("slowed", c);
    EXPECT_EQ(c.verdict(), v1::CellVerdict::SAME) << c.reason();
    const std::string& alg = c.cell().algorithm();
    if (alg == "alice") {
      EXPECT_EQ(c.speed().verdict(), v1::SpeedVerdict::SLOWER) << c.speed().reason();
      EXPECT_GT(c.speed().factor_lo(), 1.0 + kThreshold) << c.speed().reason();
      EXPECT_LT(c.speed().p_value(), c.speed().alpha());
    } else if (alg == "alice_b") {  // the same controller as alice, not slowed
      EXPECT_EQ(c.speed().verdict(), v1::SpeedVerdict::SAME) << c.speed().reason();
    } else {
      EXPECT_EQ(c.speed().verdict(), v1::SpeedVerdict::UNMEASURED) << c.speed().reason();
    }
  }
}

// A cell's history marks where a level changed: three runs as built, then three with alice
// slowed about 2x (the hook above), give one speed level change, at the fourth point, in alice's
// history, while the results (bit-identical in every run) keep one median level throughout.
TEST_F(RegressServiceTest, CellHistoryMarksTheRunWhereAnAlgorithmsSpeedChanged) {
  constexpr int64_t kHistoryTrials = 64;
  constexpr int64_t kHistoryBlock = 8;  // 8 blocks a run: each ratio is a median of 8
  constexpr int64_t kHistoryHorizon = 300;
  constexpr int kRunsPerLevel = 3;  // changepoint.h's smallest segment
  Stop();
  threads_ = 1;  // as in the test above: tasks never share the machine with one another
  block_size_ = kHistoryBlock;
  Start();
  CreateOrDie(SpeedSuite(kHistoryTrials, kHistoryHorizon, 0.10));
  JobManager::SetTaskTimeHookForTesting(&BurnCpuOfSlowedAlgorithm);
  for (int i = 0; i < 2 * kRunsPerLevel; ++i) {
    g_slowed_algorithm.store(i < kRunsPerLevel ? -1 : 0);  // alice, from the fourth run on
    absl::StatusOr<v1::Run> r = StartRun("speed", absl::StrCat("r", i));
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(WaitRun(r->name()).state(), v1::Job::SUCCEEDED);
  }
  g_slowed_algorithm.store(-1);
  JobManager::SetTaskTimeHookForTesting(nullptr);

  auto history = [&](const std::string& algorithm) {
    v1::GetCellHistoryRequest req;
    req.set_suite("speed");
    req.set_cell(absl::StrCat("a/", algorithm, "/CUM_COST@", kHistoryHorizon));
    absl::StatusOr<v1::GetCellHistoryResponse> h = client_->GetCellHistory(req);
    EXPECT_TRUE(h.ok()) << h.status();
    return h.ok() ? *h : v1::GetCellHistoryResponse();
  };
  const v1::GetCellHistoryResponse alice = history("alice");
  ASSERT_EQ(alice.points_size(), 2 * kRunsPerLevel);
  for (int i = 0; i < alice.points_size(); ++i) {
    const v1::CellHistoryPoint& p = alice.points(i);
    std::printf("history: run %s speed ratio %.3f level %.3f%s\n", p.slot().c_str(),
                p.speed_ratio(), p.speed_level(), p.speed_level_change() ? " (change)" : "");
    EXPECT_EQ(p.slot(), absl::StrCat("r", i));  // oldest first
    EXPECT_GT(p.speed_ratio(), 0.0);
    EXPECT_EQ(p.speed_level_change(), i == kRunsPerLevel) << "point " << i;
    EXPECT_FALSE(p.median_level_change()) << "point " << i;
    EXPECT_EQ(p.median_level(), alice.points(0).median());
  }
  // The slowed level is about twice the first (the burn doubles alice's CPU per block).
  EXPECT_GT(alice.points(kRunsPerLevel).speed_level(), 1.5 * alice.points(0).speed_level());
  // The reference arm's own speed is not measured, so nothing is fitted or marked.
  const v1::GetCellHistoryResponse ref = history("alice_ref");
  ASSERT_EQ(ref.points_size(), 2 * kRunsPerLevel);
  for (const v1::CellHistoryPoint& p : ref.points()) {
    EXPECT_EQ(p.speed_ratio(), 0.0);
    EXPECT_FALSE(p.speed_level_change());
  }
}

}  // namespace
}  // namespace alicebench
