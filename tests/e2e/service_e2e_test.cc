// End to end over real loopback gRPC with a real SQLite file: the server object of
// alicebench-server (ServiceServer) on an ephemeral 127.0.0.1 port, the CLI's client
// (ServiceClient), and the engine run directly as the reference.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <mutex>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "google/protobuf/util/message_differencer.h"
#include "client/service_client.h"
#include "gtest/gtest.h"
#include "server/job_manager.h"
#include "server/server.h"
#include "tests/e2e/e2e_util.h"
#include "worker/experiment/experiment.h"
#include "worker/runner/runner.h"
#include "worker/model/spec_io.h"

namespace alicebench {
namespace {

using testing::HealthStatus;
using testing::SmallSpec;
using testing::SmallSpecToml;
using testing::TempDir;

constexpr double kInf = std::numeric_limits<double>::infinity();

// Type-7 quantile (numpy's default), written here from its definition so the test does not
// trust worker/stats/stats.cc: h = (n - 1) p, x[floor h] + (h - floor h) (x[floor h + 1] - x[floor h]).
double Type7(std::vector<double> x, double p) {
  std::sort(x.begin(), x.end());
  const double h = static_cast<double>(x.size() - 1) * p;
  const size_t lo = static_cast<size_t>(std::floor(h));
  if (lo + 1 >= x.size()) return x.back();
  if (std::isinf(x[lo + 1]) && h > static_cast<double>(lo)) return kInf;
  if (std::isinf(x[lo])) return kInf;
  return x[lo] + (h - static_cast<double>(lo)) * (x[lo + 1] - x[lo]);
}

// The interpolation above and the engine's may associate the same three terms differently;
// a few ulps of the values involved is the only difference allowed.
void ExpectQuantileEq(double expected, double actual, const std::string& where) {
  if (std::isinf(expected) || std::isinf(actual)) {
    EXPECT_EQ(expected, actual) << where;
    return;
  }
  const double tol = 8 * std::numeric_limits<double>::epsilon() * std::max(1.0, std::fabs(expected));
  EXPECT_NEAR(expected, actual, tol) << where;
}

bool Terminal(v1::Job::State s) {
  return s == v1::Job::SUCCEEDED || s == v1::Job::FAILED || s == v1::Job::CANCELLED;
}

class ServiceTest : public ::testing::Test {
 protected:
  void Start(ServerConfig c = {}) {
    c.listen = "127.0.0.1:0";
    c.db = dir_.File("e2e.db");
    if (c.threads == ServerConfig::kAutoThreads) c.threads = 2;
    if (c.watch_interval_ms == ServerConfig{}.watch_interval_ms) c.watch_interval_ms = 20;
    config_ = c;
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
  void TearDown() override { Stop(); }

  v1::Job Create(const v1::ExperimentSpec& spec, const std::string& request_id = "",
                 std::map<std::string, std::string> labels = {}) {
    v1::CreateJobRequest req;
    *req.mutable_spec() = spec;
    req.set_request_id(request_id);
    for (auto& [k, v] : labels) (*req.mutable_labels())[k] = v;
    absl::StatusOr<v1::Job> j = client_->CreateJob(req);
    EXPECT_TRUE(j.ok()) << j.status();
    return j.ok() ? *j : v1::Job();
  }

  v1::Job WaitDone(const std::string& name) {
    for (int i = 0; i < 20; ++i) {
      absl::StatusOr<v1::Job> j = client_->WaitJob(name, absl::Seconds(30));
      EXPECT_TRUE(j.ok()) << j.status();
      if (!j.ok() || Terminal(j->state())) return j.ok() ? *j : v1::Job();
    }
    ADD_FAILURE() << name << " did not finish";
    return v1::Job();
  }

  std::vector<v1::TrialSummary> AllTrials(const std::string& job, int page_size,
                                          const std::string& algorithm = "") {
    std::vector<v1::TrialSummary> out;
    v1::ListTrialsRequest req;
    req.set_job(job);
    req.set_algorithm(algorithm);
    req.set_page_size(page_size);
    for (int pages = 0; pages < 10000; ++pages) {
      absl::StatusOr<v1::ListTrialsResponse> r = client_->ListTrials(req);
      EXPECT_TRUE(r.ok()) << r.status();
      if (!r.ok()) break;
      EXPECT_LE(r->trials_size(), page_size);
      for (const auto& t : r->trials()) out.push_back(t);
      if (r->next_page_token().empty()) break;
      req.set_page_token(r->next_page_token());
    }
    return out;
  }

  TempDir dir_;
  ServerConfig config_;
  std::unique_ptr<ServiceServer> server_;
  std::unique_ptr<ServiceClient> client_;
};

void ExpectError(const absl::Status& s, absl::StatusCode code, const std::string& reason,
                 const std::string& field, const std::string& what) {
  EXPECT_EQ(s.code(), code) << what << ": " << s;
  if (!reason.empty()) {
    EXPECT_EQ(ErrorReason(s), reason) << what << ": " << s;
  }
  if (!field.empty()) {
    EXPECT_TRUE(absl::StartsWith(ErrorField(s), field))
        << what << ": field \"" << ErrorField(s) << "\", expected \"" << field << "...\"; " << s;
  }
}

TEST_F(ServiceTest, SubmitWatchAndCurvesEqualTheEngine) {
  Start();
  const v1::ExperimentSpec spec = SmallSpec(/*trials=*/24, /*horizon=*/150);
  const v1::Job job = Create(spec, "first-job");
  ASSERT_FALSE(job.name().empty());
  EXPECT_EQ(job.spec_hash(), absl::StrFormat("%016x", SpecHash(spec)));
  EXPECT_FALSE(job.code_version().empty());
  EXPECT_EQ(job.progress().trials_total(), 48);

  std::vector<v1::JobProgress> seen;
  absl::StatusOr<v1::JobProgress> last =
      client_->WatchJob(job.name(), [&](const v1::JobProgress& p) { seen.push_back(p); });
  ASSERT_TRUE(last.ok()) << last.status();
  ASSERT_FALSE(seen.empty());
  EXPECT_EQ(last->state(), v1::Job::SUCCEEDED);
  EXPECT_EQ(last->trials_done(), 48);
  for (size_t i = 1; i < seen.size(); ++i) {
    EXPECT_GE(seen[i].trials_done(), seen[i - 1].trials_done()) << "progress went back";
    EXPECT_FALSE(Terminal(seen[i - 1].state())) << "a message after the terminal one";
  }
  int64_t per_alg = 0;
  for (const auto& a : last->algorithms()) {
    EXPECT_EQ(a.trials_done(), 24) << a.label();
    per_alg += a.trials_done();
  }
  EXPECT_EQ(per_alg, last->trials_done());

  // The reference: the engine alone, one thread.
  absl::StatusOr<std::shared_ptr<const Experiment>> exp = Experiment::Create(spec);
  ASSERT_TRUE(exp.ok()) << exp.status();
  const Experiment& e = **exp;
  RunOptions opts;
  opts.threads = 1;
  const std::vector<TrialResult> results = RunExperiment(e, opts);
  ASSERT_EQ(results.size(), 48u);

  // Every stored trial, paginated in pages of 5: each once, with the engine's digest.
  const std::vector<v1::TrialSummary> trials = AllTrials(job.name(), 5);
  ASSERT_EQ(trials.size(), 48u);
  std::set<std::pair<std::string, int64_t>> keys;
  for (const auto& t : trials) {
    EXPECT_TRUE(keys.emplace(t.algorithm(), t.trial()).second) << "duplicate " << t.trial();
  }
  for (const TrialResult& r : results) {
    const std::string& label = e.algorithms()[r.algorithm].label;
    auto it = std::find_if(trials.begin(), trials.end(), [&](const v1::TrialSummary& t) {
      return t.algorithm() == label && t.trial() == r.trial;
    });
    ASSERT_NE(it, trials.end());
    EXPECT_EQ(it->digest(), absl::StrFormat("%016x", r.digest)) << label << " " << r.trial;
    EXPECT_EQ(it->job_seed(), spec.seed());
  }

  // Curves at every checkpoint equal the quantiles of the engine's trials.
  const std::vector<double> ps = {0.0, 0.1, 0.5, 0.9, 1.0};
  struct Case {
    v1::Metric metric;
    std::vector<int64_t> at;
  };
  for (const Case& c : {Case{v1::REGRET_PATH, {}}, Case{v1::CUM_COST, {1, 50, 150}},
                        Case{v1::STATE_NORM2, {2, 149}}, Case{v1::REGRET_AVG, {150}}}) {
    v1::GetCurvesRequest req;
    req.set_job(job.name());
    req.set_metric(c.metric);
    for (double p : ps) req.add_quantiles(p);
    for (int64_t k : c.at) req.add_at(k);
    absl::StatusOr<v1::GetCurvesResponse> curves = client_->GetCurves(req);
    ASSERT_TRUE(curves.ok()) << curves.status();
    EXPECT_EQ(curves->job_state(), v1::Job::SUCCEEDED);
    EXPECT_EQ(curves->convention(), v1::Cost::ALICE);
    ASSERT_EQ(curves->curves_size(), 2);
    for (int a = 0; a < 2; ++a) {
      const v1::AlgorithmCurve& curve = curves->curves(a);
      EXPECT_EQ(curve.label(), e.algorithms()[a].label);
      EXPECT_EQ(curve.trials(), 24);
      EXPECT_EQ(curve.outcomes().ok() + curve.outcomes().diverged() +
                    curve.outcomes().algorithm_failed(),
                24);
      EXPECT_EQ(curve.contract().knows_a(), e.algorithms()[a].label == "optimal");
      const std::vector<int64_t>& grid = e.checkpoints();
      const size_t steps = c.at.empty() ? grid.size() : c.at.size();
      ASSERT_EQ(curve.steps_size(), static_cast<int>(steps));
      ASSERT_EQ(curve.quantiles_size(), static_cast<int>(ps.size()));
      for (size_t s = 0; s < steps; ++s) {
        const int64_t k = curve.steps(static_cast<int>(s));
        const size_t i = std::lower_bound(grid.begin(), grid.end(), k) - grid.begin();
        ASSERT_EQ(grid[i], k);
        std::vector<double> column;
        for (const TrialResult& r : results) {
          if (r.algorithm != a) continue;
          const bool failed = r.failure_step >= 0 && k >= r.failure_step;
          double v = 0.0;
          switch (c.metric) {
            case v1::REGRET_PATH: v = r.cum_cost[i] - r.cum_comparator_cost[i]; break;
            case v1::REGRET_AVG:
              v = r.cum_cost[i] - static_cast<double>(k) * e.dynamics(0).J_star();
              break;
            case v1::CUM_COST: v = r.cum_cost[i]; break;
            default: v = r.x_norm2[i]; break;
          }
          column.push_back(failed ? kInf : v);
        }
        for (size_t q = 0; q < ps.size(); ++q) {
          ExpectQuantileEq(Type7(column, ps[q]),
                           curve.quantiles(static_cast<int>(q)).values(static_cast<int>(s)),
                           absl::StrCat(v1::Metric_Name(c.metric), " ", curve.label(), " k=", k,
                                        " q=", ps[q]));
        }
        // The median's CI brackets the median.
        const double med = curve.quantiles(2).values(static_cast<int>(s));
        EXPECT_LE(curve.median_lo(static_cast<int>(s)), med);
        EXPECT_GE(curve.median_hi(static_cast<int>(s)), med);
      }
    }
  }

  // GetTrial: the stored series bit for bit.
  v1::GetTrialRequest treq;
  treq.set_job(job.name());
  treq.set_algorithm("alice");
  treq.set_trial(3);
  absl::StatusOr<v1::Trial> trial = client_->GetTrial(treq);
  ASSERT_TRUE(trial.ok()) << trial.status();
  const TrialResult& ref = results[3];  // ordered by algorithm, then trial
  ASSERT_EQ(ref.trial, 3);
  ASSERT_EQ(trial->cum_cost_size(), static_cast<int>(ref.cum_cost.size()));
  for (size_t i = 0; i < ref.cum_cost.size(); ++i) {
    EXPECT_EQ(trial->cum_cost(static_cast<int>(i)), ref.cum_cost[i]);
    EXPECT_EQ(trial->cum_comparator_cost(static_cast<int>(i)), ref.cum_comparator_cost[i]);
    EXPECT_EQ(trial->x_norm2(static_cast<int>(i)), ref.x_norm2[i]);
    EXPECT_EQ(trial->u_norm2(static_cast<int>(i)), ref.u_norm2[i]);
    EXPECT_EQ(trial->counters(static_cast<int>(i)).solver_calls(), ref.counters[i].solver_calls);
    EXPECT_EQ(trial->steps(static_cast<int>(i)), e.checkpoints()[i]);
  }
  EXPECT_EQ(trial->summary().digest(), absl::StrFormat("%016x", ref.digest));

  // Compare: paired over all 24 trials; the sign agrees with the medians of the differences.
  v1::CompareRequest creq;
  creq.set_job(job.name());
  creq.set_algorithm_a("alice");
  creq.set_algorithm_b("optimal");
  absl::StatusOr<v1::CompareResponse> cmp = client_->Compare(creq);
  ASSERT_TRUE(cmp.ok()) << cmp.status();
  EXPECT_EQ(cmp->pairs(), 24);
  EXPECT_EQ(cmp->at(), 150);
  std::vector<double> d;
  for (int t = 0; t < 24; ++t) {
    const TrialResult& ra = results[t];
    const TrialResult& rb = results[24 + t];
    const size_t last_i = e.checkpoints().size() - 1;
    d.push_back((ra.cum_cost[last_i] - ra.cum_comparator_cost[last_i]) -
                (rb.cum_cost[last_i] - rb.cum_comparator_cost[last_i]));
  }
  ExpectQuantileEq(Type7(d, 0.5), cmp->median_difference(), "median paired difference");
  EXPECT_LE(cmp->ci_lo(), cmp->median_difference());
  EXPECT_GE(cmp->ci_hi(), cmp->median_difference());
  EXPECT_EQ(cmp->a_lower() + cmp->b_lower() + (24 - cmp->nonzero_pairs()), 24);
  EXPECT_GT(cmp->p_value(), 0.0);
  EXPECT_LE(cmp->p_value(), 1.0);
}

TEST_F(ServiceTest, IdempotentSubmitAndRequestIdReuse) {
  Start();
  const v1::ExperimentSpec spec = SmallSpec(4, 20);
  const v1::Job a = Create(spec, "retry-me");
  const v1::Job b = Create(spec, "retry-me");
  EXPECT_EQ(a.name(), b.name());
  WaitDone(a.name());
  const v1::Job c = Create(spec, "retry-me");  // after completion too
  EXPECT_EQ(a.name(), c.name());
  EXPECT_EQ(c.state(), v1::Job::SUCCEEDED);
  // A job without request_id is a new job every time.
  EXPECT_NE(Create(spec).name(), Create(spec).name());

  v1::CreateJobRequest other;
  *other.mutable_spec() = SmallSpec(4, 20, /*seed=*/99);
  other.set_request_id("retry-me");
  ExpectError(client_->CreateJob(other).status(), absl::StatusCode::kInvalidArgument,
              "REQUEST_ID_REUSED", "request_id", "reused request_id");
  other.set_request_id("bad id!");
  ExpectError(client_->CreateJob(other).status(), absl::StatusCode::kInvalidArgument,
              "INVALID_REQUEST", "request_id", "bad request_id");

  // Exactly one job carries the id.
  v1::ListJobsRequest lreq;
  lreq.set_page_size(100);
  absl::StatusOr<v1::ListJobsResponse> all = client_->ListJobs(lreq);
  ASSERT_TRUE(all.ok()) << all.status();
  int with_id = 0;
  for (const auto& j : all->jobs()) with_id += j.request_id() == "retry-me";
  EXPECT_EQ(with_id, 1);
}

TEST_F(ServiceTest, ListJobsPaginatesAndFilters) {
  Start();
  std::vector<std::string> names;
  for (int i = 0; i < 5; ++i) {
    names.push_back(
        Create(SmallSpec(2, 10, 100 + i), "", {{"team", i < 3 ? "a" : "b"}}).name());
  }
  for (const auto& n : names) WaitDone(n);

  v1::ListJobsRequest req;
  req.set_page_size(2);
  std::vector<std::string> listed;
  int pages = 0;
  for (;; ++pages) {
    absl::StatusOr<v1::ListJobsResponse> r = client_->ListJobs(req);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_LE(r->jobs_size(), 2);
    for (const auto& j : r->jobs()) {
      listed.push_back(j.name());
      EXPECT_FALSE(j.has_spec()) << "BASIC view carries no spec";
    }
    if (r->next_page_token().empty()) break;
    req.set_page_token(r->next_page_token());
    ASSERT_LT(pages, 10);
  }
  EXPECT_EQ(pages + 1, 3);
  // Newest first, each once.
  std::vector<std::string> expected(names.rbegin(), names.rend());
  EXPECT_EQ(listed, expected);

  v1::ListJobsRequest f;
  f.set_filter(R"(labels.team = "a")");
  absl::StatusOr<v1::ListJobsResponse> ra = client_->ListJobs(f);
  ASSERT_TRUE(ra.ok()) << ra.status();
  EXPECT_EQ(ra->jobs_size(), 3);
  for (const auto& j : ra->jobs()) EXPECT_EQ(j.labels().at("team"), "a");
  f.set_filter(R"(state = SUCCEEDED AND labels.team = b)");
  absl::StatusOr<v1::ListJobsResponse> rb = client_->ListJobs(f);
  ASSERT_TRUE(rb.ok()) << rb.status();
  EXPECT_EQ(rb->jobs_size(), 2);
  f.set_filter("state = RUNNING");
  absl::StatusOr<v1::ListJobsResponse> rr = client_->ListJobs(f);
  ASSERT_TRUE(rr.ok()) << rr.status();
  EXPECT_EQ(rr->jobs_size(), 0);
  f.set_view(v1::FULL);
  f.set_filter("");
  f.set_page_size(1);
  absl::StatusOr<v1::ListJobsResponse> full = client_->ListJobs(f);
  ASSERT_TRUE(full.ok()) << full.status();
  ASSERT_EQ(full->jobs_size(), 1);
  EXPECT_EQ(full->jobs(0).spec().seed(), 104u);

  // Bad filters and tokens.
  f.set_view(v1::BASIC);
  for (const char* bad : {"state = DONE", "color = red", "state =", "labels.x = \"open",
                          "state = QUEUED OR state = RUNNING", "state = QUEUED AND state = RUNNING"}) {
    f.set_filter(bad);
    ExpectError(client_->ListJobs(f).status(), absl::StatusCode::kInvalidArgument, "", "filter",
                bad);
  }
  f.set_filter("");
  f.set_page_token("garbage");
  ExpectError(client_->ListJobs(f).status(), absl::StatusCode::kInvalidArgument, "", "page_token",
              "garbled token");
  // A token is bound to its filter.
  v1::ListJobsRequest first;
  first.set_page_size(1);
  absl::StatusOr<v1::ListJobsResponse> p1 = client_->ListJobs(first);
  ASSERT_TRUE(p1.ok());
  ASSERT_FALSE(p1->next_page_token().empty());
  first.set_page_token(p1->next_page_token());
  first.set_filter("labels.team = a");
  ExpectError(client_->ListJobs(first).status(), absl::StatusCode::kInvalidArgument, "",
              "page_token", "token of another filter");
  first.set_filter("");
  first.set_page_size(-1);
  ExpectError(client_->ListJobs(first).status(), absl::StatusCode::kInvalidArgument, "",
              "page_size", "negative page_size");
}

TEST_F(ServiceTest, CancelStopsBetweenTrialsAndKeepsPartialResults) {
  ServerConfig c;
  c.threads = 1;
  c.block_size = 1;
  Start(c);
  const v1::ExperimentSpec spec = SmallSpec(/*trials=*/2000, /*horizon=*/300);
  const v1::Job job = Create(spec);
  // Wait until a few trials are stored.
  for (int i = 0; i < 600; ++i) {
    absl::StatusOr<v1::Job> j = client_->GetJob(job.name());
    ASSERT_TRUE(j.ok()) << j.status();
    if (j->progress().trials_done() >= 4) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  absl::StatusOr<v1::Job> cancelled = client_->CancelJob(job.name());
  ASSERT_TRUE(cancelled.ok()) << cancelled.status();
  EXPECT_TRUE(cancelled->cancel_requested() || cancelled->state() == v1::Job::CANCELLED);
  absl::StatusOr<v1::Job> again = client_->CancelJob(job.name());  // idempotent
  ASSERT_TRUE(again.ok()) << again.status();
  const v1::Job done = WaitDone(job.name());
  ASSERT_EQ(done.state(), v1::Job::CANCELLED);
  const int64_t stored = done.progress().trials_done();
  EXPECT_GE(stored, 4);
  EXPECT_LT(stored, 4000) << "the cancel came too late to test anything";

  // Partial results stay, and stay put.
  const std::vector<v1::TrialSummary> trials = AllTrials(job.name(), 1000);
  EXPECT_EQ(static_cast<int64_t>(trials.size()), stored);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  EXPECT_EQ(AllTrials(job.name(), 1000).size(), trials.size());
  absl::StatusOr<v1::Job> after = client_->CancelJob(job.name());
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->state(), v1::Job::CANCELLED);

  // Each stored trial is the engine's.
  absl::StatusOr<std::shared_ptr<const Experiment>> exp = Experiment::Create(spec);
  ASSERT_TRUE(exp.ok());
  for (size_t i = 0; i < trials.size(); i += std::max<size_t>(1, trials.size() / 4)) {
    const int alg = (*exp)->FindAlgorithm(trials[i].algorithm());
    ASSERT_GE(alg, 0);
    const TrialResult r = RunTrial(**exp, alg, trials[i].trial());
    EXPECT_EQ(trials[i].digest(), absl::StrFormat("%016x", r.digest));
  }

  v1::GetCurvesRequest creq;
  creq.set_job(job.name());
  creq.add_at(300);
  absl::StatusOr<v1::GetCurvesResponse> curves = client_->GetCurves(creq);
  ASSERT_TRUE(curves.ok()) << curves.status();
  EXPECT_EQ(curves->job_state(), v1::Job::CANCELLED);
  int64_t covered = 0;
  for (const auto& cv : curves->curves()) covered += cv.trials();
  EXPECT_EQ(covered, stored);
}

TEST_F(ServiceTest, ErrorPathsCarryCodeReasonAndField) {
  ServerConfig c;
  c.max_trial_steps_per_job = 1'000'000;
  Start(c);
  const v1::Job job = Create(SmallSpec(4, 30));
  WaitDone(job.name());

  ExpectError(client_->GetJob("jobs/job-0000000000000000").status(), absl::StatusCode::kNotFound,
              "JOB_NOT_FOUND", "", "unknown job");
  ExpectError(client_->GetJob("no such/name!").status(), absl::StatusCode::kInvalidArgument,
              "INVALID_REQUEST", "name", "bad name");
  ExpectError(client_->CancelJob("jobs/job-0000000000000000").status(),
              absl::StatusCode::kNotFound, "JOB_NOT_FOUND", "", "cancel unknown job");
  ExpectError(client_->WaitJob("", absl::Seconds(1)).status(), absl::StatusCode::kInvalidArgument,
              "", "name", "empty name");

  // CreateJob.
  ExpectError(client_->CreateJob(v1::CreateJobRequest()).status(),
              absl::StatusCode::kInvalidArgument, "INVALID_SPEC", "spec", "no spec");
  {
    v1::CreateJobRequest req;
    *req.mutable_spec() = SmallSpec(4, 30);
    req.mutable_spec()->mutable_system()->mutable_a()->set_cols(2);
    ExpectError(client_->CreateJob(req).status(), absl::StatusCode::kInvalidArgument,
                "INVALID_SPEC", "spec.system", "A of the wrong shape");
  }
  {
    v1::CreateJobRequest req;
    *req.mutable_spec() = SmallSpec(1000, 1000);
    absl::Status s = client_->CreateJob(req).status();
    ExpectError(s, absl::StatusCode::kResourceExhausted, "LIMIT_EXCEEDED", "", "trial-steps");
    EXPECT_TRUE(absl::StrContains(s.message(), "1000000")) << s;
    EXPECT_TRUE(absl::StrContains(s.message(), "max_trial_steps_per_job")) << s;
  }
  {
    v1::CreateJobRequest req;
    *req.mutable_spec() = SmallSpec(4, 30);
    (*req.mutable_labels())["Bad Key"] = "x";
    ExpectError(client_->CreateJob(req).status(), absl::StatusCode::kInvalidArgument,
                "INVALID_REQUEST", "labels", "bad label key");
  }
  {
    v1::CreateJobRequest req;
    req.mutable_spec_text()->set_text(
        absl::StrCat(SmallSpecToml(4, 30), "\n[disturbance]\nkind = \"EXPLICIT\"\n"));
    ExpectError(client_->CreateJob(req).status(), absl::StatusCode::kInvalidArgument, "",
                "spec_text", "duplicate TOML table");
    // The server never opens a file a request names, however the key is spelt (/dev/zero
    // would never end).
    for (const char* text :
         {"horizon = 10\n[disturbance]\nkind = \"EXPLICIT\"\ncsv_path = \"/dev/zero\"\n",
          "horizon = 10\n[disturbance]\n\"csv\\u005Fpath\" = \"/dev/zero\"\n"}) {
      req.mutable_spec_text()->set_text(text);
      ExpectError(client_->CreateJob(req).status(), absl::StatusCode::kInvalidArgument,
                  "INVALID_SPEC", "spec_text.disturbance.csv_path", text);
    }
    req.mutable_spec_text()->set_format(v1::SpecText::JSON);
    req.mutable_spec_text()->set_text(
        R"({"horizon": 10, "disturbance": {"kind": "EXPLICIT", "csv\u005fpath": "/dev/zero"}})");
    ExpectError(client_->CreateJob(req).status(), absl::StatusCode::kInvalidArgument,
                "INVALID_SPEC", "spec_text.disturbance.csv_path", "escaped JSON key");
  }
  {
    v1::CreateJobRequest req;
    *req.mutable_spec() = SmallSpec(4, 30);
    req.set_validate_only(true);
    absl::StatusOr<v1::Job> v = client_->CreateJob(req);
    ASSERT_TRUE(v.ok()) << v.status();
    EXPECT_TRUE(v->name().empty()) << "validate_only stores nothing";
  }

  // Results.
  auto curves = [&](auto mutate) {
    v1::GetCurvesRequest req;
    req.set_job(job.name());
    mutate(req);
    return client_->GetCurves(req).status();
  };
  ExpectError(curves([](v1::GetCurvesRequest& r) { r.add_quantiles(1.5); }),
              absl::StatusCode::kInvalidArgument, "INVALID_REQUEST", "quantiles[0]", "quantile");
  ExpectError(curves([](v1::GetCurvesRequest& r) { r.add_quantiles(std::nan("")); }),
              absl::StatusCode::kInvalidArgument, "", "quantiles[0]", "NaN quantile");
  ExpectError(curves([](v1::GetCurvesRequest& r) { r.add_at(31); }),
              absl::StatusCode::kInvalidArgument, "", "at[0]", "not a checkpoint");
  ExpectError(curves([](v1::GetCurvesRequest& r) { r.set_ci_level(1.5); }),
              absl::StatusCode::kInvalidArgument, "", "ci_level", "ci_level");
  ExpectError(curves([](v1::GetCurvesRequest& r) { r.add_algorithms("nobody"); }),
              absl::StatusCode::kNotFound, "NOT_FOUND", "algorithms[0]", "unknown algorithm");
  ExpectError(curves([](v1::GetCurvesRequest& r) { r.set_metric(static_cast<v1::Metric>(42)); }),
              absl::StatusCode::kInvalidArgument, "", "metric", "unknown metric");
  ExpectError(curves([](v1::GetCurvesRequest& r) { r.set_job("jobs/job-0000000000000000"); }),
              absl::StatusCode::kNotFound, "JOB_NOT_FOUND", "", "curves of an unknown job");

  v1::CompareRequest cmp;
  cmp.set_job(job.name());
  cmp.set_algorithm_a("alice");
  cmp.set_algorithm_b("alice");
  ExpectError(client_->Compare(cmp).status(), absl::StatusCode::kInvalidArgument, "",
              "algorithm_b", "compare with itself");
  cmp.set_algorithm_b("optimal");
  cmp.set_at(31);
  ExpectError(client_->Compare(cmp).status(), absl::StatusCode::kInvalidArgument, "", "at",
              "compare at a non-checkpoint");
  cmp.set_at(0);
  cmp.set_resamples(-3);
  ExpectError(client_->Compare(cmp).status(), absl::StatusCode::kInvalidArgument, "",
              "resamples", "negative resamples");

  v1::GetTrialRequest tr;
  tr.set_job(job.name());
  tr.set_algorithm("alice");
  tr.set_trial(4);
  ExpectError(client_->GetTrial(tr).status(), absl::StatusCode::kInvalidArgument, "", "trial",
              "trial out of range");
  tr.set_trial(0);
  tr.set_algorithm("bob");
  ExpectError(client_->GetTrial(tr).status(), absl::StatusCode::kNotFound, "", "algorithm",
              "unknown algorithm");
  v1::ListTrialsRequest lt;
  lt.set_job(job.name());
  lt.set_page_size(-1);
  ExpectError(client_->ListTrials(lt).status(), absl::StatusCode::kInvalidArgument, "",
              "page_size", "negative page size");
  lt.set_page_size(1);
  lt.set_page_token("not-a-token");
  ExpectError(client_->ListTrials(lt).status(), absl::StatusCode::kInvalidArgument, "",
              "page_token", "garbled trial token");

  // Admin.
  ExpectError(client_->Backup(dir_.File("backup.db")).status(),
              absl::StatusCode::kInvalidArgument, "", "destination",
              "a path, not a name in the backup directory");
  absl::StatusOr<v1::BackupResponse> b = client_->Backup("backup.db");
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(b->destination(), (dir_.path() / "backups" / "backup.db").string());
  EXPECT_GT(b->bytes(), 0);
  ExpectError(client_->Backup("backup.db").status(), absl::StatusCode::kAlreadyExists, "",
              "destination", "backup over a file");
  absl::StatusOr<v1::CheckResponse> chk = client_->Check();
  ASSERT_TRUE(chk.ok()) << chk.status();
  EXPECT_TRUE(chk->ok());

  // A time-varying A has no J*: regret_avg is refused, regret_path works.
  {
    v1::ExperimentSpec drift = SmallSpec(2, 20);
    auto* sched = drift.mutable_system()->mutable_schedule();
    sched->set_kind(v1::Schedule::DRIFT);
    auto* D = sched->mutable_d();
    D->set_rows(3);
    D->set_cols(3);
    for (int i = 0; i < 9; ++i) D->add_data(i == 0 ? 0.001 : 0.0);
    const v1::Job dj = Create(drift);
    ASSERT_FALSE(dj.name().empty());
    WaitDone(dj.name());
    v1::GetCurvesRequest req;
    req.set_job(dj.name());
    req.set_metric(v1::REGRET_AVG);
    ExpectError(client_->GetCurves(req).status(), absl::StatusCode::kInvalidArgument, "",
                "metric", "regret_avg with drift");
    req.set_metric(v1::REGRET_PATH);
    EXPECT_TRUE(client_->GetCurves(req).ok());
  }
  // The server still serves.
  EXPECT_EQ(HealthStatus(server_->address()), 1);
}

TEST_F(ServiceTest, QueuedJobsLimit) {
  ServerConfig c;
  c.threads = 1;
  c.max_queued_jobs = 2;
  Start(c);
  const v1::Job a = Create(SmallSpec(3000, 300));
  const v1::Job b = Create(SmallSpec(3000, 300, 8));
  v1::CreateJobRequest req;
  *req.mutable_spec() = SmallSpec(2, 10);
  absl::Status s = client_->CreateJob(req).status();
  ExpectError(s, absl::StatusCode::kResourceExhausted, "LIMIT_EXCEEDED", "", "queue full");
  EXPECT_TRUE(absl::StrContains(s.message(), "max_queued_jobs")) << s;
  EXPECT_TRUE(absl::StrContains(s.message(), "2")) << s;
  ASSERT_TRUE(client_->CancelJob(a.name()).ok());
  ASSERT_TRUE(client_->CancelJob(b.name()).ok());
  WaitDone(a.name());
  WaitDone(b.name());
  EXPECT_TRUE(client_->CreateJob(req).ok()) << "room again once they ended";
}

// A cancel that arrives while the job's first task is storing RUNNING: the task used to store
// RUNNING after CancelJob had stored CANCELLED, so the job stayed RUNNING in the store for ever
// (WaitJob never saw it end, a restart resumed it; QueuedJobsLimit hung on it now and then).
// The fault-injection hook holds the task at that point while the cancel goes through.
std::atomic<int> g_hook_calls{0};
std::atomic<bool> g_hook_armed{false};
void HoldRunningWrite(const std::string&) {
  g_hook_calls.fetch_add(1);
  if (!g_hook_armed.load()) return;
  // Long enough for the test's CancelJob to store CANCELLED on a loaded machine; the cancel
  // waits for the task (the fix) or not (the bug), the test passes or fails on the state.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
}

TEST_F(ServiceTest, CancelWhileTheFirstTaskStoresRunningStaysCancelled) {
  ServerConfig c;
  c.threads = 1;
  Start(c);
  g_hook_calls = 0;
  JobManager::SetRunningWriteHookForTesting(&HoldRunningWrite);
  g_hook_armed = true;
  const v1::Job j = Create(SmallSpec(400, 300, 201));
  ASSERT_FALSE(j.name().empty());
  for (int i = 0; i < 2000 && g_hook_calls.load() == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  ASSERT_EQ(g_hook_calls.load(), 1) << "the task never reached the RUNNING write";
  ASSERT_TRUE(client_->CancelJob(j.name()).ok());
  absl::StatusOr<v1::Job> end = client_->WaitJob(j.name(), absl::Seconds(10));
  g_hook_armed = false;
  ASSERT_TRUE(end.ok()) << end.status();
  EXPECT_EQ(end->state(), v1::Job::CANCELLED);
  // What the store holds survives a restart: the job does not resume.
  Stop();
  JobManager::SetRunningWriteHookForTesting(nullptr);
  Start(c);
  absl::StatusOr<v1::Job> after = client_->GetJob(j.name());
  ASSERT_TRUE(after.ok()) << after.status();
  EXPECT_EQ(after->state(), v1::Job::CANCELLED);
  EXPECT_LT(after->progress().trials_done(), after->progress().trials_total());
}

// GetCurves of a job that just SUCCEEDED is served from the results its tasks stored, kept in
// memory (JobManager::FinishedResults); after a restart the same queries read the store. Both
// answers must be the same message, bit for bit. SubmitWatchAndCurvesEqualTheEngine checks the
// kept path against quantiles computed from the engine directly.
std::vector<v1::GetCurvesRequest> CurveQueries(const std::string& job) {
  std::vector<v1::GetCurvesRequest> out;
  for (v1::Metric m : {v1::REGRET_PATH, v1::REGRET_AVG, v1::STATE_NORM2, v1::INPUT_NORM2}) {
    v1::GetCurvesRequest all;  // every algorithm, every checkpoint
    all.set_job(job);
    all.set_metric(m);
    for (double q : {0.1, 0.5, 0.9}) all.add_quantiles(q);
    out.push_back(all);
    v1::GetCurvesRequest some = all;  // the second algorithm, then the first, at three steps
    some.add_algorithms("optimal");
    some.add_algorithms("alice");
    for (int64_t k : {1, 77, 150}) some.add_at(k);
    out.push_back(some);
  }
  return out;
}

TEST_F(ServiceTest, CurvesOfAJobJustFinishedComeFromMemoryAndEqualTheStore) {
  Start();
  const v1::Job job = Create(SmallSpec(24, 150));
  EXPECT_EQ(WaitDone(job.name()).state(), v1::Job::SUCCEEDED);
  std::vector<v1::GetCurvesResponse> kept;
  for (const v1::GetCurvesRequest& req : CurveQueries(job.name())) {
    absl::StatusOr<v1::GetCurvesResponse> r = client_->GetCurves(req);
    ASSERT_TRUE(r.ok()) << r.status();
    kept.push_back(*r);
  }
  EXPECT_EQ(server_->jobs()->finished_results_hits(), static_cast<int64_t>(kept.size()));
  // What is kept is what is stored: the same trials in the store's order, bit for bit.
  const std::string id = job.name().substr(job.name().find('/') + 1);
  std::shared_ptr<const std::vector<TrialResult>> mem = server_->jobs()->FinishedResults(id);
  absl::StatusOr<std::vector<TrialResult>> stored = server_->store()->LoadResults(id);
  ASSERT_NE(mem, nullptr);
  ASSERT_TRUE(stored.ok()) << stored.status();
  ASSERT_EQ(mem->size(), stored->size());
  for (size_t t = 0; t < mem->size(); ++t) {
    EXPECT_EQ((*mem)[t].algorithm, (*stored)[t].algorithm) << t;
    EXPECT_EQ((*mem)[t].trial, (*stored)[t].trial) << t;
    EXPECT_EQ(ComputeDigest((*mem)[t]), ComputeDigest((*stored)[t])) << t;  // every bit
  }
  Stop();
  Start();  // a new process would start with nothing kept
  size_t i = 0;
  for (const v1::GetCurvesRequest& req : CurveQueries(job.name())) {
    absl::StatusOr<v1::GetCurvesResponse> r = client_->GetCurves(req);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(kept[i], *r))
        << "query " << i << ": kept\n" << kept[i].ShortDebugString() << "\nstore\n"
        << r->ShortDebugString();
    ++i;
  }
  EXPECT_EQ(server_->jobs()->finished_results_hits(), 0) << "read from memory after a restart";
}

// Not kept: results_cache_mb = 0, and a job larger than the cache (200 trials x 300
// checkpoints, ~5 MB of series, against 1 MiB). Their queries read the store.
TEST_F(ServiceTest, ResultsLargerThanTheCacheOrWithItOffAreReadFromTheStore) {
  for (int64_t mb : {0, 1}) {
    ServerConfig c;
    c.results_cache_mb = mb;
    Start(c);
    const v1::Job job = Create(SmallSpec(100, 300, 40 + static_cast<uint64_t>(mb)));
    EXPECT_EQ(WaitDone(job.name()).state(), v1::Job::SUCCEEDED);
    v1::GetCurvesRequest req;
    req.set_job(job.name());
    absl::StatusOr<v1::GetCurvesResponse> r = client_->GetCurves(req);
    ASSERT_TRUE(r.ok()) << r.status();
    ASSERT_EQ(r->curves_size(), 2);
    EXPECT_EQ(r->curves(0).trials(), 100);
    EXPECT_EQ(server_->jobs()->finished_results_hits(), 0) << "results_cache_mb = " << mb;
    Stop();
  }
}

// The finished jobs' results share one budget, least recently used out first: with room for
// one of two jobs, the newer one is answered from memory and the older one from the store, with
// the same answer a server that keeps nothing gives.
TEST_F(ServiceTest, TheResultsCacheKeepsTheNewestJobsWithinItsBudget) {
  // 20 trials x 200 checkpoints x 2 algorithms: about 0.7 MiB of TrialResults per job.
  const v1::ExperimentSpec older_spec = SmallSpec(20, 200, 51);
  const v1::ExperimentSpec newer_spec = SmallSpec(20, 200, 52);
  ServerConfig c;
  c.results_cache_mb = 1;
  Start(c);
  const v1::Job older = Create(older_spec);
  ASSERT_EQ(WaitDone(older.name()).state(), v1::Job::SUCCEEDED);
  const v1::Job newer = Create(newer_spec);
  ASSERT_EQ(WaitDone(newer.name()).state(), v1::Job::SUCCEEDED);
  auto curves = [&](const v1::Job& job) {
    v1::GetCurvesRequest req;
    req.set_job(job.name());
    absl::StatusOr<v1::GetCurvesResponse> r = client_->GetCurves(req);
    EXPECT_TRUE(r.ok()) << r.status();
    return r.ok() ? r->SerializeAsString() : std::string();
  };
  const int64_t hits = server_->jobs()->finished_results_hits();
  const std::string newer_curves = curves(newer);
  EXPECT_EQ(server_->jobs()->finished_results_hits(), hits + 1) << "the newer job: from memory";
  const std::string older_curves = curves(older);
  EXPECT_EQ(server_->jobs()->finished_results_hits(), hits + 1) << "the older job: evicted";
  Stop();

  // A restarted server on the same file keeps nothing of either: every answer from the store.
  Start(c);
  EXPECT_EQ(curves(newer), newer_curves);
  EXPECT_EQ(curves(older), older_curves);
  EXPECT_EQ(server_->jobs()->finished_results_hits(), 0);
  Stop();
}

// The end of a job reaches WatchJob's stream at once, not watch_interval_ms after the previous
// message: the rate limit used to hold the terminal message back by up to the interval (200 ms
// by default), the last thing `alicebench run` waits for before it prints. The first task is
// held at its RUNNING write until the stream's first (non-terminal) message has arrived.
std::atomic<bool> g_hold_first_task{false};
void HoldFirstTask(const std::string&) {
  for (int i = 0; i < 10000 && g_hold_first_task.load(); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
}

TEST_F(ServiceTest, WatchSendsTheEndAtOnceWhateverTheInterval) {
  ServerConfig c;
  c.watch_interval_ms = 20000;
  Start(c);
  g_hold_first_task = true;
  JobManager::SetRunningWriteHookForTesting(&HoldFirstTask);
  const v1::Job j = Create(SmallSpec(4, 20));
  ASSERT_FALSE(j.name().empty());
  int messages = 0;
  std::chrono::steady_clock::time_point released;
  absl::StatusOr<v1::JobProgress> last =
      client_->WatchJob(j.name(), [&](const v1::JobProgress& p) {
        if (messages++ == 0) {
          EXPECT_FALSE(Terminal(p.state())) << "the job ended before the first message";
          released = std::chrono::steady_clock::now();
          g_hold_first_task = false;
        }
      });
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - released).count();
  g_hold_first_task = false;
  JobManager::SetRunningWriteHookForTesting(nullptr);
  ASSERT_TRUE(last.ok()) << last.status();
  EXPECT_EQ(last->state(), v1::Job::SUCCEEDED);
  EXPECT_EQ(messages, 2) << "the first look, then the end";
  // A tiny job ends in milliseconds; the bug waits the whole 20 s interval.
  EXPECT_LT(secs, 10.0) << "the terminal message waited for watch_interval_ms";
}

// Graceful shutdown with a job running, then a restart that resumes it to exactly the trials
// an uninterrupted run has.
TEST_F(ServiceTest, ShutdownWhileRunningThenResumeGivesTheUninterruptedTrials) {
  ServerConfig c;
  c.threads = 1;
  c.block_size = 2;
  Start(c);
  EXPECT_EQ(HealthStatus(server_->address()), 1);
  const v1::ExperimentSpec spec = SmallSpec(1500, 300);
  const v1::Job job = Create(spec);
  for (int i = 0; i < 600; ++i) {
    absl::StatusOr<v1::Job> j = client_->GetJob(job.name());
    ASSERT_TRUE(j.ok());
    if (j->progress().trials_done() >= 6) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::atomic<bool> watch_ended{false};
  absl::Status watch_status;
  std::thread watcher([&] {
    watch_status = client_->WatchJob(job.name(), nullptr).status();
    watch_ended = true;
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const auto t0 = std::chrono::steady_clock::now();
  server_->Shutdown(absl::Seconds(2));
  const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  watcher.join();
  EXPECT_LT(secs, 10.0) << "shutdown is bounded by the grace period plus one trial";
  EXPECT_TRUE(watch_ended);
  EXPECT_EQ(watch_status.code(), absl::StatusCode::kUnavailable) << watch_status;
  server_.reset();

  // Restart on the same file: the job resumes and ends with the engine's trials.
  Start(c);
  const v1::Job done = WaitDone(job.name());
  ASSERT_EQ(done.state(), v1::Job::SUCCEEDED);
  const std::vector<v1::TrialSummary> trials = AllTrials(job.name(), 1000);
  ASSERT_EQ(trials.size(), 3000u);
  absl::StatusOr<std::shared_ptr<const Experiment>> exp = Experiment::Create(spec);
  ASSERT_TRUE(exp.ok());
  RunOptions opts;
  opts.threads = 2;
  const std::vector<TrialResult> ref = RunExperiment(**exp, opts);
  std::map<std::pair<std::string, int64_t>, std::string> stored;
  for (const auto& t : trials) stored[{t.algorithm(), t.trial()}] = t.digest();
  ASSERT_EQ(stored.size(), 3000u);
  for (const TrialResult& r : ref) {
    const auto key = std::make_pair((*exp)->algorithms()[r.algorithm].label, r.trial);
    EXPECT_EQ(stored[key], absl::StrFormat("%016x", r.digest));
  }
}

// A resumed job whose algorithms miss different trials (a block_size changed between runs, say):
// each algorithm's missing blocks become its tasks, the blocks that coincide share their draws
// (SharedBlocks), and the job ends with exactly the engine's trials. Rows are deleted behind
// the server's back, with the sqlite3 shell, to make the sets differ.
TEST_F(ServiceTest, ResumeWithDifferentMissingTrialsPerAlgorithmGivesTheEngineTrials) {
  ServerConfig c;
  c.block_size = 4;
  Start(c);
  const v1::ExperimentSpec spec = SmallSpec(24, 100);
  const v1::Job job = Create(spec);
  ASSERT_EQ(WaitDone(job.name()).state(), v1::Job::SUCCEEDED);
  Stop();
  const std::string sql =
      // Both miss [5, 7): one shared block for both. Then [20, 21) of algorithm 0 and [11, 12),
      // [23, 24) of algorithm 1: a block each.
      "DELETE FROM results WHERE (algorithm = 0 AND trial IN (5, 6, 20)) OR "
      "(algorithm = 1 AND trial IN (5, 6, 11, 23)); "
      "UPDATE jobs SET state = 'RUNNING';";
  ASSERT_EQ(std::system(absl::StrCat("sqlite3 ", config_.db, " \"", sql, "\"").c_str()), 0);
  Start(c);
  ASSERT_EQ(WaitDone(job.name()).state(), v1::Job::SUCCEEDED);
  const std::vector<v1::TrialSummary> trials = AllTrials(job.name(), 1000);
  ASSERT_EQ(trials.size(), 48u);
  absl::StatusOr<std::shared_ptr<const Experiment>> exp = Experiment::Create(spec);
  ASSERT_TRUE(exp.ok());
  std::map<std::pair<std::string, int64_t>, std::string> stored;
  for (const auto& t : trials) stored[{t.algorithm(), t.trial()}] = t.digest();
  ASSERT_EQ(stored.size(), 48u);
  for (const TrialResult& r : RunExperiment(**exp)) {
    const auto key = std::make_pair((*exp)->algorithms()[r.algorithm].label, r.trial);
    EXPECT_EQ(stored[key], absl::StrFormat("%016x", r.digest)) << key.first << " " << key.second;
  }
  absl::StatusOr<v1::Job> j = client_->GetJob(job.name());
  ASSERT_TRUE(j.ok());
  EXPECT_EQ(j->progress().trials_done(), 48);
  EXPECT_FALSE(j->nondeterministic());
}

TEST_F(ServiceTest, TwentyConcurrentClientsWhileAJobRuns) {
  ServerConfig c;
  c.threads = 1;
  Start(c);
  // Three checkpoints: the test is about the server staying responsive while trials run, not
  // about decoding long series (bench/service_bench measures GetCurves on a large job).
  v1::ExperimentSpec spec = SmallSpec(4000, 300);
  for (int64_t k : {100, 200, 300}) spec.mutable_checkpoints()->add_steps(k);
  const v1::Job job = Create(spec);
  constexpr int kClients = 20;
  constexpr int kCallsPerClient = 30;  // bounded: the test never waits on the job itself
  std::atomic<int> errors{0};
  std::atomic<int> calls{0};
  std::vector<double> worst(kClients, 0.0);
  std::mutex kind_mu;
  double worst_kind[4] = {0, 0, 0, 0};
  std::vector<std::thread> threads;
  for (int i = 0; i < kClients; ++i) {
    threads.emplace_back([&, i] {
      auto client = ServiceClient::Connect(server_->address(), absl::Seconds(10));
      for (int k = 0; k < kCallsPerClient; ++k) {
        const auto t0 = std::chrono::steady_clock::now();
        absl::Status s;
        switch ((i + k) % 4) {
          case 0: s = client->GetJob(job.name()).status(); break;
          case 1: {
            v1::ListTrialsRequest r;
            r.set_job(job.name());
            r.set_page_size(50);
            s = client->ListTrials(r).status();
            break;
          }
          case 2: {
            v1::GetCurvesRequest r;
            r.set_job(job.name());
            r.add_at(300);
            s = client->GetCurves(r).status();
            break;
          }
          default: {
            v1::ListJobsRequest r;
            s = client->ListJobs(r).status();
            break;
          }
        }
        const double dt =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        worst[i] = std::max(worst[i], dt);
        {
          std::lock_guard<std::mutex> lock(kind_mu);
          worst_kind[(i + k) % 4] = std::max(worst_kind[(i + k) % 4], dt);
        }
        ++calls;
        if (!s.ok()) {
          ++errors;
          ADD_FAILURE() << "client " << i << ": " << s;
        }
        std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
    });
  }
  for (auto& t : threads) t.join();
  // The job ran the whole time (else the test measured an idle server).
  absl::StatusOr<v1::Job> during = client_->GetJob(job.name());
  ASSERT_TRUE(during.ok());
  EXPECT_EQ(during->state(), v1::Job::RUNNING);
  EXPECT_GT(during->progress().trials_done(), 0);
  EXPECT_EQ(errors.load(), 0);
  EXPECT_EQ(calls.load(), kClients * kCallsPerClient);
  const double max_latency = *std::max_element(worst.begin(), worst.end());
  // Generous for a 2-core machine shared with compilers (typically 0.05-0.2 s here); a gRPC
  // thread pool starved by the trial threads would take as long as the job (tens of seconds).
  EXPECT_LT(max_latency, 2.0);
  std::printf("20 clients x %d calls: worst latency %.3f s (GetJob %.3f, ListTrials %.3f, "
              "GetCurves %.3f, ListJobs %.3f)\n",
              kCallsPerClient, max_latency, worst_kind[0], worst_kind[1], worst_kind[2],
              worst_kind[3]);
  ASSERT_TRUE(client_->CancelJob(job.name()).ok());
}

// GetJob with view REPORT carries what a report prints beside the numbers, as the engine
// derives it (the client labels curves from it alone); BASIC and FULL leave it out.
TEST_F(ServiceTest, ReportViewCarriesTheExperimentsLabels) {
  Start();
  v1::ExperimentSpec spec = SmallSpec(/*trials=*/3, /*horizon=*/40);
  spec.set_description("what the JSON report repeats");
  const v1::Job job = Create(spec);
  ASSERT_FALSE(job.name().empty());
  absl::StatusOr<std::shared_ptr<const Experiment>> exp = Experiment::Create(spec);
  ASSERT_TRUE(exp.ok()) << exp.status();
  const Experiment& e = **exp;

  absl::StatusOr<v1::Job> j = client_->GetJob(job.name(), v1::REPORT);
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_FALSE(j->has_spec()) << "REPORT is BASIC plus the report, not the spec";
  ASSERT_TRUE(j->has_report());
  const v1::ReportInfo& r = j->report();
  EXPECT_EQ(r.name(), spec.name());
  EXPECT_EQ(r.description(), spec.description());
  EXPECT_EQ(r.horizon(), e.horizon());
  EXPECT_EQ(r.trials(), e.trials());
  EXPECT_EQ(r.seed(), e.seed());
  EXPECT_EQ(r.n(), e.n());
  EXPECT_EQ(r.m(), e.m());
  EXPECT_EQ(r.convention(),
            e.convention() == Convention::kAlice ? v1::Cost::ALICE : v1::Cost::DEAN);
  EXPECT_EQ(std::vector<int64_t>(r.checkpoints().begin(), r.checkpoints().end()), e.checkpoints());
  ASSERT_EQ(r.algorithms_size(), static_cast<int>(e.algorithms().size()));
  for (int a = 0; a < r.algorithms_size(); ++a) {
    const v1::AlgorithmReportInfo& got = r.algorithms(a);
    EXPECT_EQ(got.label(), e.algorithms()[a].label);
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(got.contract(),
                                                                   e.algorithms()[a].contract))
        << got.label();
    EXPECT_EQ(got.time_varying(), e.dynamics_of(a).time_varying());
    if (!got.time_varying()) {
      EXPECT_EQ(got.j_star(), e.dynamics_of(a).J_star()) << got.label();  // bit for bit
    }
    EXPECT_EQ(got.own_schedule(), e.algorithms()[a].dynamics != 0);
  }
  for (v1::JobView view : {v1::BASIC, v1::FULL}) {
    absl::StatusOr<v1::Job> other = client_->GetJob(job.name(), view);
    ASSERT_TRUE(other.ok()) << other.status();
    EXPECT_FALSE(other->has_report()) << v1::JobView_Name(view);
  }
  ExpectError(client_->GetJob("jobs/job-0000000000000000", v1::REPORT).status(),
              absl::StatusCode::kNotFound, "JOB_NOT_FOUND", "", "REPORT of no job");
  WaitDone(job.name());
}

}  // namespace
}  // namespace alicebench
