#include "server/store.h"

#include <fcntl.h>
#include <signal.h>
#include <sqlite3.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <future>
#include <map>
#include <random>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "gmock/gmock.h"
#include "gtest/gtest.h"
#include "server/trial_codec.h"
#include "tests/server/store_testing.h"
#include "tests/server/trial_testing.h"
#include "worker/common/field_error.h"
#include "worker/experiment/experiment.h"
#include "worker/model/spec_io.h"
#include "worker/runner/runner.h"

namespace alicebench {
namespace {

namespace fs = std::filesystem;
using testing::BitDiff;
using ::testing::HasSubstr;
using testing::MakeDivergedTrial;
using testing::MakeTrial;
using testing::RewriteAsVersion4;

constexpr int kCheckpoints = 50;  // small series keep the suite fast; the codec test covers 1000

class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "store_test.XXXXXX").string();
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    path_ = (fs::path(dir_) / "alicebench.db").string();
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  std::unique_ptr<Store> OpenOrDie(const std::string& path, StoreOptions opts = {}) {
    absl::StatusOr<std::unique_ptr<Store>> s = Store::Open(path, opts);
    EXPECT_TRUE(s.ok()) << s.status();
    return s.ok() ? *std::move(s) : nullptr;
  }

  static JobRecord NewJob(const std::string& name, std::vector<std::string> labels = {},
                          const std::string& request_id = "", uint64_t spec_hash = 1) {
    JobRecord j;
    j.name = name;
    j.labels = std::move(labels);
    j.request_id = request_id;
    j.spec_bytes = std::string("spec\0bytes of ", 14) + name;  // embedded NUL: it is a BLOB
    j.spec_hash = spec_hash;
    j.code_version = "0.1.0+gtest";
    j.trials_total = 40;
    return j;
  }

  static std::vector<TrialResult> Trials(int algorithm, int64_t first, int64_t count,
                                         uint64_t salt = 0) {
    std::vector<TrialResult> out;
    for (int64_t t = first; t < first + count; ++t)
      out.push_back(MakeTrial(algorithm, t, kCheckpoints, salt));
    return out;
  }

  std::string dir_, path_;
};

TEST_F(StoreTest, CreateAndGetJobKeepEveryField) {
  auto store = OpenOrDie(path_);
  ASSERT_NE(store, nullptr);
  JobRecord in = NewJob("exp1", {"paper", "alice-exp1"});
  in.spec_hash = 0xfedcba9876543210ULL;  // top bit set: stored as a negative INTEGER
  absl::StatusOr<JobRecord> created = store->CreateJob(in);
  ASSERT_TRUE(created.ok()) << created.status();
  EXPECT_THAT(created->id, ::testing::StartsWith("job-"));
  EXPECT_GT(created->create_time_ms, 0);
  EXPECT_EQ(created->state, JobState::kQueued);

  absl::StatusOr<JobRecord> got = store->GetJob(created->id);
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->id, created->id);
  EXPECT_EQ(got->name, "exp1");
  EXPECT_EQ(got->labels, (std::vector<std::string>{"paper", "alice-exp1"}));
  EXPECT_EQ(got->spec_bytes, in.spec_bytes);
  EXPECT_EQ(got->spec_hash, 0xfedcba9876543210ULL);
  EXPECT_EQ(got->code_version, "0.1.0+gtest");
  EXPECT_EQ(got->trials_total, 40);
  EXPECT_EQ(got->create_time_ms, created->create_time_ms);
  EXPECT_FALSE(got->nondeterministic);

  EXPECT_EQ(store->GetJob("job-nope").status().code(), absl::StatusCode::kNotFound);
  JobRecord dup = NewJob("again");
  dup.id = created->id;
  EXPECT_EQ(store->CreateJob(dup).status().code(), absl::StatusCode::kAlreadyExists);
}

TEST_F(StoreTest, CreateRejectsBadLabelsAndStatesNamingTheField) {
  auto store = OpenOrDie(path_);
  absl::StatusOr<JobRecord> r = store->CreateJob(NewJob("x", {"ok", "a,b"}));
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(r.status().message()), HasSubstr("labels[1]"));
  EXPECT_EQ(store->CreateJob(NewJob("x", {""})).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(
      store->CreateJob(NewJob("x", {std::string(kMaxStoredLabelBytes + 1, 'a')})).status().code(),
      absl::StatusCode::kInvalidArgument);
  JobRecord bad = NewJob("x");
  bad.state = static_cast<JobState>(17);  // not a state
  r = store->CreateJob(bad);
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(r.status().message()), HasSubstr("state"));
}

TEST_F(StoreTest, CreateIsIdempotentOnRequestId) {
  auto store = OpenOrDie(path_);
  absl::StatusOr<JobRecord> a = store->CreateJob(NewJob("first", {}, "req-1", 77));
  ASSERT_TRUE(a.ok()) << a.status();
  absl::StatusOr<JobRecord> b = store->CreateJob(NewJob("retry", {}, "req-1", 77));
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(b->id, a->id);
  EXPECT_EQ(b->name, "first");  // the existing row, unchanged
  absl::StatusOr<JobPage> all = store->ListJobs(std::nullopt, "", 0, "");
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->jobs.size(), 1u);

  absl::StatusOr<JobRecord> c = store->CreateJob(NewJob("other", {}, "req-1", 78));
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(c.status().message(), "request_id: reused with a different spec");

  // Jobs without a request_id never collide with each other.
  ASSERT_TRUE(store->CreateJob(NewJob("n1")).ok());
  ASSERT_TRUE(store->CreateJob(NewJob("n2")).ok());
  EXPECT_EQ(store->ListJobs(std::nullopt, "", 0, "")->jobs.size(), 3u);
}

TEST_F(StoreTest, ConcurrentCreatesWithOneRequestIdMakeOneJob) {
  auto store = OpenOrDie(path_);
  std::vector<std::string> ids(8);
  std::vector<std::thread> threads;
  for (int i = 0; i < 8; ++i) {
    threads.emplace_back([&, i] {
      absl::StatusOr<JobRecord> j = store->CreateJob(NewJob("race", {}, "req-race", 5));
      ids[i] = j.ok() ? j->id : std::string(j.status().message());
    });
  }
  for (auto& t : threads) t.join();
  for (const std::string& id : ids) EXPECT_EQ(id, ids[0]);
  EXPECT_EQ(store->ListJobs(std::nullopt, "", 0, "")->jobs.size(), 1u);
}

TEST_F(StoreTest, ListJobsPaginatesStablyWithFilters) {
  auto store = OpenOrDie(path_);
  std::vector<std::string> ids;  // creation order
  for (int i = 0; i < 7; ++i) {
    std::vector<std::string> labels = {i % 2 == 0 ? "even" : "odd"};
    if (i % 3 == 0) labels.push_back("three");
    absl::StatusOr<JobRecord> j = store->CreateJob(NewJob(absl::StrCat("job", i), labels));
    ASSERT_TRUE(j.ok()) << j.status();
    ids.push_back(j->id);
  }
  ASSERT_TRUE(store->SetJobState(ids[1], JobState::kRunning).ok());
  ASSERT_TRUE(store->SetJobState(ids[4], JobState::kRunning).ok());

  // Pages of 3, newest first; a job created between pages does not disturb later pages.
  std::vector<std::string> seen;
  std::string token;
  int pages = 0;
  do {
    absl::StatusOr<JobPage> page = store->ListJobs(std::nullopt, "", 3, token);
    ASSERT_TRUE(page.ok()) << page.status();
    EXPECT_LE(page->jobs.size(), 3u);
    for (const JobRecord& j : page->jobs) seen.push_back(j.id);
    token = page->next_page_token;
    if (++pages == 1) {
      ASSERT_TRUE(store->CreateJob(NewJob("late")).ok());
    }
  } while (!token.empty() && pages < 10);
  EXPECT_EQ(pages, 3);
  EXPECT_EQ(seen, std::vector<std::string>(ids.rbegin(), ids.rend()));

  // Filters.
  auto names = [&](std::optional<JobState> state, const std::string& label) {
    std::vector<std::string> out;
    absl::StatusOr<JobPage> p = store->ListJobs(state, label, 100, "");
    EXPECT_TRUE(p.ok()) << p.status();
    if (p.ok())
      for (const JobRecord& j : p->jobs) out.push_back(j.name);
    return out;
  };
  EXPECT_EQ(names(JobState::kRunning, ""), (std::vector<std::string>{"job4", "job1"}));
  EXPECT_EQ(names(std::nullopt, "three"), (std::vector<std::string>{"job6", "job3", "job0"}));
  EXPECT_EQ(names(JobState::kQueued, "odd"), (std::vector<std::string>{"job5", "job3"}));
  EXPECT_EQ(names(JobState::kRunning, "three"), std::vector<std::string>{});
  EXPECT_EQ(names(std::nullopt, "nobody"), std::vector<std::string>{});

  // A filtered listing pages too, and its token only works with the same filter.
  absl::StatusOr<JobPage> p1 = store->ListJobs(std::nullopt, "even", 2, "");
  ASSERT_TRUE(p1.ok());
  ASSERT_EQ(p1->jobs.size(), 2u);
  ASSERT_FALSE(p1->next_page_token.empty());
  absl::StatusOr<JobPage> p2 = store->ListJobs(std::nullopt, "even", 2, p1->next_page_token);
  ASSERT_TRUE(p2.ok()) << p2.status();
  EXPECT_EQ(p2->jobs.size(), 2u);  // job2, job0
  EXPECT_TRUE(p2->next_page_token.empty());
  EXPECT_EQ(p2->jobs.back().name, "job0");
  absl::StatusOr<JobPage> wrong = store->ListJobs(std::nullopt, "odd", 2, p1->next_page_token);
  EXPECT_EQ(wrong.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(wrong.status().message()), HasSubstr("page_token"));

  // Bad tokens and sizes.
  for (const std::string bad : {"garbage", "AAAA", "", "%%%"}) {
    if (bad.empty()) continue;
    absl::StatusOr<JobPage> r = store->ListJobs(std::nullopt, "", 2, bad);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_THAT(std::string(r.status().message()), HasSubstr("page_token")) << bad;
  }
  std::string damaged = p1->next_page_token;
  damaged[damaged.size() / 2] = damaged[damaged.size() / 2] == 'A' ? 'B' : 'A';
  EXPECT_EQ(store->ListJobs(std::nullopt, "even", 2, damaged).status().code(),
            absl::StatusCode::kInvalidArgument);
  absl::StatusOr<JobPage> neg = store->ListJobs(std::nullopt, "", -1, "");
  EXPECT_EQ(neg.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(neg.status().message()), HasSubstr("page_size"));
  EXPECT_EQ(store->ListJobs(static_cast<JobState>(17), "", 0, "").status().code(),
            absl::StatusCode::kInvalidArgument);
  // page_size 0 is the default, huge sizes are clamped.
  EXPECT_EQ(store->ListJobs(std::nullopt, "", 0, "")->jobs.size(), 8u);
  EXPECT_EQ(store->ListJobs(std::nullopt, "", 1 << 30, "")->jobs.size(), 8u);
}

TEST_F(StoreTest, SetJobStateAndUnfinishedJobs) {
  auto store = OpenOrDie(path_);
  const std::string a = store->CreateJob(NewJob("a"))->id;
  const std::string b = store->CreateJob(NewJob("b"))->id;
  const std::string c = store->CreateJob(NewJob("c"))->id;
  ASSERT_TRUE(store->SetJobState(a, JobState::kRunning).ok());
  ASSERT_TRUE(store->SetJobState(b, JobState::kFailed, "system: (A, B) is not stabilisable").ok());
  absl::StatusOr<JobRecord> jb = store->GetJob(b);
  EXPECT_EQ(jb->state, JobState::kFailed);
  EXPECT_EQ(jb->error, "system: (A, B) is not stabilisable");
  EXPECT_GE(jb->update_time_ms, jb->create_time_ms);

  absl::StatusOr<std::vector<JobRecord>> unfinished = store->ListUnfinishedJobs();
  ASSERT_TRUE(unfinished.ok());
  ASSERT_EQ(unfinished->size(), 2u);
  EXPECT_EQ((*unfinished)[0].id, a);  // oldest first
  EXPECT_EQ((*unfinished)[1].id, c);

  EXPECT_EQ(store->SetJobState("job-missing", JobState::kRunning).code(),
            absl::StatusCode::kNotFound);
  EXPECT_EQ(store->SetJobState(a, static_cast<JobState>(17)).code(),
            absl::StatusCode::kInvalidArgument);
  ASSERT_TRUE(store->SetTrialsTotal(a, 1234).ok());
  EXPECT_EQ(store->GetJob(a)->trials_total, 1234);
  EXPECT_EQ(store->SetTrialsTotal("job-missing", 1).code(), absl::StatusCode::kNotFound);
}

TEST_F(StoreTest, ResultsRoundTripBitExact) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("r"))->id;
  std::vector<TrialResult> in = Trials(1, 0, 10);
  std::vector<TrialResult> alg0 = Trials(0, 0, 10);
  // Special doubles and a failed trial among them.
  const std::vector<double> special = testing::SpecialDoubles();
  for (size_t i = 0; i < special.size(); ++i) alg0[3].cum_cost[i] = special[i];
  alg0[3].digest = ComputeDigest(alg0[3]);
  alg0[7] = MakeDivergedTrial(0, 7, kCheckpoints, 20);
  in.insert(in.end(), alg0.begin(), alg0.end());  // out of key order on purpose
  ASSERT_TRUE(store->PutResults(job, in).get().ok());

  absl::StatusOr<std::vector<TrialResult>> all = store->LoadResults(job);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), 20u);
  for (size_t i = 0; i < 20; ++i) {
    const TrialResult& expect = i < 10 ? alg0[i] : in[i - 10];  // ordered (algorithm, trial)
    EXPECT_EQ(BitDiff((*all)[i], expect), "") << i;
  }
  absl::StatusOr<std::vector<TrialResult>> one = store->LoadResults(job, 1);
  ASSERT_TRUE(one.ok());
  ASSERT_EQ(one->size(), 10u);
  EXPECT_EQ(BitDiff((*one)[4], in[4]), "");
  EXPECT_TRUE(store->LoadResults(job, 5)->empty());
  EXPECT_EQ(store->LoadResults(job, -1).status().code(), absl::StatusCode::kInvalidArgument);
  // Only the series a curve needs, for one algorithm and for all.
  absl::StatusOr<std::vector<TrialResult>> costs =
      store->LoadResults(job, -1, kFieldCumCost | kFieldCumComparatorCost);
  ASSERT_TRUE(costs.ok()) << costs.status();
  ASSERT_EQ(costs->size(), 20u);
  for (size_t i = 0; i < 20; ++i) {
    const TrialResult& expect = i < 10 ? alg0[i] : in[i - 10];
    EXPECT_EQ((*costs)[i].algorithm, expect.algorithm);
    EXPECT_EQ((*costs)[i].trial, expect.trial);
    EXPECT_EQ(std::memcmp((*costs)[i].cum_cost.data(), expect.cum_cost.data(),
                          expect.cum_cost.size() * sizeof(double)),
              0);
    EXPECT_EQ((*costs)[i].cum_comparator_cost, expect.cum_comparator_cost);
    EXPECT_TRUE((*costs)[i].x_norm2.empty());
    EXPECT_TRUE((*costs)[i].counters.empty());
    EXPECT_EQ((*costs)[i].outcome, expect.outcome);
  }
  absl::StatusOr<std::vector<TrialResult>> norms1 = store->LoadResults(job, 1, kFieldXNorm2);
  ASSERT_TRUE(norms1.ok());
  ASSERT_EQ(norms1->size(), 10u);
  EXPECT_EQ((*norms1)[2].x_norm2, in[2].x_norm2);
  EXPECT_TRUE((*norms1)[2].cum_cost.empty());
  EXPECT_EQ(store->LoadResults("job-missing", -1, kFieldCumCost).status().code(),
            absl::StatusCode::kNotFound);

  absl::StatusOr<TrialResult> t = store->GetTrial(job, 0, 3);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(BitDiff(*t, alg0[3]), "");
  EXPECT_EQ(store->GetTrial(job, 0, 99).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->GetTrial("job-missing", 0, 0).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->LoadResults("job-missing").status().code(), absl::StatusCode::kNotFound);

  absl::StatusOr<std::map<int, int64_t>> counts = store->CountResults(job);
  ASSERT_TRUE(counts.ok());
  EXPECT_EQ(*counts, (std::map<int, int64_t>{{0, 10}, {1, 10}}));
  ASSERT_TRUE(store->PutResults(job, {MakeTrial(1, 15, kCheckpoints)}).get().ok());
  EXPECT_EQ(*store->DoneTrials(job, 1),
            (std::vector<int64_t>{0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 15}));
  EXPECT_TRUE(store->DoneTrials(job, 2)->empty());
}

TEST_F(StoreTest, ListTrialsPaginatesWithSummaries) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("t"))->id;
  std::vector<TrialResult> in = Trials(0, 0, 9);
  in[4] = MakeDivergedTrial(0, 4, kCheckpoints, 10);
  std::vector<TrialResult> alg1 = Trials(1, 0, 5);
  in.insert(in.end(), alg1.begin(), alg1.end());
  ASSERT_TRUE(store->PutResults(job, in).get().ok());

  std::vector<TrialSummary> seen;
  std::string token;
  int pages = 0;
  do {
    absl::StatusOr<TrialPage> page = store->ListTrials(job, -1, 4, token);
    ASSERT_TRUE(page.ok()) << page.status();
    seen.insert(seen.end(), page->trials.begin(), page->trials.end());
    token = page->next_page_token;
  } while (!token.empty() && ++pages < 10);
  ASSERT_EQ(seen.size(), in.size());
  for (size_t i = 0; i < in.size(); ++i) {  // `in` is already in key order
    EXPECT_EQ(seen[i].algorithm, in[i].algorithm);
    EXPECT_EQ(seen[i].trial, in[i].trial);
    EXPECT_EQ(seen[i].digest, in[i].digest);
    EXPECT_EQ(seen[i].outcome, in[i].outcome);
    EXPECT_EQ(seen[i].failure_step, in[i].failure_step);
    EXPECT_EQ(seen[i].checkpoints, kCheckpoints);
    EXPECT_EQ(seen[i].final_cost, in[i].cum_cost.back());
    EXPECT_EQ(seen[i].final_comparator_cost, in[i].cum_comparator_cost.back());
    EXPECT_EQ(seen[i].final_x_norm2, in[i].x_norm2.back());
  }
  EXPECT_EQ(seen[4].outcome, Outcome::kDiverged);
  EXPECT_EQ(seen[4].final_cost, std::numeric_limits<double>::infinity());

  absl::StatusOr<TrialPage> only1 = store->ListTrials(job, 1, 3, "");
  ASSERT_TRUE(only1.ok());
  ASSERT_EQ(only1->trials.size(), 3u);
  EXPECT_EQ(only1->trials[0].algorithm, 1);
  absl::StatusOr<TrialPage> rest = store->ListTrials(job, 1, 3, only1->next_page_token);
  ASSERT_TRUE(rest.ok());
  EXPECT_EQ(rest->trials.size(), 2u);
  EXPECT_TRUE(rest->next_page_token.empty());
  // The token is bound to the job and the algorithm filter.
  EXPECT_EQ(store->ListTrials(job, 0, 3, only1->next_page_token).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(store->ListTrials(job, 1, 3, "xyz").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(store->ListTrials(job, 1, -3, "").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(store->ListTrials("job-missing", 1, 3, "").status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(StoreTest, DuplicateDeliveryIsIdempotent) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("d"))->id;
  const std::vector<TrialResult> in = Trials(0, 0, 6);
  ASSERT_TRUE(store->PutResults(job, in).get().ok());
  ASSERT_TRUE(store->PutResults(job, in).get().ok());
  std::vector<TrialResult> twice = {in[2], in[2]};  // duplicates inside one call too
  ASSERT_TRUE(store->PutResults(job, twice).get().ok());
  EXPECT_EQ(store->CountResults(job)->at(0), 6);
  EXPECT_FALSE(store->GetJob(job)->nondeterministic);
  EXPECT_TRUE(store->ListDigestConflicts(job)->empty());
}

TEST_F(StoreTest, DifferentDigestMarksJobNondeterministic) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("nd"))->id;
  const std::string other = store->CreateJob(NewJob("other"))->id;
  const std::vector<TrialResult> in = Trials(0, 0, 4);
  ASSERT_TRUE(store->PutResults(job, in).get().ok());
  ASSERT_TRUE(store->PutResults(other, in).get().ok());
  TrialResult changed = MakeTrial(0, 2, kCheckpoints, /*salt=*/9);  // same key, other series
  ASSERT_NE(changed.digest, in[2].digest);
  ASSERT_TRUE(store->PutResults(job, {changed}).get().ok());

  EXPECT_TRUE(store->GetJob(job)->nondeterministic);
  EXPECT_FALSE(store->GetJob(other)->nondeterministic);
  EXPECT_EQ(BitDiff(*store->GetTrial(job, 0, 2), in[2]), "");  // the first result stands
  absl::StatusOr<std::vector<Store::DigestConflict>> conflicts = store->ListDigestConflicts(job);
  ASSERT_TRUE(conflicts.ok());
  ASSERT_EQ(conflicts->size(), 1u);
  EXPECT_EQ((*conflicts)[0].trial, 2);
  EXPECT_EQ((*conflicts)[0].stored_digest, in[2].digest);
  EXPECT_EQ((*conflicts)[0].new_digest, changed.digest);
}

TEST_F(StoreTest, PutResultsRejectsBadInputAndUnknownJobs) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("bad"))->id;
  std::vector<TrialResult> in = Trials(0, 0, 3);
  in[1].x_norm2[5] += 1.0;  // digest no longer matches
  absl::Status s = store->PutResults(job, in).get();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("results[1].digest"));
  in = Trials(0, 0, 3);
  in[2].u_norm2.pop_back();
  in[2].digest = ComputeDigest(in[2]);
  s = store->PutResults(job, in).get();
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr("results[2].u_norm2"));
  in = Trials(0, 0, 1);
  in[0].trial = -1;
  EXPECT_EQ(store->PutResults(job, in).get().code(), absl::StatusCode::kInvalidArgument);
  // One call is atomic: nothing of the rejected calls was stored.
  EXPECT_TRUE(store->CountResults(job)->empty());

  // An unknown job fails only its own call, even when it shares a transaction with others.
  std::vector<std::future<absl::Status>> futures;
  for (int i = 0; i < 6; ++i) {
    futures.push_back(store->PutResults(i == 3 ? "job-missing" : job, Trials(0, 10 * i, 3)));
  }
  for (int i = 0; i < 6; ++i) {
    absl::Status r = futures[i].get();
    if (i == 3) {
      EXPECT_EQ(r.code(), absl::StatusCode::kNotFound) << r;
    } else {
      EXPECT_TRUE(r.ok()) << r;
    }
  }
  EXPECT_EQ(store->CountResults(job)->at(0), 15);
  EXPECT_EQ(store->PutResults("job-missing", {}).get().code(), absl::StatusCode::kNotFound);
}

TEST_F(StoreTest, ConcurrentPutResultsFromManyThreads) {
  StoreOptions opts;
  opts.max_batch_trials = 16;       // several commits, each shared by several callers
  opts.max_queued_bytes = 64 << 10;  // and backpressure kicks in
  auto store = OpenOrDie(path_, opts);
  const std::string job = store->CreateJob(NewJob("c"))->id;
  constexpr int kThreads = 4, kCalls = 25, kPerCall = 4;
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  for (int th = 0; th < kThreads; ++th) {
    threads.emplace_back([&, th] {
      std::vector<std::future<absl::Status>> pending;
      for (int c = 0; c < kCalls; ++c) {
        const int64_t first = (int64_t{th} * kCalls + c) * kPerCall;
        pending.push_back(store->PutResults(job, Trials(th % 2, first, kPerCall)));
        // Readers run alongside the writer.
        if (c % 5 == 0 && !store->CountResults(job).ok()) ++failures;
      }
      for (auto& f : pending)
        if (!f.get().ok()) ++failures;
    });
  }
  for (auto& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
  ASSERT_TRUE(store->Flush().ok());
  absl::StatusOr<std::vector<TrialResult>> all = store->LoadResults(job);
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), static_cast<size_t>(kThreads * kCalls * kPerCall));
  for (const TrialResult& r : *all) {
    ASSERT_EQ(BitDiff(r, MakeTrial(r.algorithm, r.trial, kCheckpoints)), "") << r.trial;
  }
}

TEST_F(StoreTest, AsyncCallbackAndFlush) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("a"))->id;
  std::atomic<int> done{0};
  for (int i = 0; i < 10; ++i) {
    store->PutResultsAsync(job, Trials(0, i, 1), [&](absl::Status s) {
      if (s.ok()) ++done;
    });
  }
  ASSERT_TRUE(store->Flush().ok());
  EXPECT_EQ(done.load(), 10);  // Flush returns after every earlier callback ran
  EXPECT_EQ(store->CountResults(job)->at(0), 10);

  // Errors found before queueing reach the callback too, never inside the call.
  std::atomic<int> rejected{0};
  std::vector<TrialResult> bad = Trials(0, 50, 1);
  bad[0].digest ^= 1;
  store->PutResultsAsync(job, bad, [&](absl::Status s) {
    if (s.code() == absl::StatusCode::kInvalidArgument) ++rejected;
  });
  ASSERT_TRUE(store->Flush().ok());
  EXPECT_EQ(rejected.load(), 1);
}

// DigestCheck::kTrusted (the in-process runner, whose RunBlock computed each digest) skips the
// recomputation; every other call still verifies, so a corrupted series is refused there.
TEST_F(StoreTest, OnlyTrustedCallsSkipTheDigestCheck) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("trusted"))->id;
  std::vector<TrialResult> corrupted = Trials(0, 0, 2);
  corrupted[1].cum_cost[7] += 1.0;  // its digest no longer matches
  auto put = [&](DigestCheck check) {
    std::promise<absl::Status> p;
    store->PutResultsAsync(
        job, corrupted, [&p](absl::Status s) { p.set_value(std::move(s)); }, check);
    return p.get_future().get();
  };
  absl::Status verified = put(DigestCheck::kVerify);
  EXPECT_EQ(verified.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(verified.message()), HasSubstr("results[1].digest"));
  EXPECT_EQ(store->PutResults(job, corrupted).get().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(store->CountResults(job)->empty());
  // Trusted: stored as given (the digest the caller computed), not recomputed.
  ASSERT_TRUE(put(DigestCheck::kTrusted).ok());
  absl::StatusOr<TrialResult> back = store->GetTrial(job, 0, 1);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->digest, corrupted[1].digest);
  EXPECT_NE(ComputeDigest(*back), back->digest);
}

// A callback that takes a lock whose holder is waiting for a store write, and writes to the
// store itself: with callbacks on the writer thread this deadlocks (the test then times out).
TEST_F(StoreTest, CallbacksMayTakeLocksAndCallTheStore) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("locks"))->id;
  std::mutex mu;
  int done = 0;
  {
    std::lock_guard lk(mu);
    store->PutResultsAsync(job, Trials(0, 0, 2), [&](absl::Status s) {
      std::lock_guard l(mu);
      if (s.ok() && store->SetJobState(job, JobState::kSucceeded).ok()) ++done;
    });
    ASSERT_TRUE(store->SetJobState(job, JobState::kRunning).ok());  // while holding mu
    ASSERT_TRUE(store->PutResults(job, Trials(0, 5, 1)).get().ok());
  }
  ASSERT_TRUE(store->Flush().ok());
  std::lock_guard lk(mu);
  EXPECT_EQ(done, 1);
  EXPECT_EQ(store->GetJob(job)->state, JobState::kSucceeded);
}

TEST_F(StoreTest, ReopenKeepsEverything) {
  std::string id;
  {
    auto store = OpenOrDie(path_);
    id = store->CreateJob(NewJob("persist", {"x"}, "req-p", 3))->id;
    ASSERT_TRUE(store->SetJobState(id, JobState::kRunning).ok());
    // Not waited for: the destructor must drain the queue.
    (void)store->PutResults(id, Trials(0, 0, 12));
    (void)store->PutResults(id, Trials(1, 0, 12));
  }
  auto store = OpenOrDie(path_);
  ASSERT_NE(store, nullptr);
  absl::StatusOr<JobRecord> j = store->GetJob(id);
  ASSERT_TRUE(j.ok());
  EXPECT_EQ(j->state, JobState::kRunning);
  EXPECT_EQ(j->labels, std::vector<std::string>{"x"});
  absl::StatusOr<std::vector<TrialResult>> all = store->LoadResults(id);
  ASSERT_TRUE(all.ok());
  ASSERT_EQ(all->size(), 24u);
  for (const TrialResult& r : *all)
    EXPECT_EQ(BitDiff(r, MakeTrial(r.algorithm, r.trial, kCheckpoints)), "");
  // Idempotency survives the restart.
  EXPECT_EQ(store->CreateJob(NewJob("persist", {}, "req-p", 3))->id, id);
  EXPECT_EQ(*store->Check(), "ok");
}

// The checkpointer (StoreOptions::checkpoint_frames): with the writer's autocheckpoint replaced,
// only it copies the WAL back while the store is open, and under a back-to-back stream of
// commits only the writer's pause past checkpoint_frames_limit lets the WAL restart. Without
// the checkpointer the database file stays empty until close; without the pause the WAL grows
// to the whole stream (~20 MB here, ~1300 frames) instead of about limit + one commit.
TEST_F(StoreTest, CheckpointsRunOffTheWriterAndBoundTheWal) {
  StoreOptions opts;
  opts.checkpoint_frames = 8;
  opts.checkpoint_frames_limit = 64;
  opts.max_batch_trials = 8;  // a commit holds at most 8 trials, about 24 frames
  auto store = OpenOrDie(path_, opts);
  ASSERT_NE(store, nullptr);
  const std::string id = store->CreateJob(NewJob("wal"))->id;
  constexpr int kLongSeries = 1000;  // 40 kB blobs: 3 overflow pages of 16 kB each
  constexpr int kBatches = 64, kPerBatch = 8;
  std::vector<std::future<absl::Status>> pending;
  for (int b = 0; b < kBatches; ++b) {  // queued at once: the writer commits back to back
    std::vector<TrialResult> batch;
    for (int i = 0; i < kPerBatch; ++i)
      batch.push_back(MakeTrial(0, b * kPerBatch + i, kLongSeries));
    pending.push_back(store->PutResults(id, std::move(batch)));
  }
  for (auto& f : pending) ASSERT_TRUE(f.get().ok());
  const std::string wal = path_ + "-wal";
  const int64_t frame = 16384 + 24;  // page and frame header
  // limit + one commit's frames + a checkpoint pass's worth of slack, far below the stream.
  const int64_t bound = (opts.checkpoint_frames_limit + 2 * 3 * opts.max_batch_trials) * frame;
  EXPECT_LE(static_cast<int64_t>(fs::file_size(wal)), bound)
      << "the WAL grew with the stream: the writer did not pause for a full checkpoint";
  absl::StatusOr<std::vector<TrialResult>> all = store->LoadResults(id);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), static_cast<size_t>(kBatches * kPerBatch));
  for (const TrialResult& r : *all) EXPECT_EQ(BitDiff(r, MakeTrial(0, r.trial, kLongSeries)), "");
  EXPECT_EQ(*store->Check(), "ok");
}

// Below the limit the writer never pauses: only the commit hook wakes the checkpointer, which
// must then copy the WAL into the database file while the store is open (without it the file
// would stay at its empty schema until close).
TEST_F(StoreTest, CheckpointerCopiesTheWalWhileOpen) {
  StoreOptions opts;
  opts.checkpoint_frames = 8;  // checkpoint_frames_limit stays at its default, 16000
  auto store = OpenOrDie(path_, opts);
  ASSERT_NE(store, nullptr);
  const std::string id = store->CreateJob(NewJob("ckpt"))->id;
  for (int b = 0; b < 10; ++b) {  // about 30 frames, 1.6 MB of blobs
    std::vector<TrialResult> batch;
    for (int i = 0; i < 4; ++i) batch.push_back(MakeTrial(0, b * 4 + i, 1000));
    ASSERT_TRUE(store->PutResults(id, std::move(batch)).get().ok());
  }
  constexpr uintmax_t kCopied = 1'000'000;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (fs::file_size(path_) < kCopied && std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_GE(fs::file_size(path_), kCopied) << "nothing was checkpointed while the store was open";
}

void SetUserVersion(const std::string& path, int v) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, absl::StrCat("PRAGMA user_version = ", v).c_str(), nullptr,
                         nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);
}

TEST_F(StoreTest, NewerSchemaIsRefused) {
  { ASSERT_NE(OpenOrDie(path_), nullptr); }
  SetUserVersion(path_, Store::SchemaVersion() + 1);
  absl::StatusOr<std::unique_ptr<Store>> s = Store::Open(path_);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("newer"));
  EXPECT_THAT(std::string(s.status().message()), HasSubstr(path_));
  // The current version opens again.
  SetUserVersion(path_, Store::SchemaVersion());
  EXPECT_TRUE(Store::Open(path_).ok());
}

TEST_F(StoreTest, ForeignDatabaseIsRefused) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path_.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "CREATE TABLE t (x)", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  absl::StatusOr<std::unique_ptr<Store>> s = Store::Open(path_);
  EXPECT_EQ(s.status().code(), absl::StatusCode::kFailedPrecondition);
}

TEST_F(StoreTest, GarbageFileIsRefused) {
  {
    std::ofstream f(path_, std::ios::binary);
    std::mt19937_64 rng(1);
    for (int i = 0; i < 8192; ++i) f.put(static_cast<char>(rng()));
  }
  absl::StatusOr<std::unique_ptr<Store>> s = Store::Open(path_);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kDataLoss) << s.status();
}

// quick_check reads the whole file, so start-up runs it only after an unclean shutdown (a WAL
// file left behind) or when asked to; a clean close and reopen skips it.
TEST_F(StoreTest, QuickCheckRunsAtOpenOnlyAfterAnUncleanShutdownOrWhenAsked) {
  {
    auto store = OpenOrDie(path_);
    ASSERT_NE(store, nullptr);
    EXPECT_FALSE(store->QuickCheckedAtOpen()) << "a new store has nothing to check";
    ASSERT_TRUE(store->PutResults(store->CreateJob(NewJob("q"))->id, Trials(0, 0, 5)).get().ok());
  }
  ASSERT_FALSE(fs::exists(path_ + "-wal"));
  {
    auto store = OpenOrDie(path_);
    ASSERT_NE(store, nullptr);
    EXPECT_FALSE(store->QuickCheckedAtOpen()) << "the last session closed the store";
  }
  {
    StoreOptions always;
    always.quick_check = StoreOptions::QuickCheck::kAlways;
    auto store = OpenOrDie(path_, always);
    ASSERT_NE(store, nullptr);
    EXPECT_TRUE(store->QuickCheckedAtOpen());
  }
  // What a process killed with the store open leaves (measured with a reader killed by
  // _exit: a 0-byte WAL; a writer's holds frames, see AcknowledgedResultsSurviveKill9).
  std::ofstream(path_ + "-wal", std::ios::binary).close();
  auto store = OpenOrDie(path_);
  ASSERT_NE(store, nullptr);
  EXPECT_TRUE(store->QuickCheckedAtOpen());
}

TEST_F(StoreTest, CorruptPagesAreRefusedAtOpenAfterAnUncleanShutdownOrWhenAsked) {
  {
    auto store = OpenOrDie(path_);
    const std::string job = store->CreateJob(NewJob("c"))->id;
    for (int i = 0; i < 4; ++i) ASSERT_TRUE(store->PutResults(job, Trials(0, i * 20, 20)).get().ok());
  }
  ASSERT_FALSE(fs::exists(path_ + "-wal"));  // checkpointed at close: the damage is in the file
  const auto size = fs::file_size(path_);
  ASSERT_GT(size, 8u * 16384);
  {
    // Scribble over pages 2..5 (b-tree pages of the schema's tables), leave page 1 alone.
    std::fstream f(path_, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(16384);
    std::mt19937_64 rng(2);
    for (int i = 0; i < 4 * 16384; ++i) f.put(static_cast<char>(rng()));
  }
  StoreOptions always;
  always.quick_check = StoreOptions::QuickCheck::kAlways;
  absl::StatusOr<std::unique_ptr<Store>> s = Store::Open(path_, always);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kDataLoss) << s.status();
  // The same damage after an unclean shutdown (its WAL file left behind), default options.
  std::ofstream(path_ + "-wal", std::ios::binary).close();
  s = Store::Open(path_);
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kDataLoss) << s.status();
}

TEST_F(StoreTest, BackupOpensWithTheSameResults) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("b", {"bk"}))->id;
  ASSERT_TRUE(store->PutResults(job, Trials(0, 0, 30)).get().ok());
  // A backup taken while a writer is busy is a consistent snapshot.
  std::atomic<bool> stop{false};
  std::thread writer([&] {
    for (int64_t t = 100; !stop.load(); t += 5) (void)store->PutResults(job, Trials(1, t, 5)).get();
  });
  const std::string dest = (fs::path(dir_) / "backup.db").string();
  absl::Status s = store->Backup(dest);
  stop = true;
  writer.join();
  ASSERT_TRUE(s.ok()) << s;
  EXPECT_FALSE(fs::exists(dest + ".tmp"));
  EXPECT_EQ(store->Backup(path_).code(), absl::StatusCode::kInvalidArgument);

  auto copy = OpenOrDie(dest);
  ASSERT_NE(copy, nullptr);
  EXPECT_EQ(*copy->Check(), "ok");
  EXPECT_EQ(copy->GetJob(job)->labels, std::vector<std::string>{"bk"});
  absl::StatusOr<std::vector<TrialResult>> a = copy->LoadResults(job, 0);
  ASSERT_TRUE(a.ok());
  ASSERT_EQ(a->size(), 30u);
  for (const TrialResult& r : *a) EXPECT_EQ(BitDiff(r, MakeTrial(0, r.trial, kCheckpoints)), "");
  // Whatever part of algorithm 1 made it in is intact.
  absl::StatusOr<std::vector<TrialResult>> b = copy->LoadResults(job, 1);
  ASSERT_TRUE(b.ok());
  for (const TrialResult& r : *b) EXPECT_EQ(BitDiff(r, MakeTrial(1, r.trial, kCheckpoints)), "");
}

// An empty file is what SQLite would take for a new database; a store that was ever opened is
// never empty, so an empty one is refused, and left as it was.
TEST_F(StoreTest, AnEmptyFileIsRefusedUnlessThisOpenCreatedIt) {
  for (bool with_wal : {false, true}) {
    SCOPED_TRACE(with_wal ? "with a -wal beside it" : "alone");
    { std::ofstream f(path_, std::ios::binary | std::ios::trunc); }
    if (with_wal) std::ofstream(path_ + "-wal", std::ios::binary) << std::string(100, 'w');
    absl::StatusOr<std::unique_ptr<Store>> s = Store::Open(path_);
    ASSERT_FALSE(s.ok());
    EXPECT_EQ(s.status().code(), absl::StatusCode::kDataLoss) << s.status();
    EXPECT_THAT(std::string(s.status().message()), HasSubstr(path_));
    EXPECT_THAT(std::string(s.status().message()), HasSubstr("empty"));
    EXPECT_EQ(fs::file_size(path_), 0u);
    fs::remove(path_ + "-wal");
  }
  // Absent: created, and a store from then on (reopened, it is not empty).
  fs::remove(path_);
  { ASSERT_NE(OpenOrDie(path_), nullptr); }
  EXPECT_GT(fs::file_size(path_), 0u);
  EXPECT_NE(OpenOrDie(path_), nullptr);
  // An Open that creates the file and then fails leaves no empty file behind to be refused.
  const std::string in_missing_dir = (fs::path(dir_) / "nope" / "x.db").string();
  EXPECT_FALSE(Store::Open(in_missing_dir).ok());
  EXPECT_FALSE(fs::exists(in_missing_dir));
}

TEST_F(StoreTest, DeleteJobRemovesItsRowLabelsResultsAndConflicts) {
  auto store = OpenOrDie(path_);
  const std::string gone = store->CreateJob(NewJob("gone", {"suite=a", "x=1"}))->id;
  const std::string kept = store->CreateJob(NewJob("kept", {"suite=a"}))->id;
  for (const std::string& j : {gone, kept}) {
    ASSERT_TRUE(store->PutResults(j, Trials(0, 0, 10)).get().ok());
    ASSERT_TRUE(store->PutResults(j, Trials(1, 0, 10)).get().ok());
    ASSERT_TRUE(store->PutResults(j, Trials(0, 3, 1, /*salt=*/9)).get().ok());  // a conflict
  }
  // Unfinished jobs are not deleted; a finished one of each kind is.
  for (JobState state : {JobState::kQueued, JobState::kRunning}) {
    ASSERT_TRUE(store->SetJobState(gone, state).ok());
    absl::Status s = store->DeleteJob(gone);
    EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << JobStateName(state) << ": " << s;
    EXPECT_TRUE(store->GetJob(gone).ok());
  }
  ASSERT_TRUE(store->SetJobState(gone, JobState::kFailed, "boom").ok());
  ASSERT_TRUE(store->SetJobState(kept, JobState::kSucceeded).ok());
  ASSERT_TRUE(store->DeleteJob(gone).ok());
  EXPECT_EQ(store->GetJob(gone).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->LoadResults(gone).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->DeleteJob(gone).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->DeleteJob("job-nope").code(), absl::StatusCode::kNotFound);
  // Results for the deleted job are refused afterwards (the writer's id cache forgot it).
  EXPECT_EQ(store->PutResults(gone, Trials(0, 20, 1)).get().code(), absl::StatusCode::kNotFound);
  absl::StatusOr<JobPage> by_label = store->ListJobs(std::nullopt, "suite=a", 0, "");
  ASSERT_TRUE(by_label.ok());
  ASSERT_EQ(by_label->jobs.size(), 1u);
  EXPECT_EQ(by_label->jobs[0].id, kept);
  EXPECT_EQ(store->LoadResults(kept)->size(), 20u);
  EXPECT_EQ(store->ListDigestConflicts(kept)->size(), 1u);
  // Nothing of it is left in any table.
  ASSERT_TRUE(store->Flush().ok());
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(path_.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  for (const char* sql :
       {"SELECT count(*) FROM job_labels", "SELECT count(*) FROM results",
        "SELECT count(*) FROM digest_conflicts", "SELECT count(*) FROM jobs"}) {
    sqlite3_stmt* st = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(db, sql, -1, &st, nullptr), SQLITE_OK) << sql;
    ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
    const int64_t n = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    const std::string_view q(sql);
    const int64_t want = q.find("job_labels") != q.npos ? 1
                         : q.find("results") != q.npos ? 20
                         : 1;
    EXPECT_EQ(n, want) << sql;
  }
  sqlite3_close(db);
}

TEST_F(StoreTest, ListJobsByLabelKeyAndWithinAByteBudget) {
  auto store = OpenOrDie(path_);
  std::vector<std::string> ids;  // oldest first
  const std::vector<std::vector<std::string>> labels = {
      {"suite=a"}, {"suites=b"}, {"suit=c"}, {"suite=d", "team=t"}, {}, {"suite="}};
  for (size_t i = 0; i < labels.size(); ++i) {
    JobRecord j = NewJob(std::string(1000, static_cast<char>('a' + i)), labels[i]);
    ids.push_back(store->CreateJob(j)->id);
  }
  auto list = [&](JobQuery q) {
    std::vector<std::string> out;
    for (int pages = 0; pages < 20; ++pages) {
      absl::StatusOr<JobPage> p = store->ListJobs(q);
      EXPECT_TRUE(p.ok()) << p.status();
      if (!p.ok()) break;
      EXPECT_EQ(p->tokens_after.size(), p->jobs.size());
      for (const JobRecord& r : p->jobs) out.push_back(r.id);
      if (p->next_page_token.empty()) break;
      EXPECT_EQ(p->next_page_token, p->tokens_after.back());
      q.page_token = p->next_page_token;
    }
    return out;
  };
  JobQuery has;
  has.label_key = "suite";
  EXPECT_EQ(list(has), (std::vector<std::string>{ids[5], ids[3], ids[0]}));
  has.page_size = 1;
  EXPECT_EQ(list(has), (std::vector<std::string>{ids[5], ids[3], ids[0]})) << "paged";
  has.label_key = "suit";
  EXPECT_EQ(list(has), (std::vector<std::string>{ids[2]}));
  has.label_key = "team";
  has.label = "suite=d";
  EXPECT_EQ(list(has), (std::vector<std::string>{ids[3]}));
  // A token is bound to its has-filter.
  JobQuery one;
  one.label_key = "suite";
  one.page_size = 1;
  absl::StatusOr<JobPage> p1 = store->ListJobs(one);
  ASSERT_TRUE(p1.ok());
  JobQuery other;
  other.label_key = "suit";
  other.page_token = p1->next_page_token;
  EXPECT_EQ(store->ListJobs(other).status().code(), absl::StatusCode::kInvalidArgument);
  other.label_key = "";
  EXPECT_EQ(store->ListJobs(other).status().code(), absl::StatusCode::kInvalidArgument);
  // A resumed page from the middle (tokens_after) carries on after that row.
  JobQuery all;
  absl::StatusOr<JobPage> whole = store->ListJobs(all);
  ASSERT_TRUE(whole.ok());
  ASSERT_EQ(whole->jobs.size(), 6u);
  all.page_token = whole->tokens_after[1];
  absl::StatusOr<JobPage> rest = store->ListJobs(all);
  ASSERT_TRUE(rest.ok());
  ASSERT_EQ(rest->jobs.size(), 4u);
  EXPECT_EQ(rest->jobs[0].id, ids[3]);
  // The byte budget: 1000-byte names (and NewJob's specs hold the name too), 2500 bytes a page:
  // pages of 2 rows of ~2 kB, or of 3 rows of ~1 kB when the spec does not count (the row that
  // passes the budget is the last), every job once either way.
  JobQuery budget;
  budget.max_bytes = 2500;
  const std::vector<std::string> newest_first = {ids[5], ids[4], ids[3], ids[2], ids[1], ids[0]};
  EXPECT_EQ(list(budget), newest_first);
  absl::StatusOr<JobPage> b1 = store->ListJobs(budget);
  ASSERT_TRUE(b1.ok());
  EXPECT_EQ(b1->jobs.size(), 2u);
  budget.count_spec_bytes = false;
  EXPECT_EQ(list(budget), newest_first);
  b1 = store->ListJobs(budget);
  ASSERT_TRUE(b1.ok());
  EXPECT_EQ(b1->jobs.size(), 3u);
  budget.max_bytes = 1;  // always one row
  b1 = store->ListJobs(budget);
  ASSERT_TRUE(b1.ok());
  EXPECT_EQ(b1->jobs.size(), 1u);
  EXPECT_FALSE(b1->next_page_token.empty());
  JobQuery bad;
  bad.label_key = "a=b";
  EXPECT_EQ(store->ListJobs(bad).status().code(), absl::StatusCode::kInvalidArgument);
}

// Backup never touches a file it did not create, never overwrites, and runs one at a time.
TEST_F(StoreTest, BackupTouchesOnlyItsOwnFiles) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("b"))->id;
  ASSERT_TRUE(store->PutResults(job, Trials(0, 0, 200)).get().ok());
  const std::string dest = (fs::path(dir_) / "copy.db").string();
  // Planted where the old code put (and first deleted) its temporary files.
  for (const char* suffix : {".tmp", ".tmp-journal", ".tmp-wal", ".tmp-shm"}) {
    std::ofstream(dest + suffix) << "someone else's";
  }
  ASSERT_TRUE(store->Backup(dest).ok());
  for (const char* suffix : {".tmp", ".tmp-journal", ".tmp-wal", ".tmp-shm"}) {
    std::ifstream in(dest + suffix);
    std::string content((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    EXPECT_EQ(content, "someone else's") << suffix;
  }
  // An existing destination, whatever it is, is left alone.
  const std::string other = (fs::path(dir_) / "other.db").string();
  std::ofstream(other) << "precious";
  EXPECT_EQ(store->Backup(other).code(), absl::StatusCode::kAlreadyExists);
  EXPECT_EQ(fs::file_size(other), 8u);
  // Concurrent backups: each one either makes its file or is told a backup is running (or,
  // for the same destination, that it exists); no I/O error, no temporary file left.
  std::vector<absl::Status> results(6);
  std::vector<std::thread> threads;
  for (size_t i = 0; i < results.size(); ++i) {
    threads.emplace_back([&, i] {
      results[i] = store->Backup((fs::path(dir_) / absl::StrCat("c", i % 3, ".db")).string());
    });
  }
  for (std::thread& t : threads) t.join();
  int made = 0;
  for (const absl::Status& s : results) {
    if (s.ok()) {
      ++made;
      continue;
    }
    EXPECT_TRUE(s.code() == absl::StatusCode::kAborted ||
                s.code() == absl::StatusCode::kAlreadyExists)
        << s;
    if (s.code() == absl::StatusCode::kAborted) {
      EXPECT_THAT(std::string(s.message()), HasSubstr("a backup is running"));
    }
  }
  EXPECT_GE(made, 1);
  EXPECT_LE(made, 3);
  for (const auto& e : fs::directory_iterator(dir_)) {
    const std::string name = e.path().filename().string();
    EXPECT_EQ(name.find(".tmp-") != std::string::npos && name.rfind("copy.db.tmp-", 0) != 0, false)
        << "left behind: " << name;
  }
  for (int i = 0; i < 3; ++i) {
    const std::string c = (fs::path(dir_) / absl::StrCat("c", i, ".db")).string();
    if (!fs::exists(c)) continue;
    auto copy = OpenOrDie(c);
    ASSERT_NE(copy, nullptr);
    EXPECT_EQ(copy->LoadResults(job)->size(), 200u);
  }
}

// PRAGMA max_page_count makes the file "full": SQLITE_FULL is ResourceExhausted, nothing of
// the failed call is stored, and with room again the same call succeeds.
TEST_F(StoreTest, AFullDatabaseIsResourceExhaustedAndRecovers) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("full"))->id;
  ASSERT_TRUE(store->SetMaxPageCountForTesting(1).ok());
  absl::Status s = store->PutResults(job, Trials(0, 0, 100)).get();
  EXPECT_EQ(s.code(), absl::StatusCode::kResourceExhausted) << s;
  EXPECT_THAT(std::string(s.message()), HasSubstr("full"));
  EXPECT_EQ(store->LoadResults(job)->size(), 0u);
  // Many calls at once share the writer's transactions; when SQLite rolls a whole one back, every
  // call in it is told the cause (it was "no such savepoint" for all but the first).
  std::vector<std::future<absl::Status>> many;
  for (int i = 0; i < 64; ++i) many.push_back(store->PutResults(job, Trials(2, i * 40, 40)));
  for (auto& f : many) {
    const absl::Status m = f.get();
    EXPECT_EQ(m.code(), absl::StatusCode::kResourceExhausted) << m;
  }
  EXPECT_EQ(store->LoadResults(job)->size(), 0u);
  ASSERT_TRUE(store->SetMaxPageCountForTesting(-1).ok());
  EXPECT_TRUE(store->PutResults(job, Trials(0, 0, 100)).get().ok());
  EXPECT_EQ(store->LoadResults(job)->size(), 100u);
  // The same with the limit set at Open.
  store.reset();
  StoreOptions opts;
  opts.max_page_count = 1;  // below the file's size: SQLite keeps the current size
  store = OpenOrDie(path_, opts);
  ASSERT_NE(store, nullptr);
  EXPECT_EQ(store->PutResults(job, Trials(1, 0, 100)).get().code(),
            absl::StatusCode::kResourceExhausted);
}

TEST_F(StoreTest, CheckSaysOk) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("k"))->id;
  ASSERT_TRUE(store->PutResults(job, Trials(0, 0, 10)).get().ok());
  absl::StatusOr<std::string> c = store->Check();
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(*c, "ok");
}

// The child of the crash test: writes batches of results forever and reports each trial on
// `fd` only after its batch is acknowledged. Never returns.
[[noreturn]] void CrashChild(const std::string& path, const std::string& job, int fd) {
  absl::StatusOr<std::unique_ptr<Store>> opened = Store::Open(path);
  if (!opened.ok()) _exit(2);
  Store& store = **opened;
  absl::StatusOr<std::vector<int64_t>> done = store.DoneTrials(job, 0);
  if (!done.ok()) _exit(3);
  int64_t next = done->empty() ? 0 : done->back() + 1;
  constexpr int kInFlight = 3, kBatch = 5;
  for (;;) {
    std::vector<std::future<absl::Status>> calls;
    for (int c = 0; c < kInFlight; ++c) {
      std::vector<TrialResult> batch;
      for (int i = 0; i < kBatch; ++i) batch.push_back(MakeTrial(0, next + c * kBatch + i, 200));
      calls.push_back(store.PutResults(job, std::move(batch)));
    }
    for (int c = 0; c < kInFlight; ++c) {
      if (!calls[c].get().ok()) _exit(4);
      std::string lines;
      for (int i = 0; i < kBatch; ++i) lines += absl::StrCat(next + c * kBatch + i, "\n");
      if (write(fd, lines.data(), lines.size()) != static_cast<ssize_t>(lines.size())) _exit(5);
    }
    next += kInFlight * kBatch;
  }
}

TEST_F(StoreTest, AcknowledgedResultsSurviveKill9) {
  std::string job;
  {
    auto store = OpenOrDie(path_);
    job = store->CreateJob(NewJob("crash"))->id;
  }
  std::mt19937_64 rng(424242);
  std::set<int64_t> acknowledged;
  constexpr int kIterations = 4;
  // Bounded waits: the test fails rather than hangs if the child never gets going.
  constexpr auto kStartTimeout = std::chrono::seconds(30);
  for (int iter = 0; iter < kIterations; ++iter) {
    int fds[2];
    ASSERT_EQ(pipe(fds), 0);
    const pid_t pid = fork();
    ASSERT_GE(pid, 0);
    if (pid == 0) {
      close(fds[0]);
      CrashChild(path_, job, fds[1]);
    }
    close(fds[1]);
    // Wait for the first acknowledgement, then kill at a random moment 0..150 ms later.
    std::string received;
    char buf[4096];
    fcntl(fds[0], F_SETFL, O_NONBLOCK);
    const auto start = std::chrono::steady_clock::now();
    while (received.find('\n') == std::string::npos &&
           std::chrono::steady_clock::now() - start < kStartTimeout) {
      const ssize_t n = read(fds[0], buf, sizeof(buf));
      if (n > 0) received.append(buf, n);
      if (n == 0) break;  // the child died
      if (n < 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(rng() % 150));
    kill(pid, SIGKILL);
    int wstatus = 0;
    ASSERT_EQ(waitpid(pid, &wstatus, 0), pid);
    EXPECT_TRUE(WIFSIGNALED(wstatus) && WTERMSIG(wstatus) == SIGKILL)
        << "child exited on its own with status " << WEXITSTATUS(wstatus);
    fcntl(fds[0], F_SETFL, 0);
    for (ssize_t n; (n = read(fds[0], buf, sizeof(buf))) > 0;) received.append(buf, n);
    close(fds[0]);
    // Only complete lines count (the kill may cut a write short).
    const size_t complete = received.rfind('\n');
    ASSERT_NE(complete, std::string::npos) << "no acknowledgement in iteration " << iter;
    const size_t before = acknowledged.size();
    for (absl::string_view line :
         absl::StrSplit(absl::string_view(received).substr(0, complete), '\n')) {
      acknowledged.insert(std::strtoll(std::string(line).c_str(), nullptr, 10));
    }
    EXPECT_GT(acknowledged.size(), before);

    auto store = OpenOrDie(path_);
    ASSERT_NE(store, nullptr);
    // The killed child left its WAL file: start-up took this for the unclean shutdown it was.
    EXPECT_TRUE(store->QuickCheckedAtOpen());
    absl::StatusOr<std::string> check = store->Check();
    ASSERT_TRUE(check.ok());
    EXPECT_EQ(*check, "ok");
    absl::StatusOr<std::vector<int64_t>> done = store->DoneTrials(job, 0);
    ASSERT_TRUE(done.ok());
    const std::set<int64_t> present(done->begin(), done->end());
    for (int64_t t : acknowledged) ASSERT_TRUE(present.count(t)) << "lost trial " << t;
    // Whatever is present is intact (a torn commit would show here).
    for (int64_t t : *done) {
      absl::StatusOr<TrialResult> r = store->GetTrial(job, 0, t);
      ASSERT_TRUE(r.ok()) << r.status();
      ASSERT_EQ(BitDiff(*r, MakeTrial(0, t, 200)), "") << t;
    }
    std::printf("[ crash    ] iteration %d: %zu acknowledged, %zu stored\n", iter,
                acknowledged.size(), present.size());
  }
}

// ---- Damaged results: what SQLite cannot see (its pages are sound; a blob's bytes are not).

// Overwrites `n` bytes of the stored blob of (job, algorithm, trial) at `offset` (from the end
// when negative) through a raw SQLite connection, each byte XOR 0xA5 so every byte changes.
// Returns the blob's size.
int DamageBlob(const std::string& path, const std::string& job, int algorithm, int64_t trial,
               int offset, int n) {
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  EXPECT_EQ(sqlite3_prepare_v2(db,
                               "SELECT r.rowid FROM results r JOIN jobs j ON j.seq = r.job_seq "
                               "WHERE j.id = ?1 AND r.algorithm = ?2 AND r.trial = ?3",
                               -1, &st, nullptr),
            SQLITE_OK);
  sqlite3_bind_text(st, 1, job.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_int(st, 2, algorithm);
  sqlite3_bind_int64(st, 3, trial);
  EXPECT_EQ(sqlite3_step(st), SQLITE_ROW) << "no row for algorithm " << algorithm << " trial "
                                          << trial;
  const sqlite3_int64 rowid = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  sqlite3_blob* blob = nullptr;
  EXPECT_EQ(sqlite3_blob_open(db, "main", "results", "series", rowid, 1, &blob), SQLITE_OK);
  const int size = sqlite3_blob_bytes(blob);
  const int at = offset < 0 ? size + offset : offset;
  EXPECT_TRUE(at >= 0 && at + n <= size) << at << "+" << n << " outside " << size;
  std::string bytes(n, '\0');
  EXPECT_EQ(sqlite3_blob_read(blob, bytes.data(), n, at), SQLITE_OK);
  for (char& c : bytes) c = static_cast<char>(c ^ 0xA5);
  EXPECT_EQ(sqlite3_blob_write(blob, bytes.data(), n, at), SQLITE_OK);
  sqlite3_blob_close(blob);
  sqlite3_close(db);
  return size;
}

// Runs one statement on a raw connection (for damage to a row's own columns).
void RawExec(const std::string& path, const std::string& sql) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* err = nullptr;
  EXPECT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, &err), SQLITE_OK) << err;
  sqlite3_free(err);
  sqlite3_close(db);
}

// 8 bytes of damage at a place of each kind: (algorithm, trial, offset).
struct Damage {
  int algorithm;
  int64_t trial;
  int offset;
  const char* where;
};
constexpr int kDamageBytes = 8;
const Damage kDamages[] = {
    {0, 2, 8, "header: checkpoint count and reserved word"},
    {0, 5, 32, "header: the digest"},
    {1, 0, 200, "series payload"},
    {1, 9, -8, "the checksum itself"},
    {1, 4, -13, "across the last counter bytes and the checksum"},
};

class DamagedStoreTest : public StoreTest {
 protected:
  // A job of 2 algorithms x 10 trials, closed (so the damage lands in the file), damaged.
  void SetUp() override {
    StoreTest::SetUp();
    {
      auto store = OpenOrDie(path_);
      job_ = store->CreateJob(NewJob("damaged"))->id;
      for (int a = 0; a < 2; ++a) ASSERT_TRUE(store->PutResults(job_, Trials(a, 0, 10)).get().ok());
      // A second, undamaged job: nothing of it may be named.
      other_ = store->CreateJob(NewJob("intact"))->id;
      ASSERT_TRUE(store->PutResults(other_, Trials(0, 0, 10)).get().ok());
    }
    for (const Damage& d : kDamages) {
      ASSERT_GT(DamageBlob(path_, job_, d.algorithm, d.trial, d.offset, kDamageBytes), 200 + 8);
    }
  }
  static bool IsDamaged(int algorithm, int64_t trial) {
    for (const Damage& d : kDamages) {
      if (d.algorithm == algorithm && d.trial == trial) return true;
    }
    return false;
  }
  std::string job_, other_;
};

TEST_F(DamagedStoreTest, CheckNamesTheJobAlgorithmAndTrialOfEveryDamagedBlob) {
  auto store = OpenOrDie(path_);  // start-up's quick_check reads no blob: it opens
  ASSERT_NE(store, nullptr);
  ASSERT_EQ(*store->IntegrityCheck(), "ok") << "SQLite's own checks cannot see this damage";
  absl::StatusOr<std::string> check = store->Check();
  ASSERT_TRUE(check.ok()) << check.status();
  ASSERT_NE(*check, "ok");
  const std::vector<std::string> lines = absl::StrSplit(*check, '\n');
  EXPECT_EQ(lines.size(), std::size(kDamages)) << *check;
  for (const Damage& d : kDamages) {
    const std::string name =
        absl::StrCat("job ", job_, " algorithm ", d.algorithm, " trial ", d.trial, ": ");
    EXPECT_THAT(*check, HasSubstr(name)) << d.where;
  }
  EXPECT_THAT(*check, ::testing::Not(HasSubstr(other_)));
}

TEST_F(DamagedStoreTest, VerifyResultsListsExactlyTheDamagedTrials) {
  auto store = OpenOrDie(path_);
  for (const std::string& job : {std::string(), job_}) {
    absl::StatusOr<ResultsCheck> c = store->VerifyResults(job);
    ASSERT_TRUE(c.ok()) << c.status();
    EXPECT_EQ(c->blobs, job.empty() ? 30 : 20);
    EXPECT_GT(c->bytes, c->blobs * kCheckpoints);
    ASSERT_EQ(c->damaged_total, static_cast<int64_t>(std::size(kDamages)));
    ASSERT_EQ(c->damaged.size(), std::size(kDamages));
    for (size_t i = 0; i < c->damaged.size(); ++i) {
      const DamagedTrial& d = c->damaged[i];
      EXPECT_EQ(d.job_id, job_);
      EXPECT_TRUE(IsDamaged(d.algorithm, d.trial)) << d.algorithm << " " << d.trial;
      EXPECT_FALSE(d.problem.empty());
      if (i > 0) {  // (algorithm, trial) order
        EXPECT_LT(std::pair(c->damaged[i - 1].algorithm, c->damaged[i - 1].trial),
                  std::pair(d.algorithm, d.trial));
      }
    }
  }
  absl::StatusOr<ResultsCheck> intact = store->VerifyResults(other_);
  ASSERT_TRUE(intact.ok());
  EXPECT_EQ(intact->blobs, 10);
  EXPECT_EQ(intact->damaged_total, 0);
  EXPECT_EQ(store->VerifyResults("job-none").status().code(), absl::StatusCode::kNotFound);
}

TEST_F(DamagedStoreTest, OneDamagedTrialLeavesTheRestOfTheJobReadable) {
  auto store = OpenOrDie(path_);
  // Without a list of the damage, a load still fails as a whole (and names the trial).
  absl::StatusOr<std::vector<TrialResult>> strict = store->LoadResults(job_);
  ASSERT_EQ(strict.status().code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(strict.status().message(), HasSubstr(absl::StrCat("job ", job_, " algorithm 0 trial 2")));

  std::vector<DamagedTrial> damaged;
  absl::StatusOr<std::vector<TrialResult>> all =
      store->LoadResults(job_, -1, kAllTrialFields, &damaged);
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->size(), 20 - std::size(kDamages));
  EXPECT_EQ(damaged.size(), std::size(kDamages));
  for (const TrialResult& r : *all) {
    EXPECT_FALSE(IsDamaged(r.algorithm, r.trial));
    EXPECT_EQ(BitDiff(r, MakeTrial(r.algorithm, r.trial, kCheckpoints)), "");
  }

  absl::StatusOr<TrialPage> page = store->ListTrials(job_, -1, 100, "");
  ASSERT_TRUE(page.ok()) << page.status();
  ASSERT_EQ(page->trials.size(), 20u);
  for (const TrialSummary& t : page->trials) {
    EXPECT_EQ(t.problem.empty(), !IsDamaged(t.algorithm, t.trial))
        << t.algorithm << " " << t.trial << ": " << t.problem;
  }
  EXPECT_EQ(store->GetTrial(job_, 1, 0).status().code(), absl::StatusCode::kDataLoss);
  EXPECT_TRUE(store->GetTrial(job_, 1, 1).ok());
}

TEST_F(StoreTest, CheckNamesARowWhoseColumnsDisagreeWithItsBlob) {
  std::string job;
  {
    auto store = OpenOrDie(path_);
    job = store->CreateJob(NewJob("row"))->id;
    ASSERT_TRUE(store->PutResults(job, Trials(0, 0, 4)).get().ok());
  }
  // ListTrials shows these columns without decoding the blob.
  RawExec(path_, "UPDATE results SET digest = ~digest WHERE trial = 1");
  RawExec(path_, "UPDATE results SET outcome = 2 WHERE trial = 3");
  auto store = OpenOrDie(path_);
  absl::StatusOr<std::string> check = store->Check();
  ASSERT_TRUE(check.ok()) << check.status();
  EXPECT_THAT(*check, HasSubstr(absl::StrCat("job ", job, " algorithm 0 trial 1: row digest")));
  EXPECT_THAT(*check, HasSubstr(absl::StrCat("job ", job, " algorithm 0 trial 3: row outcome")));
  const std::vector<std::string> lines = absl::StrSplit(*check, '\n');
  EXPECT_EQ(lines.size(), 2u) << *check;
}

TEST_F(StoreTest, VerifyResultsStreamsInChunksAndFindsDamageInEachChunk) {
  constexpr int kTrials = 3 * Store::kVerifyChunkRows + 5;  // four chunks
  std::string job;
  {
    auto store = OpenOrDie(path_);
    job = store->CreateJob(NewJob("big"))->id;
    ASSERT_TRUE(store->PutResults(job, Trials(0, 0, kTrials)).get().ok());
  }
  const std::vector<int64_t> damaged = {0, Store::kVerifyChunkRows - 1, Store::kVerifyChunkRows,
                                        2 * Store::kVerifyChunkRows + 7, kTrials - 1};
  for (int64_t t : damaged) DamageBlob(path_, job, 0, t, 100, kDamageBytes);
  auto store = OpenOrDie(path_);
  std::vector<int64_t> progress;
  absl::StatusOr<ResultsCheck> c =
      store->VerifyResults("", [&](const ResultsCheck& so_far) { progress.push_back(so_far.blobs); });
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->blobs, kTrials);
  std::vector<int64_t> found;
  for (const DamagedTrial& d : c->damaged) found.push_back(d.trial);
  EXPECT_EQ(found, damaged);
  ASSERT_EQ(progress.size(), 4u);
  EXPECT_EQ(progress.front(), Store::kVerifyChunkRows);
  EXPECT_EQ(progress.back(), kTrials);
}

TEST_F(DamagedStoreTest, ReopenForRepairDeletesExactlyTheGivenRowsAndReopensTheJob) {
  auto store = OpenOrDie(path_);
  ASSERT_TRUE(store->SetJobState(job_, JobState::kSucceeded).ok());
  std::vector<std::pair<int, int64_t>> trials;
  for (const Damage& d : kDamages) trials.emplace_back(d.algorithm, d.trial);
  trials.emplace_back(0, 99);  // not stored: nothing to delete
  absl::StatusOr<int64_t> deleted = store->ReopenForRepair(job_, trials);
  ASSERT_TRUE(deleted.ok()) << deleted.status();
  EXPECT_EQ(*deleted, static_cast<int64_t>(std::size(kDamages)));
  EXPECT_EQ(store->GetJob(job_)->state, JobState::kRunning);
  EXPECT_EQ(*store->Check(), "ok");
  absl::StatusOr<std::map<int, int64_t>> counts = store->CountResults(job_);
  ASSERT_TRUE(counts.ok());
  EXPECT_EQ((*counts)[0] + (*counts)[1], 20 - static_cast<int64_t>(std::size(kDamages)));
  EXPECT_EQ(store->CountResults(other_)->at(0), 10);
  // The recomputed trials go in as any result does.
  for (const Damage& d : kDamages) {
    ASSERT_TRUE(store->PutResults(job_, {MakeTrial(d.algorithm, d.trial, kCheckpoints)}).get().ok());
  }
  absl::StatusOr<std::vector<TrialResult>> all = store->LoadResults(job_);
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->size(), 20u);
  EXPECT_EQ(store->ReopenForRepair("job-none", trials).status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(StoreTest, ListTrialsEndsAPageEarlyPastItsVerificationBudget) {
  StoreOptions opts;
  opts.list_trials_verify_bytes = 1;  // every row exceeds it: one row per page
  auto store = OpenOrDie(path_, opts);
  const std::string job = store->CreateJob(NewJob("budget"))->id;
  ASSERT_TRUE(store->PutResults(job, Trials(0, 0, 7)).get().ok());
  std::vector<int64_t> seen;
  std::string token;
  for (int pages = 0; pages < 20; ++pages) {
    absl::StatusOr<TrialPage> page = store->ListTrials(job, -1, 100, token);
    ASSERT_TRUE(page.ok()) << page.status();
    ASSERT_EQ(page->trials.size(), 1u) << "a page stops after the row that spends the budget";
    seen.push_back(page->trials[0].trial);
    token = page->next_page_token;
    if (token.empty()) break;
  }
  EXPECT_EQ(seen, (std::vector<int64_t>{0, 1, 2, 3, 4, 5, 6}));
}

// PutTaskTimeAsync's status, once its commit (or its refusal) is done.
absl::Status PutTime(Store* store, const std::string& job, const TaskTime& t) {
  std::promise<absl::Status> p;
  std::future<absl::Status> f = p.get_future();
  store->PutTaskTimeAsync(job, t, [&p](absl::Status s) { p.set_value(std::move(s)); });
  return f.get();
}

// count(*) of `table` in the file at `path`, read with its own connection (committed rows).
int64_t CountRows(const std::string& path, const std::string& table) {
  sqlite3* db = nullptr;
  int64_t n = -1;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) == SQLITE_OK) {
    sqlite3_stmt* st = nullptr;
    const std::string sql = absl::StrCat("SELECT count(*) FROM ", table);
    if (sqlite3_prepare_v2(db, sql.c_str(), -1, &st, nullptr) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW) {
      n = sqlite3_column_int64(st, 0);
    }
    sqlite3_finalize(st);
  }
  sqlite3_close(db);
  return n;
}

TEST_F(StoreTest, TaskTimesRoundTripAndARunAgainReplacesItsRow) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("times"))->id;
  const std::string other = store->CreateJob(NewJob("other"))->id;
  // Out of order, two algorithms, two jobs; values past 32 bits.
  const std::vector<TaskTime> put = {
      {0, 32, 16, 7'000'000'123, 9'000'000'456},
      {0, 0, 16, 5'000'000'001, 5'500'000'002},
      {1, 0, 16, 1'234'567, 2'345'678},
      {0, 16, 16, 6'000'000'000, 6'100'000'000},
  };
  for (const TaskTime& t : put) ASSERT_TRUE(PutTime(store.get(), job, t).ok());
  ASSERT_TRUE(PutTime(store.get(), other, {0, 0, 4, 11, 12}).ok());
  auto same = [](const TaskTime& a, const TaskTime& b) {
    return a.algorithm == b.algorithm && a.first_trial == b.first_trial && a.trials == b.trials &&
           a.cpu_ns == b.cpu_ns && a.wall_ns == b.wall_ns;
  };
  absl::StatusOr<std::vector<TaskTime>> zero = store->LoadTaskTimes(job, 0);
  ASSERT_TRUE(zero.ok()) << zero.status();
  ASSERT_EQ(zero->size(), 3u);
  EXPECT_TRUE(same((*zero)[0], put[1]));  // ordered by first trial
  EXPECT_TRUE(same((*zero)[1], put[3]));
  EXPECT_TRUE(same((*zero)[2], put[0]));
  absl::StatusOr<std::vector<TaskTime>> one = store->LoadTaskTimes(job, 1);
  ASSERT_TRUE(one.ok()) << one.status();
  ASSERT_EQ(one->size(), 1u);
  EXPECT_TRUE(same((*one)[0], put[2]));
  EXPECT_TRUE(store->LoadTaskTimes(job, 2)->empty());
  ASSERT_EQ(store->LoadTaskTimes(other, 0)->size(), 1u);

  // The block run again (a resumed job, fewer trials this time): its row is replaced.
  const TaskTime again{0, 16, 5, 2'000'000'000, 2'100'000'000};
  ASSERT_TRUE(PutTime(store.get(), job, again).ok());
  zero = store->LoadTaskTimes(job, 0);
  ASSERT_EQ(zero->size(), 3u);
  EXPECT_TRUE(same((*zero)[1], again));

  // Bad times name their field and store nothing; an unknown job is NotFound.
  const std::vector<std::pair<TaskTime, std::string>> bad = {
      {{-1, 0, 1, 1, 1}, "time.algorithm"}, {{0, -1, 1, 1, 1}, "time.first_trial"},
      {{0, 48, 0, 1, 1}, "time.trials"},    {{0, 48, 1, -1, 1}, "time.cpu_ns"},
      {{0, 48, 1, 1, -1}, "time.wall_ns"},
  };
  for (const auto& [t, field] : bad) {
    const absl::Status s = PutTime(store.get(), job, t);
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << field << ": " << s;
    const std::optional<FieldErrorInfo> f = GetFieldError(s);
    ASSERT_TRUE(f.has_value()) << s;
    EXPECT_EQ(f->path, field);
  }
  EXPECT_EQ(store->LoadTaskTimes(job, 0)->size(), 3u);
  EXPECT_EQ(PutTime(store.get(), "job-none", {0, 0, 1, 1, 1}).code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->LoadTaskTimes("job-none", 0).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(store->LoadTaskTimes(job, -1).status().code(), absl::StatusCode::kInvalidArgument);

  // They survive a reopen, and go with their job.
  store.reset();
  store = OpenOrDie(path_);
  ASSERT_NE(store, nullptr);
  zero = store->LoadTaskTimes(job, 0);
  ASSERT_TRUE(zero.ok()) << zero.status();
  ASSERT_EQ(zero->size(), 3u);
  EXPECT_TRUE(same((*zero)[2], put[0]));
  ASSERT_TRUE(store->SetJobState(job, JobState::kSucceeded).ok());
  ASSERT_TRUE(store->DeleteJob(job).ok());
  ASSERT_TRUE(store->Flush().ok());
  EXPECT_EQ(CountRows(path_, "task_times"), 1);  // the other job's
  EXPECT_EQ(store->LoadTaskTimes(other, 0)->size(), 1u);
}

TEST_F(StoreTest, AVersion2DatabaseIsMigratedKeepingEverything) {
  std::string job;
  {
    auto store = OpenOrDie(path_);
    ASSERT_NE(store, nullptr);
    job = store->CreateJob(NewJob("old", {"suite=a"}, "req-1"))->id;
    ASSERT_TRUE(store->PutResults(job, Trials(0, 0, 12)).get().ok());
    ASSERT_TRUE(store->PutResults(job, Trials(1, 0, 12)).get().ok());
    ASSERT_TRUE(store->SetJobState(job, JobState::kSucceeded).ok());
  }
  // The file as version 2 left it: without the task_times table (nor retention's, version 4,
  // nor the comparators stored apart, version 5).
  ASSERT_TRUE(RewriteAsVersion4(path_,
                                "DROP TABLE compacted_cells; DROP TABLE compacted_curves; "
                                "DROP TABLE compacted_jobs; DROP TABLE task_times; "
                                "PRAGMA user_version = 2;"));
  EXPECT_EQ(CountRows(path_, "task_times"), -1);  // no such table
  {
    auto store = OpenOrDie(path_);
    ASSERT_NE(store, nullptr);
    absl::StatusOr<JobRecord> rec = store->GetJob(job);
    ASSERT_TRUE(rec.ok()) << rec.status();
    EXPECT_EQ(rec->name, "old");
    EXPECT_EQ(rec->request_id, "req-1");
    EXPECT_EQ(rec->labels, std::vector<std::string>{"suite=a"});
    EXPECT_EQ(rec->state, JobState::kSucceeded);
    absl::StatusOr<std::vector<TrialResult>> all = store->LoadResults(job);
    ASSERT_TRUE(all.ok()) << all.status();
    ASSERT_EQ(all->size(), 24u);
    for (const TrialResult& r : *all) {
      EXPECT_EQ(BitDiff(r, MakeTrial(r.algorithm, r.trial, kCheckpoints)), "");
    }
    // A job stored before times were kept has none, and can get them now.
    absl::StatusOr<std::vector<TaskTime>> none = store->LoadTaskTimes(job, 0);
    ASSERT_TRUE(none.ok()) << none.status();
    EXPECT_TRUE(none->empty());
    ASSERT_TRUE(PutTime(store.get(), job, {0, 0, 12, 10, 20}).ok());
    EXPECT_EQ(store->LoadTaskTimes(job, 0)->size(), 1u);
    EXPECT_EQ(*store->Check(), "ok");
  }
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(path_.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &st, nullptr), SQLITE_OK);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int64(st, 0), Store::SchemaVersion());
  sqlite3_finalize(st);
  sqlite3_close(db);
  EXPECT_EQ(CountRows(path_, "task_times"), 1);
}

// ---- The comparator stored once per trial (docs/storage.md, Comparators)

// Arms of one trial as the engine gives them: the same comparator (same x_0, w and K*) in every
// arm; `optimal`'s cost is the comparator itself; `own` (an algorithm with its own `system`)
// has a comparator of its own.
std::vector<TrialResult> ArmsOfTrial(int64_t trial, int arms, int own = -1) {
  std::vector<TrialResult> out;
  const TrialResult base = MakeTrial(0, trial, kCheckpoints);
  for (int a = 0; a < arms; ++a) {
    TrialResult r = MakeTrial(a, trial, kCheckpoints);
    if (a != own) r.cum_comparator_cost = base.cum_comparator_cost;
    if (a == 1) r.cum_cost = r.cum_comparator_cost;  // optimal
    r.digest = ComputeDigest(r);
    out.push_back(std::move(r));
  }
  return out;
}

// Every reader of the job gives `want` (ordered by algorithm, trial) bit for bit.
void ExpectAnswers(Store& store, const std::string& job, const std::vector<TrialResult>& want) {
  absl::StatusOr<std::vector<TrialResult>> all = store.LoadResults(job);
  ASSERT_TRUE(all.ok()) << all.status();
  ASSERT_EQ(all->size(), want.size());
  for (size_t i = 0; i < want.size(); ++i) {
    EXPECT_EQ(BitDiff((*all)[i], want[i]), "") << i;
    EXPECT_EQ((*all)[i].digest, ComputeDigest(want[i]));
  }
  // Each mask alone: only its series, exact, even where the blob stores it as the comparator.
  for (uint32_t field : {kFieldCumCost, kFieldCumComparatorCost, kFieldXNorm2}) {
    absl::StatusOr<std::vector<TrialResult>> part = store.LoadResults(job, -1, field);
    ASSERT_TRUE(part.ok()) << part.status();
    ASSERT_EQ(part->size(), want.size());
    for (size_t i = 0; i < want.size(); ++i) {
      const TrialResult& p = (*part)[i];
      EXPECT_EQ(p.cum_cost.size(), field == kFieldCumCost ? want[i].cum_cost.size() : 0u);
      EXPECT_EQ(p.cum_comparator_cost.size(),
                field == kFieldCumComparatorCost ? want[i].cum_comparator_cost.size() : 0u);
      const std::vector<double>& got = field == kFieldCumCost             ? p.cum_cost
                                       : field == kFieldCumComparatorCost ? p.cum_comparator_cost
                                                                          : p.x_norm2;
      const std::vector<double>& exp = field == kFieldCumCost ? want[i].cum_cost
                                       : field == kFieldCumComparatorCost
                                           ? want[i].cum_comparator_cost
                                           : want[i].x_norm2;
      ASSERT_EQ(got.size(), exp.size());
      EXPECT_EQ(std::memcmp(got.data(), exp.data(), exp.size() * sizeof(double)), 0) << i;
    }
  }
  for (const TrialResult& w : want) {
    absl::StatusOr<TrialResult> one = store.GetTrial(job, w.algorithm, w.trial);
    ASSERT_TRUE(one.ok()) << one.status();
    EXPECT_EQ(BitDiff(*one, w), "");
  }
  absl::StatusOr<TrialPage> page = store.ListTrials(job, -1, Store::kMaxPageSize, "");
  ASSERT_TRUE(page.ok()) << page.status();
  ASSERT_EQ(page->trials.size(), want.size());
  for (size_t i = 0; i < want.size(); ++i) {
    const TrialSummary& t = page->trials[i];
    EXPECT_EQ(t.problem, "") << i;
    EXPECT_EQ(t.digest, want[i].digest);
    EXPECT_EQ(std::bit_cast<uint64_t>(t.final_comparator_cost),
              std::bit_cast<uint64_t>(want[i].cum_comparator_cost.back()));
  }
  EXPECT_EQ(*store.Check(), "ok");
}

// The claim the sharing rests on, checked on the engine: every arm of a trial has the same
// comparator series bit for bit when the arms share dynamics (alice_exp1's LQR gain, and
// alice_exp3's tracking oracle of a drifting schedule), and an arm with its own `system` has
// another one, so the store cannot key the comparator by the trial alone.
TEST(ComparatorClaimTest, ArmsOfATrialShareTheirComparatorUnlessTheirSystemDiffers) {
  for (const char* file : {"alice_exp1.toml", "alice_exp3.toml"}) {
    absl::StatusOr<v1::ExperimentSpec> spec =
        ParseSpecFile(absl::StrCat(ALICEBENCH_SOURCE_DIR, "/experiments/", file));
    ASSERT_TRUE(spec.ok()) << spec.status();
    spec->set_trials(3);
    spec->set_horizon(60);
    // Two more arms: a copy of the first under another label (its own random stream, the same
    // dynamics) and one with a system of its own (A scaled by 0.9, constant).
    const v1::AlgorithmSpec first_arm = spec->algorithms(0);
    v1::AlgorithmSpec* copy = spec->add_algorithms();
    *copy = first_arm;
    copy->set_label("same_dynamics");
    v1::AlgorithmSpec* own_arm = spec->add_algorithms();
    *own_arm = first_arm;
    own_arm->set_label("own_system");
    v1::System own = spec->system();
    own.clear_schedule();
    for (double& a : *own.mutable_a()->mutable_data()) a *= 0.9;
    *own_arm->mutable_system() = own;
    const int arms = spec->algorithms_size();
    absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(*spec);
    ASSERT_TRUE(e.ok()) << file << ": " << e.status();
    RunOptions run;
    run.threads = 2;
    const std::vector<TrialResult> rs = RunExperiment(**e, run);
    ASSERT_EQ(rs.size(), static_cast<size_t>(3 * arms));
    for (int64_t t = 0; t < 3; ++t) {
      const std::vector<double>& first = rs[static_cast<size_t>(t)].cum_comparator_cost;
      for (int a = 1; a < arms; ++a) {
        const std::vector<double>& c = rs[static_cast<size_t>(a * 3 + t)].cum_comparator_cost;
        ASSERT_EQ(c.size(), first.size());
        const bool same = std::memcmp(c.data(), first.data(), c.size() * sizeof(double)) == 0;
        EXPECT_EQ(same, a != arms - 1) << file << " trial " << t << " arm " << a;
      }
    }
  }
}

TEST_F(StoreTest, ArmsOfATrialStoreTheirComparatorOnceAcrossCallsAndRestarts) {
  constexpr int kArms = 4, kOwn = 3, kTrialsN = 5;
  std::vector<std::vector<TrialResult>> arms(kArms);
  for (int64_t t = 0; t < kTrialsN; ++t) {
    std::vector<TrialResult> trial = ArmsOfTrial(t, kArms, kOwn);
    for (int a = 0; a < kArms; ++a) arms[a].push_back(trial[a]);
  }
  std::string job;
  {
    auto store = OpenOrDie(path_);
    job = store->CreateJob(NewJob("shared"))->id;
    // Each algorithm in its own call (its own task), the third one after a restart.
    ASSERT_TRUE(store->PutResults(job, arms[0]).get().ok());
    ASSERT_TRUE(store->PutResults(job, arms[1]).get().ok());
  }
  auto store = OpenOrDie(path_);
  ASSERT_TRUE(store->PutResults(job, arms[2]).get().ok());
  ASSERT_TRUE(store->PutResults(job, arms[3]).get().ok());
  // A re-delivery stores nothing new.
  ASSERT_TRUE(store->PutResults(job, arms[1]).get().ok());
  ASSERT_TRUE(store->Flush().ok());
  // One comparator per trial, and one more for the arm with its own.
  EXPECT_EQ(CountRows(path_, "comparators"), 2 * kTrialsN);
  std::vector<TrialResult> want;
  for (const auto& a : arms) want.insert(want.end(), a.begin(), a.end());
  ExpectAnswers(*store, job, want);
  EXPECT_TRUE(store->ListDigestConflicts(job)->empty());

  // Deleting the job deletes its comparators.
  ASSERT_TRUE(store->SetJobState(job, JobState::kSucceeded).ok());
  ASSERT_TRUE(store->DeleteJob(job).ok());
  EXPECT_EQ(CountRows(path_, "comparators"), 0);
}

TEST_F(StoreTest, ADamagedStoredComparatorDamagesItsArmsAndIsRepaired) {
  auto store = OpenOrDie(path_);
  const std::string job = store->CreateJob(NewJob("damaged comparator"))->id;
  std::vector<TrialResult> want;
  for (int64_t t = 0; t < 3; ++t) {
    std::vector<TrialResult> arms = ArmsOfTrial(t, 2);
    ASSERT_TRUE(store->PutResults(job, {arms[0]}).get().ok());
    want.insert(want.end(), arms.begin(), arms.end());
  }
  std::sort(want.begin(), want.end(), [](const TrialResult& a, const TrialResult& b) {
    return std::pair(a.algorithm, a.trial) < std::pair(b.algorithm, b.trial);
  });
  // Damage trial 1's comparator: one byte of its series, past the header.
  store.reset();
  RawExec(path_,
          "UPDATE comparators SET series = substr(series, 1, 30) || "
          "(CASE WHEN substr(series, 31, 1) = X'00' THEN X'01' ELSE X'00' END) || "
          "substr(series, 32) WHERE trial = 1");
  store = OpenOrDie(path_);
  // The arm not yet stored meets the damaged comparator: refused, naming the trial.
  std::vector<TrialResult> second;
  for (const TrialResult& r : want) {
    if (r.algorithm == 1) second.push_back(r);
  }
  absl::Status s = store->PutResults(job, second).get();
  EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss) << s;
  EXPECT_THAT(std::string(s.message()), HasSubstr("trial 1: the stored comparator"));
  EXPECT_EQ(store->CountResults(job)->count(1), 0u);  // the call stored nothing
  ASSERT_TRUE(store->PutResults(job, {second[0], second[2]}).get().ok());
  // Every reader sees the stored arm of trial 1 as damaged, and only it.
  absl::StatusOr<ResultsCheck> check = store->VerifyResults(job);
  ASSERT_TRUE(check.ok()) << check.status();
  ASSERT_EQ(check->damaged_total, 1);
  EXPECT_EQ(check->damaged[0].trial, 1);
  EXPECT_THAT(check->damaged[0].problem, HasSubstr("comparator: checksum mismatch"));
  std::vector<DamagedTrial> damaged;
  absl::StatusOr<std::vector<TrialResult>> rest =
      store->LoadResults(job, -1, kAllTrialFields, &damaged);
  ASSERT_TRUE(rest.ok()) << rest.status();
  EXPECT_EQ(rest->size(), 4u);
  ASSERT_EQ(damaged.size(), 1u);
  EXPECT_EQ(store->GetTrial(job, 0, 1).status().code(), absl::StatusCode::kDataLoss);
  // Repair: the damaged arm goes, and with it the comparator no arm refers to any more.
  ASSERT_EQ(*store->ReopenForRepair(job, {{0, 1}}), 1);
  ASSERT_TRUE(store->PutResults(job, {want[1], want[4]}).get().ok());  // (0, 1) and (1, 1)
  ExpectAnswers(*store, job, want);
  EXPECT_EQ(CountRows(path_, "comparators"), 3);
}

// A file of schema version 4 (every blob in format 2, holding its comparator) opens at
// version 5 and answers exactly as before; new arms of its trials then store the comparator
// apart, beside the old arms that keep theirs.
TEST_F(StoreTest, AVersion4StoreWithDataAnswersIdenticallyAfterTheMigration) {
  std::vector<TrialResult> want;
  for (int64_t t = 0; t < 4; ++t) {
    std::vector<TrialResult> arms = ArmsOfTrial(t, 3);
    want.insert(want.end(), arms.begin(), arms.end());
  }
  std::sort(want.begin(), want.end(), [](const TrialResult& a, const TrialResult& b) {
    return std::pair(a.algorithm, a.trial) < std::pair(b.algorithm, b.trial);
  });
  std::vector<TrialResult> old(want.begin(), want.begin() + 8);  // algorithms 0 and 1
  std::string job;
  {
    auto store = OpenOrDie(path_);
    job = store->CreateJob(NewJob("v4"))->id;
    ASSERT_TRUE(store->PutResults(job, old).get().ok());
  }
  ASSERT_TRUE(RewriteAsVersion4(path_));
  EXPECT_EQ(CountRows(path_, "comparators"), -1);  // no such table
  {
    sqlite3* db = nullptr;
    ASSERT_EQ(sqlite3_open_v2(path_.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
    sqlite3_stmt* st = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(db, "SELECT series FROM results", -1, &st, nullptr), SQLITE_OK);
    int rows = 0;
    while (sqlite3_step(st) == SQLITE_ROW) {
      ++rows;
      EXPECT_EQ(static_cast<const unsigned char*>(sqlite3_column_blob(st, 0))[4], 2);
    }
    EXPECT_EQ(rows, 8);
    sqlite3_finalize(st);
    sqlite3_close(db);
  }
  auto store = OpenOrDie(path_);
  ASSERT_NE(store, nullptr);
  ExpectAnswers(*store, job, old);
  // The third arm of each trial: its comparator goes apart (format 3), the old arms unchanged.
  ASSERT_TRUE(
      store->PutResults(job, std::vector<TrialResult>(want.begin() + 8, want.end())).get().ok());
  ASSERT_TRUE(store->Flush().ok());
  EXPECT_EQ(CountRows(path_, "comparators"), 4);
  ExpectAnswers(*store, job, want);
}

}  // namespace
}  // namespace alicebench
