// The regression tables (server/regress_store.h): suite, run and blessing round trips, the
// (suite, slot) key, paging, and a reopened or migrated database keeping them; and the ISA
// level of a run's platform fingerprint (server/fingerprint.h).
#include "server/regress_store.h"

#include <sqlite3.h>
#include <stdlib.h>

#include <filesystem>
#include <memory>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "gtest/gtest.h"
#include "server/fingerprint.h"
#include "server/store.h"
#include "tests/server/store_testing.h"
#include "worker/common/field_error.h"

namespace alicebench {
namespace {

namespace fs = std::filesystem;

class RegressStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "regress_store_test.XXXXXX").string();
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    path_ = (fs::path(dir_) / "alicebench.db").string();
    Open();
  }
  void TearDown() override {
    regress_.reset();
    store_.reset();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  void Open() {
    absl::StatusOr<std::unique_ptr<Store>> s = Store::Open(path_);
    ASSERT_TRUE(s.ok()) << s.status();
    store_ = std::move(*s);
    regress_ = std::make_unique<RegressStore>(store_.get());
  }
  void Reopen() {
    regress_.reset();
    store_.reset();
    Open();
  }

  static SuiteRecord Suite(const std::string& name) {
    SuiteRecord s;
    s.name = name;
    s.description = "two specs";
    s.specs = {{"a", std::string("spec\0a", 6), 0x1234}, {"b", "spec b", 0xfedcba9876543210ULL}};
    s.cells = {{"a", "alice", Metric::kRegretPath, 20, 0.05, 0.05},
               {"b", "alice", Metric::kStateNorm2, 10, 0.1, 0.01}};
    s.reference_arms = {"optimal"};
    return s;
  }

  RunRecord Run(const std::string& suite, const std::string& slot) {
    RunRecord r;
    r.suite = suite;
    r.slot = slot;
    r.code_version = "0.1.0+gtest";
    r.platform = {{"blas", "/usr/lib/libblas.so.3"}, {"compiler", "gcc 12"}};
    r.platform_digest = 42;
    return r;
  }

  std::string dir_, path_;
  std::unique_ptr<Store> store_;
  std::unique_ptr<RegressStore> regress_;
};

TEST_F(RegressStoreTest, SuiteRoundTripAndImmutability) {
  bool created = false;
  absl::StatusOr<SuiteRecord> s = regress_->CreateSuite(Suite("paper"), &created);
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_TRUE(created);
  EXPECT_EQ(s->digest, SuiteDigest(Suite("paper")));
  absl::StatusOr<SuiteRecord> got = regress_->GetSuite("paper");
  ASSERT_TRUE(got.ok()) << got.status();
  EXPECT_EQ(got->description, "two specs");
  ASSERT_EQ(got->specs.size(), 2u);
  EXPECT_EQ(got->specs[0].spec_bytes, std::string("spec\0a", 6));  // a BLOB, NUL kept
  EXPECT_EQ(got->specs[1].spec_hash, 0xfedcba9876543210ULL);
  ASSERT_EQ(got->cells.size(), 2u);
  EXPECT_EQ(got->cells[1].metric, Metric::kStateNorm2);
  EXPECT_EQ(got->cells[1].checkpoint, 10);
  EXPECT_EQ(got->cells[1].alpha, 0.01);
  EXPECT_EQ(got->reference_arms, std::vector<std::string>{"optimal"});
  EXPECT_EQ(got->digest, s->digest);

  // The same content again: the stored suite; other content under the name: refused.
  absl::StatusOr<SuiteRecord> again = regress_->CreateSuite(Suite("paper"), &created);
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_FALSE(created);
  SuiteRecord other = Suite("paper");
  other.cells[0].delta = 0.2;
  absl::StatusOr<SuiteRecord> refused = regress_->CreateSuite(other);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kAlreadyExists);
  ASSERT_TRUE(GetFieldError(refused.status()).has_value());
  EXPECT_EQ(GetFieldError(refused.status())->path, "suite.name");
  EXPECT_EQ(regress_->GetSuite("nope").status().code(), absl::StatusCode::kNotFound);
}

TEST_F(RegressStoreTest, RunIsUniquePerSuiteAndSlot) {
  ASSERT_TRUE(regress_->CreateSuite(Suite("paper")).ok());
  ASSERT_TRUE(regress_->CreateSuite(Suite("other")).ok());
  bool created = false;
  absl::StatusOr<RunRecord> r1 = regress_->CreateRun(Run("paper", "daily-2026-12-17"), &created);
  ASSERT_TRUE(r1.ok()) << r1.status();
  EXPECT_TRUE(created);
  EXPECT_EQ(r1->platform.at("blas"), "/usr/lib/libblas.so.3");
  EXPECT_EQ(r1->platform_digest, 42u);
  EXPECT_EQ(r1->job_ids, std::vector<std::string>(2, ""));  // one slot per spec, none yet
  absl::StatusOr<RunRecord> r2 = regress_->CreateRun(Run("paper", "daily-2026-12-17"), &created);
  ASSERT_TRUE(r2.ok()) << r2.status();
  EXPECT_FALSE(created);
  EXPECT_EQ(r2->id, r1->id);
  // Another slot, or the same slot of another suite: a new run.
  absl::StatusOr<RunRecord> r3 = regress_->CreateRun(Run("paper", "daily-2026-12-18"));
  absl::StatusOr<RunRecord> r4 = regress_->CreateRun(Run("other", "daily-2026-12-17"));
  ASSERT_TRUE(r3.ok() && r4.ok());
  EXPECT_NE(r3->id, r1->id);
  EXPECT_NE(r4->id, r1->id);
  EXPECT_EQ(regress_->CreateRun(Run("nope", "x")).status().code(), absl::StatusCode::kNotFound);

  // Racing creations of one slot all get the same run.
  std::vector<std::string> ids(8);
  std::vector<std::thread> threads;
  for (size_t i = 0; i < ids.size(); ++i) {
    threads.emplace_back([&, i] {
      absl::StatusOr<RunRecord> r = regress_->CreateRun(Run("paper", "raced"));
      ids[i] = r.ok() ? r->id : r.status().ToString();
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(std::set<std::string>(ids.begin(), ids.end()).size(), 1u) << ids[0];

  // The first job recorded for a spec stays.
  absl::StatusOr<std::string> j = regress_->SetRunJob(r1->id, 1, "job-1");
  ASSERT_TRUE(j.ok()) << j.status();
  EXPECT_EQ(*j, "job-1");
  EXPECT_EQ(*regress_->SetRunJob(r1->id, 1, "job-2"), "job-1");
  EXPECT_EQ(regress_->GetRun(r1->id)->job_ids, (std::vector<std::string>{"", "job-1"}));
  EXPECT_EQ(regress_->SetRunJob("run-nope", 0, "job-3").status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(RegressStoreTest, BlessingsAreLoggedAndTheLatestIsTheBaseline) {
  ASSERT_TRUE(regress_->CreateSuite(Suite("paper")).ok());
  const std::string a = regress_->CreateRun(Run("paper", "s1"))->id;
  const std::string b = regress_->CreateRun(Run("paper", "s2"))->id;
  EXPECT_EQ(*regress_->LatestBlessedRun("paper"), "");
  ASSERT_TRUE(regress_->Bless({a, "first baseline", "ann", 1000}).ok());
  ASSERT_TRUE(regress_->Bless({b, "new BLAS", "bob", 2000}).ok());
  EXPECT_EQ(*regress_->LatestBlessedRun("paper"), b);
  ASSERT_TRUE(regress_->Bless({a, "back to the old BLAS", "ann", 3000}).ok());
  EXPECT_EQ(*regress_->LatestBlessedRun("paper"), a);
  absl::StatusOr<std::vector<BlessingRecord>> log = regress_->Blessings(a);
  ASSERT_TRUE(log.ok()) << log.status();
  ASSERT_EQ(log->size(), 2u);
  EXPECT_EQ((*log)[0].reason, "first baseline");
  EXPECT_EQ((*log)[1].who, "ann");
  EXPECT_EQ((*log)[1].time_ms, 3000);
  EXPECT_EQ(regress_->Bless({"run-nope", "x", "y", 0}).status().code(),
            absl::StatusCode::kNotFound);
}

TEST_F(RegressStoreTest, ListRunsPagesNewestFirstPerSuite) {
  ASSERT_TRUE(regress_->CreateSuite(Suite("paper")).ok());
  ASSERT_TRUE(regress_->CreateSuite(Suite("other")).ok());
  std::vector<std::string> made;
  for (int i = 0; i < 5; ++i)
    made.push_back(regress_->CreateRun(Run("paper", std::to_string(i)))->id);
  ASSERT_TRUE(regress_->CreateRun(Run("other", "0")).ok());
  std::vector<std::string> listed;
  std::string token;
  int pages = 0;
  do {
    absl::StatusOr<RunPage> page = regress_->ListRuns("paper", 2, token);
    ASSERT_TRUE(page.ok()) << page.status();
    for (const RunRecord& r : page->runs) listed.push_back(r.id);
    token = page->next_page_token;
    ++pages;
  } while (!token.empty() && pages < 10);
  EXPECT_EQ(pages, 3);
  EXPECT_EQ(listed, std::vector<std::string>(made.rbegin(), made.rend()));
  absl::StatusOr<RunPage> all = regress_->ListRuns("", 0, "");
  ASSERT_TRUE(all.ok());
  EXPECT_EQ(all->runs.size(), 6u);
  // A token is bound to its suite filter.
  const std::string paper_token = regress_->ListRuns("paper", 2, "")->next_page_token;
  absl::StatusOr<RunPage> other = regress_->ListRuns("other", 2, paper_token);
  EXPECT_EQ(other.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(GetFieldError(other.status())->path, "page_token");
  EXPECT_EQ(regress_->ListRuns("paper", -1, "").status().code(),
            absl::StatusCode::kInvalidArgument);

  absl::StatusOr<SuitePage> suites = regress_->ListSuites(1, "");
  ASSERT_TRUE(suites.ok());
  ASSERT_EQ(suites->suites.size(), 1u);
  EXPECT_EQ(suites->suites[0].name, "paper");
  absl::StatusOr<SuitePage> rest = regress_->ListSuites(1, suites->next_page_token);
  ASSERT_TRUE(rest.ok());
  ASSERT_EQ(rest->suites.size(), 1u);
  EXPECT_EQ(rest->suites[0].name, "other");
  EXPECT_TRUE(rest->next_page_token.empty());
}

TEST_F(RegressStoreTest, AReopenedDatabaseKeepsEverything) {
  ASSERT_TRUE(regress_->CreateSuite(Suite("paper")).ok());
  const std::string id = regress_->CreateRun(Run("paper", "daily"))->id;
  ASSERT_TRUE(regress_->SetRunJob(id, 0, "job-a").ok());
  ASSERT_TRUE(regress_->Bless({id, "baseline", "ann", 0}).ok());
  Reopen();
  absl::StatusOr<SuiteRecord> s = regress_->GetSuite("paper");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_EQ(s->digest, SuiteDigest(Suite("paper")));
  absl::StatusOr<RunRecord> r = regress_->GetRun(id);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->slot, "daily");
  EXPECT_EQ(r->job_ids[0], "job-a");
  EXPECT_EQ(*regress_->LatestBlessedRun("paper"), id);
  // The slot is still taken after the restart.
  EXPECT_EQ(regress_->CreateRun(Run("paper", "daily"))->id, id);
}

TEST_F(RegressStoreTest, AVersion1DatabaseIsMigrated) {
  // A store as version 1 left it: without the regression tables (nor the later ones).
  Reopen();
  regress_.reset();
  store_.reset();
  ASSERT_TRUE(testing::RewriteAsVersion4(
      path_,
      "DROP TABLE compacted_cells; DROP TABLE compacted_curves; "
      "DROP TABLE compacted_jobs; DROP TABLE task_times; "
      "DROP TABLE blessings; DROP TABLE run_jobs; DROP TABLE runs; "
      "DROP TABLE suite_cells; DROP TABLE suite_specs; DROP TABLE suites; "
      "PRAGMA user_version = 1;"));
  sqlite3* db = nullptr;
  Open();
  ASSERT_TRUE(regress_->CreateSuite(Suite("paper")).ok());
  EXPECT_TRUE(regress_->CreateRun(Run("paper", "daily")).ok());
  // Every later migration ran too: the file is at this binary's version.
  regress_.reset();
  store_.reset();
  ASSERT_EQ(sqlite3_open_v2(path_.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &st, nullptr), SQLITE_OK);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  EXPECT_EQ(sqlite3_column_int64(st, 0), Store::SchemaVersion());
  sqlite3_finalize(st);
  sqlite3_close(db);
}

TEST(FingerprintTest, IsaLevelsFollowThePsAbi) {
  const std::string v1 = "fpu cx8 cmov mmx fxsr sse sse2 syscall lm";
  const std::string v2 = v1 + " pni ssse3 cx16 sse4_1 sse4_2 popcnt lahf_lm";
  const std::string v3_but_lzcnt = v2 + " fma movbe xsave avx f16c bmi1 avx2 bmi2";
  EXPECT_EQ(X86IsaLevel("fpu sse sse2"), "unknown");
  EXPECT_EQ(X86IsaLevel(v1), "x86-64-v1");
  EXPECT_EQ(X86IsaLevel(v2), "x86-64-v2");
  EXPECT_EQ(X86IsaLevel(v3_but_lzcnt), "x86-64-v2");
  EXPECT_EQ(X86IsaLevel(v3_but_lzcnt + " abm"), "x86-64-v3");
  EXPECT_EQ(X86IsaLevel(v3_but_lzcnt + " abm avx512f avx512bw avx512cd avx512dq"), "x86-64-v3");
  EXPECT_EQ(X86IsaLevel(v3_but_lzcnt + " abm avx512f avx512bw avx512cd avx512dq avx512vl"),
            "x86-64-v4");
  const PlatformFingerprint& p = ThisPlatform();
  EXPECT_EQ(p.digest, FingerprintDigest(p.values));
  EXPECT_EQ(p.values.count("cpu.isa_level"), 1u);
}

}  // namespace
}  // namespace alicebench
