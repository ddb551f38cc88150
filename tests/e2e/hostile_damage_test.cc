// End to end: stored results damaged on disk, behind SQLite's back. A real server on an
// ephemeral 127.0.0.1 port with a real SQLite file runs a job and stops; 8 bytes of two trials'
// blobs are overwritten through a raw SQLite connection; the restarted server must name both
// trials in `Check`, answer GetCurves, Compare and ListTrials for the rest of the job (the two
// left out and counted), and `RepairJob` must recompute exactly those two through the job's
// normal tasks, so that every answer then equals that of an undamaged run of the same spec bit
// for bit.
#include <sqlite3.h>

#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "client/service_client.h"
#include "google/protobuf/util/field_comparator.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "server/server.h"
#include "tests/e2e/e2e_util.h"

namespace alicebench {
namespace {

using google::protobuf::util::DefaultFieldComparator;
using google::protobuf::util::MessageDifferencer;
using testing::SmallSpec;
using testing::TempDir;

// Bit for bit, except that a NaN (a median CI with too few trials) equals a NaN.
bool Same(const google::protobuf::Message& a, const google::protobuf::Message& b) {
  DefaultFieldComparator exact;
  exact.set_float_comparison(DefaultFieldComparator::EXACT);
  exact.set_treat_nan_as_equal(true);
  MessageDifferencer d;
  d.set_field_comparator(&exact);
  return d.Compare(a, b);
}

// 12 trials x 2 algorithms (alice, optimal) x 80 steps: a fraction of a second to run.
constexpr int64_t kTrials = 12;
constexpr int64_t kHorizon = 80;
constexpr int kDamageBytes = 8;
// Bounds every wait of this test: a job of this size takes well under a second.
constexpr absl::Duration kJobTimeout = absl::Seconds(60);

// The two trials damaged, and where: alice's in its series payload, optimal's over the
// digest field of its blob's header (so the digest the blob carries is damaged as well).
struct Damage {
  const char* algorithm;
  int algorithm_index;
  int64_t trial;
  int offset;
};
const Damage kDamages[] = {{"alice", 0, 3, 120}, {"optimal", 1, 7, 32}};

bool Terminal(v1::Job::State s) {
  return s == v1::Job::SUCCEEDED || s == v1::Job::FAILED || s == v1::Job::CANCELLED;
}

std::string IdOf(const std::string& name) { return name.substr(name.find('/') + 1); }

// Overwrites n bytes of the blob of (job, algorithm, trial) at `offset`, each XOR 0x5A.
void DamageBlob(const std::string& db_path, const std::string& job_id, int algorithm,
                int64_t trial, int offset, int n) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(db_path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* st = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db,
                               "SELECT r.rowid FROM results r JOIN jobs j ON j.seq = r.job_seq "
                               "WHERE j.id = ?1 AND r.algorithm = ?2 AND r.trial = ?3",
                               -1, &st, nullptr),
            SQLITE_OK);
  sqlite3_bind_text(st, 1, job_id.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_int(st, 2, algorithm);
  sqlite3_bind_int64(st, 3, trial);
  ASSERT_EQ(sqlite3_step(st), SQLITE_ROW);
  const sqlite3_int64 rowid = sqlite3_column_int64(st, 0);
  sqlite3_finalize(st);
  sqlite3_blob* blob = nullptr;
  ASSERT_EQ(sqlite3_blob_open(db, "main", "results", "series", rowid, 1, &blob), SQLITE_OK);
  ASSERT_LE(offset + n, sqlite3_blob_bytes(blob));
  std::string bytes(n, '\0');
  ASSERT_EQ(sqlite3_blob_read(blob, bytes.data(), n, offset), SQLITE_OK);
  for (char& c : bytes) c = static_cast<char>(c ^ 0x5A);
  ASSERT_EQ(sqlite3_blob_write(blob, bytes.data(), n, offset), SQLITE_OK);
  sqlite3_blob_close(blob);
  ASSERT_EQ(sqlite3_close(db), SQLITE_OK);
}

// Every query whose answer is compared with the undamaged run's.
std::vector<v1::GetCurvesRequest> CurveQueries(const std::string& job) {
  std::vector<v1::GetCurvesRequest> out;
  for (v1::Metric m : {v1::REGRET_PATH, v1::STATE_NORM2, v1::INPUT_NORM2, v1::CUM_COST}) {
    v1::GetCurvesRequest req;
    req.set_job(job);
    req.set_metric(m);
    for (double q : {0.1, 0.5, 0.9}) req.add_quantiles(q);
    out.push_back(req);
  }
  v1::GetCurvesRequest one;
  one.set_job(job);
  one.add_algorithms("alice");
  out.push_back(one);
  return out;
}

class HostileDamageTest : public ::testing::Test {
 protected:
  void Start(const std::string& db) {
    ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.db = db;
    c.threads = 2;
    c.watch_interval_ms = 20;
    // Off, so the answers right after the job are read from the store as after a restart.
    c.results_cache_mb = 0;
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

  std::string Submit(const v1::ExperimentSpec& spec) {
    v1::CreateJobRequest req;
    *req.mutable_spec() = spec;
    absl::StatusOr<v1::Job> j = client_->CreateJob(req);
    EXPECT_TRUE(j.ok()) << j.status();
    return j.ok() ? j->name() : "";
  }
  v1::Job Wait(const std::string& name) {
    const auto deadline = std::chrono::steady_clock::now() + absl::ToChronoSeconds(kJobTimeout);
    while (std::chrono::steady_clock::now() < deadline) {
      absl::StatusOr<v1::Job> j = client_->WaitJob(name, absl::Seconds(10));
      EXPECT_TRUE(j.ok()) << j.status();
      if (!j.ok() || Terminal(j->state())) return j.ok() ? *j : v1::Job();
    }
    ADD_FAILURE() << name << " did not end within " << kJobTimeout;
    return v1::Job();
  }
  std::vector<v1::GetCurvesResponse> Curves(const std::string& job) {
    std::vector<v1::GetCurvesResponse> out;
    for (const v1::GetCurvesRequest& req : CurveQueries(job)) {
      absl::StatusOr<v1::GetCurvesResponse> r = client_->GetCurves(req);
      EXPECT_TRUE(r.ok()) << r.status();
      out.push_back(r.ok() ? *r : v1::GetCurvesResponse());
      out.back().clear_job();  // the only field that names the job
    }
    return out;
  }
  std::vector<v1::TrialSummary> Trials(const std::string& job) {
    v1::ListTrialsRequest req;
    req.set_job(job);
    req.set_page_size(5);  // several pages
    std::vector<v1::TrialSummary> out;
    for (int pages = 0; pages < 100; ++pages) {
      absl::StatusOr<v1::ListTrialsResponse> r = client_->ListTrials(req);
      EXPECT_TRUE(r.ok()) << r.status();
      if (!r.ok()) break;
      out.insert(out.end(), r->trials().begin(), r->trials().end());
      if (r->next_page_token().empty()) break;
      req.set_page_token(r->next_page_token());
    }
    return out;
  }
  absl::StatusOr<v1::Trial> Trial(const std::string& job, const std::string& algorithm,
                                  int64_t trial) {
    v1::GetTrialRequest req;
    req.set_job(job);
    req.set_algorithm(algorithm);
    req.set_trial(trial);
    return client_->GetTrial(req);
  }

  TempDir dir_;
  std::unique_ptr<ServiceServer> server_;
  std::unique_ptr<ServiceClient> client_;
};

TEST_F(HostileDamageTest, DamagedTrialsAreNamedLeftOutAndRepairedBitForBit) {
  const v1::ExperimentSpec spec = SmallSpec(kTrials, kHorizon, /*seed=*/91);

  // The reference: the same spec, run undamaged in a database of its own.
  Start(dir_.File("reference.db"));
  const std::string ref_job = Submit(spec);
  ASSERT_EQ(Wait(ref_job).state(), v1::Job::SUCCEEDED);
  const std::vector<v1::GetCurvesResponse> ref_curves = Curves(ref_job);
  const std::vector<v1::TrialSummary> ref_trials = Trials(ref_job);
  ASSERT_EQ(ref_trials.size(), static_cast<size_t>(2 * kTrials));
  std::vector<v1::Trial> ref_damaged;  // the reference's copies of the trials to be damaged
  for (const Damage& d : kDamages) {
    absl::StatusOr<v1::Trial> t = Trial(ref_job, d.algorithm, d.trial);
    ASSERT_TRUE(t.ok()) << t.status();
    ref_damaged.push_back(*t);
  }
  Stop();

  // The job, run, the server stopped, two of its blobs damaged.
  const std::string db = dir_.File("damaged.db");
  Start(db);
  const std::string job = Submit(spec);
  ASSERT_EQ(Wait(job).state(), v1::Job::SUCCEEDED);
  ASSERT_EQ(Trials(job).size(), ref_trials.size());
  Stop();
  for (const Damage& d : kDamages) {
    DamageBlob(db, IdOf(job), d.algorithm_index, d.trial, d.offset, kDamageBytes);
  }

  Start(db);  // start-up reads no blob's content: it starts
  absl::StatusOr<v1::CheckResponse> check = client_->Check();
  ASSERT_TRUE(check.ok()) << check.status();
  EXPECT_FALSE(check->ok());
  EXPECT_EQ(check->blobs_checked(), 2 * kTrials);
  ASSERT_EQ(check->damaged_total(), 2);
  ASSERT_EQ(check->damaged_size(), 2);
  for (int i = 0; i < 2; ++i) {
    const v1::DamagedTrial& got = check->damaged(i);
    EXPECT_EQ(got.job(), job);
    EXPECT_EQ(got.algorithm(), kDamages[i].algorithm);
    EXPECT_EQ(got.trial(), kDamages[i].trial);
    EXPECT_FALSE(got.problem().empty());
    EXPECT_TRUE(absl::StrContains(check->problems(i),
                                  absl::StrCat(job, " algorithm ", kDamages[i].algorithm,
                                               " trial ", kDamages[i].trial)))
        << check->problems(i);
  }
  absl::StatusOr<v1::CheckResponse> one = client_->Check(job);
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_EQ(one->damaged_total(), 2);

  // GetCurves: the rest of the job, the two left out and counted.
  for (const v1::GetCurvesRequest& req : CurveQueries(job)) {
    absl::StatusOr<v1::GetCurvesResponse> r = client_->GetCurves(req);
    ASSERT_TRUE(r.ok()) << r.status();
    for (const v1::AlgorithmCurve& c : r->curves()) {
      const int64_t damaged = c.label() == "alice" || c.label() == "optimal" ? 1 : 0;
      EXPECT_EQ(c.trials(), kTrials - damaged) << c.label();
      EXPECT_EQ(c.outcomes().data_loss(), damaged) << c.label();
      EXPECT_EQ(c.outcomes().ok() + c.outcomes().diverged() + c.outcomes().algorithm_failed(),
                kTrials - damaged)
          << c.label();
      ASSERT_EQ(c.damaged_trials_size(), 1) << c.label();
      EXPECT_EQ(c.damaged_trials(0), c.label() == "alice" ? 3 : 7);
    }
    ASSERT_EQ(r->warnings_size(), r->curves_size());
    EXPECT_TRUE(absl::StrContains(r->warnings(0), "trial 3")) << r->warnings(0);
  }
  // Compare: pairs over the trials both sides still have.
  {
    v1::CompareRequest req;
    req.set_job(job);
    req.set_algorithm_a("alice");
    req.set_algorithm_b("optimal");
    absl::StatusOr<v1::CompareResponse> r = client_->Compare(req);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->pairs(), kTrials - 2);
    EXPECT_EQ(r->damaged_a(), 1);
    EXPECT_EQ(r->damaged_b(), 1);
    EXPECT_EQ(r->warnings_size(), 2);
  }
  // ListTrials and GetTrial: DATA_LOSS for those two only.
  {
    const std::vector<v1::TrialSummary> trials = Trials(job);
    ASSERT_EQ(trials.size(), ref_trials.size());
    for (size_t i = 0; i < trials.size(); ++i) {
      const v1::TrialSummary& t = trials[i];
      bool damaged = false;
      for (const Damage& d : kDamages) damaged |= t.algorithm() == d.algorithm && t.trial() == d.trial;
      EXPECT_EQ(t.outcome() == v1::DATA_LOSS, damaged) << t.algorithm() << " " << t.trial();
      EXPECT_EQ(t.problem().empty(), !damaged) << t.algorithm() << " " << t.trial();
      if (!damaged) {
        EXPECT_TRUE(Same(t, ref_trials[i])) << t.ShortDebugString();
      }
    }
    for (const Damage& d : kDamages) {
      EXPECT_EQ(Trial(job, d.algorithm, d.trial).status().code(), absl::StatusCode::kDataLoss);
      EXPECT_TRUE(Trial(job, d.algorithm, d.trial + 1).ok());
    }
  }

  // A running job is not repaired.
  {
    const std::string busy = Submit(SmallSpec(2000, 2000, /*seed=*/5));
    absl::StatusOr<v1::RepairJobResponse> r = client_->RepairJob(busy, false);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kFailedPrecondition) << r.status();
    ASSERT_TRUE(client_->CancelJob(busy).ok());
    EXPECT_EQ(Wait(busy).state(), v1::Job::CANCELLED);
  }
  // validate_only lists them and changes nothing.
  {
    absl::StatusOr<v1::RepairJobResponse> r = client_->RepairJob(job, /*validate_only=*/true);
    ASSERT_TRUE(r.ok()) << r.status();
    EXPECT_EQ(r->repaired_size(), 2);
    EXPECT_EQ(r->job().state(), v1::Job::SUCCEEDED);
    EXPECT_EQ(client_->Check()->damaged_total(), 2);
  }

  // The repair: exactly those two, recomputed through the job's tasks.
  absl::StatusOr<v1::RepairJobResponse> repair = client_->RepairJob(job, false);
  ASSERT_TRUE(repair.ok()) << repair.status();
  ASSERT_EQ(repair->repaired_size(), 2);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(repair->repaired(i).algorithm(), kDamages[i].algorithm);
    EXPECT_EQ(repair->repaired(i).trial(), kDamages[i].trial);
  }
  const v1::Job repaired = Wait(job);
  EXPECT_EQ(repaired.state(), v1::Job::SUCCEEDED);
  EXPECT_EQ(repaired.progress().trials_done(), 2 * kTrials);

  auto expect_as_undamaged = [&](const std::string& when) {
    absl::StatusOr<v1::CheckResponse> after = client_->Check();
    ASSERT_TRUE(after.ok()) << after.status();
    EXPECT_TRUE(after->ok()) << when << ": " << after->ShortDebugString();
    const std::vector<v1::GetCurvesResponse> curves = Curves(job);
    ASSERT_EQ(curves.size(), ref_curves.size());
    for (size_t i = 0; i < curves.size(); ++i) {
      EXPECT_TRUE(Same(curves[i], ref_curves[i]))
          << when << ", query " << i << ":\n"
          << curves[i].ShortDebugString() << "\nundamaged run:\n"
          << ref_curves[i].ShortDebugString();
    }
    // Every trial's digest (the recomputed two included) is the undamaged run's.
    const std::vector<v1::TrialSummary> trials = Trials(job);
    ASSERT_EQ(trials.size(), ref_trials.size());
    for (size_t i = 0; i < trials.size(); ++i) {
      EXPECT_TRUE(Same(trials[i], ref_trials[i]))
          << when << ": " << trials[i].ShortDebugString() << "\nundamaged run:\n"
          << ref_trials[i].ShortDebugString();
    }
    for (size_t i = 0; i < std::size(kDamages); ++i) {
      absl::StatusOr<v1::Trial> t = Trial(job, kDamages[i].algorithm, kDamages[i].trial);
      ASSERT_TRUE(t.ok()) << t.status();
      EXPECT_TRUE(Same(*t, ref_damaged[i])) << when;
    }
  };
  expect_as_undamaged("after the repair");
  Stop();
  Start(db);
  expect_as_undamaged("after a restart");
}

// A repaired CANCELLED job goes back to CANCELLED, with the trials it had (the repaired one
// bit for bit as an undamaged run stores it), not completed.
TEST_F(HostileDamageTest, ARepairedCancelledJobStaysCancelledWithTheTrialsItHad) {
  const v1::ExperimentSpec spec = SmallSpec(400, 400, /*seed=*/17);
  const std::string db = dir_.File("cancelled.db");
  Start(db);
  const std::string job = Submit(spec);
  // Cancel once some trials are stored.
  const auto deadline = std::chrono::steady_clock::now() + absl::ToChronoSeconds(kJobTimeout);
  for (;;) {
    absl::StatusOr<v1::Job> j = client_->GetJob(job);
    ASSERT_TRUE(j.ok()) << j.status();
    if (j->progress().algorithms(0).trials_done() > 0) break;
    ASSERT_LT(std::chrono::steady_clock::now(), deadline) << "no trial stored";
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_TRUE(client_->CancelJob(job).ok());
  const v1::Job cancelled = Wait(job);
  ASSERT_EQ(cancelled.state(), v1::Job::CANCELLED);
  const int64_t done = cancelled.progress().trials_done();
  ASSERT_LT(done, 2 * 400) << "cancelled too late to tell a repair from a completion";
  const std::vector<v1::TrialSummary> before = Trials(job);
  ASSERT_FALSE(before.empty());
  const v1::TrialSummary victim = before.front();
  Stop();
  DamageBlob(db, IdOf(job), victim.algorithm() == "alice" ? 0 : 1, victim.trial(), 100,
             kDamageBytes);

  Start(db);
  ASSERT_EQ(client_->Check()->damaged_total(), 1);
  absl::StatusOr<v1::RepairJobResponse> r = client_->RepairJob(job, false);
  ASSERT_TRUE(r.ok()) << r.status();
  ASSERT_EQ(r->repaired_size(), 1);
  const v1::Job after = Wait(job);
  EXPECT_EQ(after.state(), v1::Job::CANCELLED);
  EXPECT_EQ(after.progress().trials_done(), done);
  EXPECT_TRUE(client_->Check()->ok());
  const std::vector<v1::TrialSummary> now = Trials(job);
  ASSERT_EQ(now.size(), before.size());
  for (size_t i = 0; i < now.size(); ++i) {
    EXPECT_TRUE(Same(now[i], before[i])) << now[i].ShortDebugString();
  }
}

}  // namespace
}  // namespace alicebench
