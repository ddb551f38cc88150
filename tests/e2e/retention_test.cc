// Retention (docs/regress.md, Retention) end to end: Admin.Compact over a server on a loopback
// port. Every query a compacted job still answers gives the same numbers as before (GetCurves
// bytes-equal, ListTrials, GetCellHistory, CompareRuns' verdicts and figures); blessed and the
// newest runs are untouched; a dry run changes nothing; a second compact is a no-op; a request
// outside the materialised curves, GetTrial and Compare fail naming the field or saying the job
// is compacted.
#include <map>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "client/service_client.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/e2e/e2e_util.h"

namespace alicebench {
namespace {

using testing::SmallSpec;
using testing::TempDir;

constexpr int64_t kTrials = 40;  // enough that the materialised curves are smaller than the series
constexpr int64_t kHorizon = 20;
constexpr int64_t kMidStep = 10;  // a cell at a checkpoint before the horizon

class RetentionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.db = dir_.File("retention.db");
    c.threads = 2;
    absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = std::move(*s);
    client_ = ServiceClient::Connect(server_->address(), absl::Seconds(60));
  }
  void TearDown() override {
    client_.reset();
    if (server_) server_->Shutdown(absl::Seconds(2));
  }

  static void AddCell(v1::Suite* s, const std::string& spec, const std::string& algorithm,
                      v1::Metric metric, int64_t checkpoint) {
    v1::Cell* c = s->add_cells();
    c->set_spec(spec);
    c->set_algorithm(algorithm);
    c->set_metric(metric);
    c->set_checkpoint(checkpoint);
    c->set_delta(0.05);
    c->set_alpha(0.05);
  }

  // Specs a and b; cells of both algorithms, at the horizon and before it, of three metrics.
  static v1::Suite Suite(const std::string& name) {
    v1::Suite s;
    s.set_name(name);
    v1::SuiteSpec* a = s.add_specs();
    a->set_name("a");
    *a->mutable_spec() = SmallSpec(kTrials, kHorizon, 7);
    v1::SuiteSpec* b = s.add_specs();
    b->set_name("b");
    *b->mutable_spec() = SmallSpec(kTrials, kHorizon, 8);
    AddCell(&s, "a", "alice", v1::REGRET_PATH, 0);
    AddCell(&s, "a", "optimal", v1::CUM_COST, kMidStep);
    AddCell(&s, "b", "alice", v1::REGRET_AVG, kMidStep);
    return s;
  }

  void Create(const v1::Suite& s) {
    v1::CreateSuiteRequest req;
    *req.mutable_suite() = s;
    ASSERT_TRUE(client_->CreateSuite(req).ok());
  }

  // Starts the run and waits for its jobs.
  v1::Run Run(const std::string& suite, const std::string& slot) {
    v1::StartRunRequest req;
    req.set_suite(suite);
    req.set_slot(slot);
    absl::StatusOr<v1::Run> run = client_->StartRun(req);
    EXPECT_TRUE(run.ok()) << run.status();
    if (!run.ok()) return v1::Run();
    for (const v1::RunJob& j : run->jobs()) {
      absl::StatusOr<v1::Job> job = client_->WaitJob(j.job(), absl::Seconds(60));
      EXPECT_TRUE(job.ok() && job->state() == v1::Job::SUCCEEDED) << j.job();
    }
    run = client_->GetRun(run->name());
    EXPECT_TRUE(run.ok()) << run.status();
    return run.ok() ? *run : v1::Run();
  }

  absl::StatusOr<v1::CompactProgress> Compact(int keep_runs, bool dry_run,
                                              std::map<std::string, v1::RunCompaction>* runs) {
    v1::CompactRequest req;
    req.set_keep_runs(keep_runs);
    req.set_dry_run(dry_run);
    return client_->Compact(req, [runs](const v1::RunCompaction& r) { (*runs)[r.run()] = r; });
  }

  // Everything a compacted job must still answer with the same bytes: the default GetCurves of
  // every metric, of a subset of steps and algorithms, of the median alone, and every
  // ListTrials page.
  std::vector<std::string> Answers(const std::string& job) {
    std::vector<std::string> out;
    for (v1::Metric m : {v1::REGRET_PATH, v1::REGRET_AVG, v1::CUM_COST, v1::STATE_NORM2,
                         v1::STATE_NORM_INF, v1::INPUT_NORM2}) {
      v1::GetCurvesRequest req;
      req.set_job(job);
      req.set_metric(m);
      absl::StatusOr<v1::GetCurvesResponse> all = client_->GetCurves(req);
      EXPECT_TRUE(all.ok()) << all.status();
      out.push_back(all.ok() ? all->SerializeAsString() : "error");
      req.add_at(kHorizon);
      req.add_at(3);
      req.add_algorithms("optimal");
      req.add_quantiles(0.75);
      req.add_quantiles(0.5);
      absl::StatusOr<v1::GetCurvesResponse> some = client_->GetCurves(req);
      EXPECT_TRUE(some.ok()) << some.status();
      out.push_back(some.ok() ? some->SerializeAsString() : "error");
    }
    v1::ListTrialsRequest req;
    req.set_job(job);
    req.set_page_size(30);  // more than one page
    do {
      absl::StatusOr<v1::ListTrialsResponse> page = client_->ListTrials(req);
      EXPECT_TRUE(page.ok()) << page.status();
      if (!page.ok()) break;
      out.push_back(page->SerializeAsString());
      req.set_page_token(page->next_page_token());
    } while (!req.page_token().empty());
    return out;
  }

  std::vector<std::string> Histories(const v1::Suite& suite) {
    std::vector<std::string> out;
    absl::StatusOr<v1::Suite> stored = client_->GetSuite(suite.name());
    EXPECT_TRUE(stored.ok()) << stored.status();
    if (!stored.ok()) return out;
    for (const v1::Cell& c : stored->cells()) {
      v1::GetCellHistoryRequest req;
      req.set_suite(suite.name());
      req.set_cell(c.key());
      absl::StatusOr<v1::GetCellHistoryResponse> h = client_->GetCellHistory(req);
      EXPECT_TRUE(h.ok()) << h.status();
      out.push_back(h.ok() ? h->SerializeAsString() : "error");
    }
    return out;
  }

  absl::StatusOr<v1::CompareRunsResponse> CompareRuns(const v1::Run& run, const v1::Run& base) {
    v1::CompareRunsRequest req;
    req.set_run(run.name());
    req.set_baseline(base.name());
    return client_->CompareRuns(req);
  }

  absl::Status GetTrial(const std::string& job) {
    v1::GetTrialRequest req;
    req.set_job(job);
    req.set_algorithm("alice");
    req.set_trial(0);
    return client_->GetTrial(req).status();
  }

  TempDir dir_;
  std::unique_ptr<ServiceServer> server_;
  std::unique_ptr<ServiceClient> client_;
};

TEST_F(RetentionTest, CompactedRunsAnswerEveryQueryWithTheSameNumbers) {
  const v1::Suite base = Suite("ret");
  Create(base);
  v1::Suite lambda = base;  // alice's lambda changed: its cells change, optimal's do not
  lambda.set_name("ret-lambda");
  lambda.mutable_specs(0)->mutable_spec()->mutable_algorithms(0)->mutable_alice()->set_lambda(
      1.1e-3);
  Create(lambda);
  const v1::Run r1 = Run("ret", "1"), r2 = Run("ret", "2"), r3 = Run("ret", "3");
  const v1::Run c1 = Run("ret-lambda", "1"), c2 = Run("ret-lambda", "2");
  v1::BlessRunRequest bless;
  bless.set_name(r1.name());
  bless.set_reason("the baseline");
  bless.set_who("retention_test");
  ASSERT_TRUE(client_->BlessRun(bless).ok());

  // A job in no run is never compacted by retention.
  v1::CreateJobRequest plain;
  *plain.mutable_spec() = SmallSpec(kTrials, kHorizon, 9);
  absl::StatusOr<v1::Job> lone = client_->CreateJob(plain);
  ASSERT_TRUE(lone.ok()) << lone.status();
  ASSERT_TRUE(client_->WaitJob(lone->name(), absl::Seconds(60)).ok());

  // Before: what r2's and c1's jobs answer, the histories, and the comparisons.
  std::map<std::string, std::vector<std::string>> before;
  for (const v1::Run* r : {&r2, &c1}) {
    for (const v1::RunJob& j : r->jobs()) before[j.job()] = Answers(j.job());
  }
  const std::vector<std::string> histories = Histories(base);
  const std::vector<std::string> lambda_histories = Histories(lambda);
  absl::StatusOr<v1::CompareRunsResponse> same_before = CompareRuns(r2, r1);
  absl::StatusOr<v1::CompareRunsResponse> changed_before = CompareRuns(c1, r1);
  ASSERT_TRUE(same_before.ok() && changed_before.ok());
  ASSERT_NE(changed_before->cells(0).verdict(), v1::CellVerdict::SAME);
  ASSERT_TRUE(changed_before->cells(0).localised());

  // A dry run reports what would go and changes nothing.
  std::map<std::string, v1::RunCompaction> dry;
  absl::StatusOr<v1::CompactProgress> d = Compact(1, true, &dry);
  ASSERT_TRUE(d.ok()) << d.status();
  ASSERT_EQ(dry.size(), 5u);
  EXPECT_EQ(dry[r1.name()].action(), "blessed");
  EXPECT_EQ(dry[r3.name()].action(), "recent");
  EXPECT_EQ(dry[c2.name()].action(), "recent");
  for (const v1::Run* r : {&r2, &c1}) {
    EXPECT_EQ(dry[r->name()].action(), "would compact");
    EXPECT_EQ(dry[r->name()].jobs_compacted(), 2);
    EXPECT_LT(dry[r->name()].bytes_after(), dry[r->name()].bytes_before());
    for (const v1::RunJob& j : r->jobs()) {
      EXPECT_TRUE(GetTrial(j.job()).ok()) << j.job();
      EXPECT_EQ(Answers(j.job()), before[j.job()]);
    }
  }

  std::map<std::string, v1::RunCompaction> done;
  absl::StatusOr<v1::CompactProgress> c = Compact(1, false, &done);
  ASSERT_TRUE(c.ok()) << c.status();
  for (const v1::Run* r : {&r2, &c1}) {
    const v1::RunCompaction& rc = done[r->name()];
    EXPECT_EQ(rc.action(), "compacted");
    EXPECT_EQ(rc.jobs_compacted(), 2);
    // The dry run's figures were the real ones.
    EXPECT_EQ(rc.bytes_before(), dry[r->name()].bytes_before());
    EXPECT_EQ(rc.bytes_after(), dry[r->name()].bytes_after());
  }
  EXPECT_EQ(c->bytes_before(), d->bytes_before());
  EXPECT_EQ(c->bytes_after(), d->bytes_after());
  EXPECT_LT(c->bytes_after(), c->bytes_before());

  // The same answers, byte for byte.
  for (const auto& [job, answers] : before) {
    EXPECT_EQ(Answers(job), answers) << job;
    const absl::Status trial = GetTrial(job);
    EXPECT_EQ(trial.code(), absl::StatusCode::kFailedPrecondition) << trial;
    EXPECT_EQ(ErrorReason(trial), "COMPACTED") << trial;
    EXPECT_TRUE(absl::StrContains(trial.message(), "compacted")) << trial;
    v1::CompareRequest cmp;
    cmp.set_job(job);
    cmp.set_algorithm_a("alice");
    cmp.set_algorithm_b("optimal");
    EXPECT_EQ(client_->Compare(cmp).status().code(), absl::StatusCode::kFailedPrecondition);
    // Outside the materialised curves: the field, and what is there.
    v1::GetCurvesRequest q;
    q.set_job(job);
    q.add_quantiles(0.5);
    q.add_quantiles(0.9);
    absl::Status s = client_->GetCurves(q).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;
    EXPECT_EQ(ErrorField(s), "quantiles[1]") << s;
    EXPECT_TRUE(absl::StrContains(s.message(), "0.25, 0.5, 0.75")) << s;
    q.clear_quantiles();
    q.set_ci_level(0.9);
    s = client_->GetCurves(q).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;
    EXPECT_EQ(ErrorField(s), "ci_level") << s;
    // The request's own errors come first, as before.
    q.set_ci_level(0);
    q.add_at(kHorizon + 1);
    EXPECT_EQ(client_->GetCurves(q).status().code(), absl::StatusCode::kInvalidArgument);
  }
  EXPECT_EQ(Histories(base), histories);
  EXPECT_EQ(Histories(lambda), lambda_histories);

  // The blessed and the newest runs keep their series.
  for (const v1::Run* r : {&r1, &r3, &c2}) {
    for (const v1::RunJob& j : r->jobs()) EXPECT_TRUE(GetTrial(j.job()).ok()) << j.job();
  }
  EXPECT_TRUE(GetTrial(lone->name()).ok());

  // CompareRuns: the same verdicts and figures; a changed cell is no longer localised, and
  // says why.
  absl::StatusOr<v1::CompareRunsResponse> same_after = CompareRuns(r2, r1);
  absl::StatusOr<v1::CompareRunsResponse> changed_after = CompareRuns(c1, r1);
  ASSERT_TRUE(same_after.ok() && changed_after.ok());
  EXPECT_EQ(same_after->SerializeAsString(), same_before->SerializeAsString());
  ASSERT_EQ(changed_after->cells_size(), changed_before->cells_size());
  for (int i = 0; i < changed_after->cells_size(); ++i) {
    v1::CellVerdict a = changed_after->cells(i), b = changed_before->cells(i);
    if (b.changed_trials() > 0) {
      EXPECT_FALSE(a.localised());
      EXPECT_TRUE(absl::StrContains(a.reason(), "candidate's job is compacted")) << a.reason();
      for (v1::CellVerdict* v : {&a, &b}) {
        v->clear_reason();
        v->clear_localised();
        v->clear_first_difference_trial();
        v->clear_first_difference_step();
        v->clear_first_difference_series();
      }
    }
    EXPECT_EQ(a.SerializeAsString(), b.SerializeAsString()) << a.cell().key();
  }

  // A second compact changes nothing, and the file checks clean.
  std::map<std::string, v1::RunCompaction> again;
  absl::StatusOr<v1::CompactProgress> e = Compact(1, false, &again);
  ASSERT_TRUE(e.ok()) << e.status();
  EXPECT_EQ(again[r2.name()].action(), "already compacted");
  EXPECT_EQ(again[c1.name()].action(), "already compacted");
  EXPECT_EQ(e->bytes_before(), c->bytes_after());
  EXPECT_EQ(e->bytes_after(), c->bytes_after());
  absl::StatusOr<v1::CheckResponse> check = client_->Check();
  ASSERT_TRUE(check.ok()) << check.status();
  EXPECT_TRUE(check->ok());
}

TEST_F(RetentionTest, ABadRequestNamesItsField) {
  v1::CompactRequest req;
  req.set_keep_runs(-1);
  absl::Status s = client_->Compact(req, nullptr).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << s;
  EXPECT_EQ(ErrorField(s), "keep_runs");
  req.clear_keep_runs();
  req.set_suite("suites/none");
  s = client_->Compact(req, nullptr).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kNotFound) << s;
  EXPECT_EQ(ErrorField(s), "suite");
}

}  // namespace
}  // namespace alicebench
