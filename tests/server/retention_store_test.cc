// The store's side of retention (server/store.h, Retention) and the compacted forms'
// encodings (server/compacted.h): a compacted job keeps its rows' columns and refuses the
// queries that need its series; compaction is idempotent, only of a SUCCEEDED job, and gives
// its pages back on a file with a free-page map; a database at the schema before retention is
// migrated (and, made without auto_vacuum, keeps its free pages for later writes); the blobs
// round-trip bit for bit and refuse damage.
#include <sqlite3.h>
#include <stdlib.h>

#include <bit>
#include <cmath>
#include <filesystem>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "server/compacted.h"
#include "server/store.h"
#include "tests/server/store_testing.h"
#include "tests/server/trial_testing.h"

namespace alicebench {
namespace {

namespace fs = std::filesystem;
using testing::MakeTrial;

constexpr int kCheckpoints = 1000;
constexpr int kTrials = 20;

class RetentionStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::string tmpl = (fs::temp_directory_path() / "retention_store_test.XXXXXX").string();
    ASSERT_NE(mkdtemp(tmpl.data()), nullptr);
    dir_ = tmpl;
    path_ = (fs::path(dir_) / "alicebench.db").string();
    Open();
  }
  void TearDown() override {
    store_.reset();
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  void Open() {
    absl::StatusOr<std::unique_ptr<Store>> s = Store::Open(path_);
    ASSERT_TRUE(s.ok()) << s.status();
    store_ = std::move(*s);
  }

  // A SUCCEEDED job of two algorithms x kTrials trials of kCheckpoints checkpoints.
  std::string FinishedJob(const std::string& name) {
    JobRecord j;
    j.name = name;
    j.spec_bytes = "spec";
    absl::StatusOr<JobRecord> job = store_->CreateJob(j);
    EXPECT_TRUE(job.ok()) << job.status();
    std::vector<TrialResult> results;
    for (int a = 0; a < 2; ++a) {
      for (int t = 0; t < kTrials; ++t) results.push_back(MakeTrial(a, t, kCheckpoints));
    }
    EXPECT_TRUE(store_->PutResults(job->id, std::move(results)).get().ok());
    EXPECT_TRUE(store_->SetJobState(job->id, JobState::kSucceeded).ok());
    return job->id;
  }

  static Store::JobCompaction SomeCompaction() {
    Store::JobCompaction c;
    c.curves.push_back({0, "regret_path", "curve blob"});
    c.cells.push_back({1, 20, "cell blob"});
    return c;
  }

  std::string dir_, path_;
  std::unique_ptr<Store> store_;
};

TEST_F(RetentionStoreTest, ACompactedJobKeepsItsRowsAndRefusesItsSeries) {
  const std::string id = FinishedJob("old");
  const std::string other = FinishedJob("kept");
  absl::StatusOr<TrialPage> rows_before = store_->ListTrials(id, -1, 1000, "");
  ASSERT_TRUE(rows_before.ok());
  EXPECT_EQ(store_->GetCompaction(id)->has_value(), false);
  const int64_t before = *store_->JobBytes(id);

  bool compacted = false;
  absl::StatusOr<Store::CompactionInfo> info = store_->CompactJob(id, SomeCompaction(), &compacted);
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_TRUE(compacted);
  EXPECT_EQ(info->bytes_before, before);
  // Every series blob went; the rows, the two blobs given, and their columns stay.
  EXPECT_EQ(info->bytes_after, 2 * kTrials * Store::kResultRowBytes + 10 + 9);
  EXPECT_EQ(*store_->JobBytes(id), info->bytes_after);
  EXPECT_EQ(*store_->CompactedCurve(id, 0, "regret_path"), "curve blob");
  EXPECT_EQ(*store_->CompactedCell(id, 1, 20), "cell blob");
  EXPECT_EQ(store_->CompactedCell(id, 1, 21).status().code(), absl::StatusCode::kNotFound);

  absl::StatusOr<TrialPage> rows_after = store_->ListTrials(id, -1, 1000, "");
  ASSERT_TRUE(rows_after.ok());
  ASSERT_EQ(rows_after->trials.size(), rows_before->trials.size());
  for (size_t i = 0; i < rows_after->trials.size(); ++i) {
    const TrialSummary &a = rows_after->trials[i], &b = rows_before->trials[i];
    EXPECT_EQ(a.problem, "");
    EXPECT_EQ(a.digest, b.digest);
    EXPECT_EQ(a.outcome, b.outcome);
    EXPECT_EQ(a.checkpoints, b.checkpoints);
    EXPECT_EQ(std::bit_cast<uint64_t>(a.final_cost), std::bit_cast<uint64_t>(b.final_cost));
  }
  absl::StatusOr<std::vector<TrialSummary>> rows = store_->ResultRows(id, 1);
  ASSERT_TRUE(rows.ok());
  EXPECT_EQ(rows->size(), static_cast<size_t>(kTrials));

  for (absl::Status s : {store_->LoadResults(id).status(), store_->GetTrial(id, 0, 0).status(),
                         store_->ReopenForRepair(id, {{0, 0}}).status()}) {
    EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;
    EXPECT_TRUE(absl::StrContains(s.message(), "is compacted")) << s;
  }
  EXPECT_TRUE(store_->LoadResults(other).ok());
  // Verification leaves the compacted rows out (they have no blob), and finds nothing wrong.
  absl::StatusOr<ResultsCheck> check = store_->VerifyResults();
  ASSERT_TRUE(check.ok());
  EXPECT_EQ(check->blobs, 2 * kTrials);  // the other job's
  EXPECT_EQ(check->damaged_total, 0);
  EXPECT_EQ(*store_->Check(), "ok");

  // A second compaction changes nothing.
  absl::StatusOr<Store::CompactionInfo> again = store_->CompactJob(id, {}, &compacted);
  ASSERT_TRUE(again.ok());
  EXPECT_FALSE(compacted);
  EXPECT_EQ(again->time_ms, info->time_ms);
  EXPECT_EQ(again->bytes_after, info->bytes_after);

  // A new file has a free-page map: the series' pages go back to the file system.
  const Store::FileBytes file = *store_->DatabaseBytes();
  EXPECT_GT(file.free, 0);
  absl::StatusOr<int64_t> reclaimed = store_->ReclaimFreePages();
  ASSERT_TRUE(reclaimed.ok()) << reclaimed.status();
  EXPECT_EQ(*reclaimed, file.free);
  EXPECT_EQ(store_->DatabaseBytes()->free, 0);
  EXPECT_EQ(store_->DatabaseBytes()->total, file.total - file.free);

  // Still compacted, and still answering, after a restart.
  store_.reset();
  Open();
  EXPECT_TRUE(store_->GetCompaction(id)->has_value());
  EXPECT_EQ(store_->ListTrials(id, -1, 1000, "")->trials.size(), rows_before->trials.size());
}

TEST_F(RetentionStoreTest, OnlyASucceededJobIsCompacted) {
  JobRecord j;
  j.name = "running";
  j.spec_bytes = "spec";
  j.state = JobState::kRunning;
  const std::string id = store_->CreateJob(j)->id;
  absl::Status s = store_->CompactJob(id, SomeCompaction()).status();
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition) << s;
  EXPECT_FALSE(store_->GetCompaction(id)->has_value());
  EXPECT_EQ(store_->CompactedCurve(id, 0, "regret_path").status().code(),
            absl::StatusCode::kNotFound);  // nothing of it was stored
  EXPECT_EQ(store_->CompactJob("job-none", {}).status().code(), absl::StatusCode::kNotFound);
}

TEST_F(RetentionStoreTest, ADatabaseBeforeRetentionIsMigrated) {
  const std::string id = FinishedJob("old");
  store_.reset();
  // The schema before retention, in a file made without a free-page map (as every file before
  // retention was): its tables dropped, the version one lower, auto_vacuum off.
  ASSERT_TRUE(testing::RewriteAsVersion4(
      path_,
      "DROP TABLE compacted_cells; DROP TABLE compacted_curves; DROP TABLE compacted_jobs; "
      "PRAGMA auto_vacuum = NONE; VACUUM; PRAGMA user_version = 3;"));
  Open();
  EXPECT_FALSE(store_->GetCompaction(id)->has_value());
  EXPECT_TRUE(store_->LoadResults(id).ok());
  ASSERT_TRUE(store_->CompactJob(id, SomeCompaction()).ok());
  EXPECT_TRUE(store_->GetCompaction(id)->has_value());
  // Without a free-page map the pages stay in the file, free for later writes.
  const Store::FileBytes file = *store_->DatabaseBytes();
  EXPECT_GT(file.free, 0);
  EXPECT_EQ(*store_->ReclaimFreePages(), 0);
  EXPECT_EQ(store_->DatabaseBytes()->total, file.total);
}

TEST(CompactedFormsTest, CurvesAndCellValuesRoundTripBitForBit) {
  AlgorithmCurve c;
  c.trials = 7;
  c.outcomes = {5, 1, 1};
  c.steps = {1, 2, 3};
  const double inf = std::numeric_limits<double>::infinity();
  c.quantiles = {{1.0, -0.0, inf}, {2.0, 3.0, std::nan("7")}, {4.0, 5.0, 6.0}};
  c.median_lo = {0.5, 1.5, 2.5};
  c.median_hi = {9.0, inf, 10.0};
  const CurveRequest req = MaterialisedCurveRequest();
  const std::string blob = EncodeCurve(c, req);
  absl::StatusOr<StoredCurve> back = DecodeCurve(blob);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->levels, req.quantiles);
  EXPECT_EQ(back->ci_level, req.ci_level);
  EXPECT_EQ(back->curve.trials, 7);
  EXPECT_EQ(back->curve.outcomes.diverged, 1);
  EXPECT_EQ(EncodeCurve(back->curve, req), blob);  // every bit pattern kept (-0.0, NaN payload)
  // Any change of a byte, and any truncation, is DataLoss.
  for (size_t i = 0; i < blob.size(); ++i) {
    std::string bad = blob;
    bad[i] ^= 0x01;
    EXPECT_EQ(DecodeCurve(bad).status().code(), absl::StatusCode::kDataLoss) << i;
    EXPECT_EQ(DecodeCurve(blob.substr(0, i)).status().code(), absl::StatusCode::kDataLoss) << i;
  }

  std::vector<TrialResult> trials = {MakeTrial(0, 3, 30), MakeTrial(0, 9, 30)};
  trials[1].x_norm2.resize(10);  // shorter than the column: NaN
  const CellValues v = CellValuesOf(trials, 20);
  const std::string cells = EncodeCellValues(v);
  absl::StatusOr<CellValues> w = DecodeCellValues(cells);
  ASSERT_TRUE(w.ok()) << w.status();
  EXPECT_EQ(EncodeCellValues(*w), cells);
  EXPECT_EQ(w->column, 20);
  ASSERT_EQ(w->trials.size(), 2u);
  EXPECT_EQ(w->trials[0].first, 3);
  EXPECT_EQ(std::bit_cast<uint64_t>(w->trials[0].second[0]),
            std::bit_cast<uint64_t>(trials[0].cum_cost[20]));
  EXPECT_TRUE(std::isnan(w->trials[1].second[2]));
  std::string bad = cells;
  bad[30] ^= 0x40;
  EXPECT_EQ(DecodeCellValues(bad).status().code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(DecodeCellValues(blob).status().code(), absl::StatusCode::kDataLoss);  // a curve

  // The rebuilt trials hold the stored values at the column, with the rows' outcome and digest.
  std::vector<TrialSummary> rows(2);
  rows[0].trial = 3;
  rows[0].digest = 0xabc;
  rows[1].trial = 9;
  rows[1].outcome = Outcome::kDiverged;
  rows[1].failure_step = 15;
  absl::StatusOr<std::vector<TrialResult>> rebuilt = TrialsAtCell(0, *w, rows);
  ASSERT_TRUE(rebuilt.ok()) << rebuilt.status();
  ASSERT_EQ(rebuilt->size(), 2u);
  EXPECT_EQ((*rebuilt)[0].digest, 0xabcu);
  EXPECT_EQ((*rebuilt)[0].cum_cost.size(), 21u);
  EXPECT_EQ(std::bit_cast<uint64_t>((*rebuilt)[0].cum_comparator_cost[20]),
            std::bit_cast<uint64_t>(trials[0].cum_comparator_cost[20]));
  EXPECT_EQ((*rebuilt)[1].failure_step, 15);
  rows[1].trial = 10;  // no value stored
  EXPECT_EQ(TrialsAtCell(0, *w, rows).status().code(), absl::StatusCode::kDataLoss);
}

}  // namespace
}  // namespace alicebench
