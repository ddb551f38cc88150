#include "server/regress_store.h"

#include <sqlite3.h>

#include <limits>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "server/page_token.h"
#include "server/sqlite.h"
#include "worker/common/clock.h"
#include "worker/common/field_error.h"
#include "worker/common/fnv.h"
#include "worker/common/status_macros.h"

namespace alicebench {

using sqlite::Conn;
using sqlite::Stmt;

std::string NewRunId() { return NewRandomId("run"); }

namespace {

// One field of the digest: its length, then its bytes, so no two contents concatenate alike.
void Mix(uint64_t* h, std::string_view bytes) {
  FnvMixWord(h, bytes.size());
  *h = FnvBytes(bytes, *h);
}

absl::StatusOr<int> PageSize(int page_size) {
  if (page_size < 0) {
    return FieldError(absl::StatusCode::kInvalidArgument, "page_size",
                      absl::StrCat(page_size, " is negative"));
  }
  if (page_size == 0) return Store::kDefaultPageSize;
  return std::min(page_size, Store::kMaxPageSize);
}

std::string EncodePlatform(const std::map<std::string, std::string>& platform) {
  std::string out;
  for (const auto& [k, v] : platform) absl::StrAppend(&out, k, "=", v, "\n");
  return out;
}

std::map<std::string, std::string> DecodePlatform(const std::string& text) {
  std::map<std::string, std::string> out;
  for (absl::string_view line : absl::StrSplit(text, '\n', absl::SkipEmpty())) {
    const size_t eq = line.find('=');
    if (eq == absl::string_view::npos) continue;
    out.emplace(std::string(line.substr(0, eq)), std::string(line.substr(eq + 1)));
  }
  return out;
}

absl::StatusOr<int64_t> SuiteSeq(Conn& c, const std::string& name) {
  static constexpr char kSql[] = "SELECT seq FROM suites WHERE name = ?1";
  AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
  st.Bind(1, name);
  AB_ASSIGN_OR_RETURN(const bool row, st.Step());
  if (!row) {
    return FieldError(absl::StatusCode::kNotFound, "suite",
                      absl::StrCat("suite ", name, ": not found"));
  }
  return st.Int(0);
}

// The suite row, with its specs (`with_spec_bytes`: their bytes too) and cells.
absl::StatusOr<SuiteRecord> ReadSuite(Conn& c, int64_t seq, bool with_spec_bytes) {
  static constexpr char kSuite[] =
      "SELECT name, description, reference_arms, digest, create_time_ms FROM suites "
      "WHERE seq = ?1";
  static constexpr char kSpecs[] =
      "SELECT name, spec, spec_hash FROM suite_specs WHERE suite_seq = ?1 ORDER BY idx";
  static constexpr char kCells[] =
      "SELECT spec, algorithm, metric, checkpoint, delta, alpha FROM suite_cells "
      "WHERE suite_seq = ?1 ORDER BY idx";
  SuiteRecord s;
  {
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSuite));
    st.Bind(1, seq);
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) return absl::NotFoundError(absl::StrCat("suite #", seq, ": not found"));
    s.name = st.Text(0);
    s.description = st.Text(1);
    const std::string arms = st.Text(2);
    if (!arms.empty()) s.reference_arms = absl::StrSplit(arms, ',');
    s.digest = st.U64(3);
    s.create_time_ms = st.Int(4);
  }
  {
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSpecs));
    st.Bind(1, seq);
    for (;;) {
      AB_ASSIGN_OR_RETURN(const bool row, st.Step());
      if (!row) break;
      SuiteSpecRecord spec;
      spec.name = st.Text(0);
      if (with_spec_bytes) spec.spec_bytes = std::string(st.Blob(1));
      spec.spec_hash = st.U64(2);
      s.specs.push_back(std::move(spec));
    }
  }
  AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kCells));
  st.Bind(1, seq);
  for (;;) {
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) break;
    CellRecord cell;
    cell.spec = st.Text(0);
    cell.algorithm = st.Text(1);
    const std::string metric = st.Text(2);
    if (!ParseMetric(metric, &cell.metric)) {
      return absl::DataLossError(
          absl::StrCat("store: suite ", s.name, ": unknown stored metric '", metric, "'"));
    }
    cell.checkpoint = st.Int(3);
    cell.delta = st.Real(4);
    cell.alpha = st.Real(5);
    s.cells.push_back(std::move(cell));
  }
  return s;
}

constexpr char kRunColumns[] =
    "r.id, s.name, r.slot, r.code_version, r.platform, r.platform_digest, r.create_time_ms, "
    "r.seq";

// Whether the literal `text` contains the literal `part`: the static_asserts below keep each
// query's column list equal to kRunColumns. A loop over indices, because string_view::find is
// not a constant expression under GCC 12's -fsanitize=undefined (its null check is
// instrumented), which broke the asan preset's build.
template <size_t N, size_t M>
constexpr bool ContainsLiteral(const char (&text)[N], const char (&part)[M]) {
  for (size_t i = 0; i + M <= N; ++i) {
    size_t k = 0;
    while (k + 1 < M && text[i + k] == part[k]) ++k;
    if (k + 1 == M) return true;
  }
  return false;
}

// A row selected with kRunColumns (columns 0..7), then its jobs.
absl::StatusOr<RunRecord> ReadRun(Conn& c, const Stmt& st) {
  static constexpr char kJobs[] =
      "SELECT spec_idx, job_id FROM run_jobs WHERE run_seq = ?1 ORDER BY spec_idx";
  RunRecord r;
  r.id = st.Text(0);
  r.suite = st.Text(1);
  r.slot = st.Text(2);
  r.code_version = st.Text(3);
  r.platform = DecodePlatform(st.Text(4));
  r.platform_digest = st.U64(5);
  r.create_time_ms = st.Int(6);
  const int64_t seq = st.Int(7);
  static constexpr char kSpecCount[] =
      "SELECT count(*) FROM suite_specs WHERE suite_seq = (SELECT suite_seq FROM runs "
      "WHERE seq = ?1)";
  {
    AB_ASSIGN_OR_RETURN(Stmt n, c.Prepare(kSpecCount));
    n.Bind(1, seq);
    AB_ASSIGN_OR_RETURN(const bool row, n.Step());
    r.job_ids.resize(row ? static_cast<size_t>(n.Int(0)) : 0);
  }
  AB_ASSIGN_OR_RETURN(Stmt j, c.Prepare(kJobs));
  j.Bind(1, seq);
  for (;;) {
    AB_ASSIGN_OR_RETURN(const bool row, j.Step());
    if (!row) break;
    const int64_t idx = j.Int(0);
    if (idx >= 0 && idx < static_cast<int64_t>(r.job_ids.size())) r.job_ids[idx] = j.Text(1);
  }
  return r;
}

absl::StatusOr<RunRecord> RunById(Conn& c, const std::string& id) {
  static constexpr char kSql[] =
      "SELECT r.id, s.name, r.slot, r.code_version, r.platform, r.platform_digest, "
      "r.create_time_ms, r.seq FROM runs r JOIN suites s ON s.seq = r.suite_seq WHERE r.id = ?1";
  static_assert(ContainsLiteral(kSql, kRunColumns));
  AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
  st.Bind(1, id);
  AB_ASSIGN_OR_RETURN(const bool row, st.Step());
  if (!row) {
    return FieldError(absl::StatusCode::kNotFound, "name", absl::StrCat("run ", id, ": not found"));
  }
  return ReadRun(c, st);
}

}  // namespace

uint64_t SuiteDigest(const SuiteRecord& s) {
  uint64_t h = kFnvOffset;
  Mix(&h, s.name);
  Mix(&h, s.description);
  FnvMixWord(&h, s.specs.size());
  for (const SuiteSpecRecord& spec : s.specs) {
    Mix(&h, spec.name);
    Mix(&h, spec.spec_bytes);
  }
  FnvMixWord(&h, s.cells.size());
  for (const CellRecord& cell : s.cells) {
    Mix(&h, cell.spec);
    Mix(&h, cell.algorithm);
    Mix(&h, MetricName(cell.metric));
    FnvMixWord(&h, static_cast<uint64_t>(cell.checkpoint));
    Mix(&h, absl::StrFormat("%a %a", cell.delta, cell.alpha));
  }
  FnvMixWord(&h, s.reference_arms.size());
  for (const std::string& arm : s.reference_arms) Mix(&h, arm);
  return h;
}

absl::StatusOr<SuiteRecord> RegressStore::CreateSuite(const SuiteRecord& suite, bool* created) {
  SuiteRecord row = suite;
  row.digest = SuiteDigest(row);
  if (row.create_time_ms == 0) row.create_time_ms = NowMs();
  bool inserted = false;
  const absl::Status done = store_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kExisting[] = "SELECT seq, digest FROM suites WHERE name = ?1";
    static constexpr char kInsert[] =
        "INSERT INTO suites (name, description, reference_arms, digest, create_time_ms) "
        "VALUES (?1, ?2, ?3, ?4, ?5)";
    static constexpr char kSpec[] =
        "INSERT INTO suite_specs (suite_seq, idx, name, spec, spec_hash) "
        "VALUES (?1, ?2, ?3, ?4, ?5)";
    static constexpr char kCell[] =
        "INSERT INTO suite_cells (suite_seq, idx, spec, algorithm, metric, checkpoint, delta, "
        "alpha) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)";
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kExisting));
      st.Bind(1, row.name);
      AB_ASSIGN_OR_RETURN(const bool found, st.Step());
      if (found) {
        if (st.U64(1) != row.digest) {
          return FieldError(absl::StatusCode::kAlreadyExists, "suite.name",
                            absl::StrCat("suite ", row.name,
                                         " exists with other content; suites are immutable, "
                                         "register this one under a new name"));
        }
        return absl::OkStatus();
      }
    }
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kInsert));
      st.Bind(1, row.name).Bind(2, row.description);
      st.Bind(3, absl::StrJoin(row.reference_arms, ",")).BindU64(4, row.digest);
      st.Bind(5, row.create_time_ms);
      AB_RETURN_IF_ERROR(st.Run());
    }
    const int64_t seq = sqlite3_last_insert_rowid(c.db());
    for (size_t i = 0; i < row.specs.size(); ++i) {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSpec));
      st.Bind(1, seq).Bind(2, static_cast<int64_t>(i)).Bind(3, row.specs[i].name);
      st.BindBlob(4, row.specs[i].spec_bytes).BindU64(5, row.specs[i].spec_hash);
      AB_RETURN_IF_ERROR(st.Run());
    }
    for (size_t i = 0; i < row.cells.size(); ++i) {
      const CellRecord& cell = row.cells[i];
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kCell));
      st.Bind(1, seq).Bind(2, static_cast<int64_t>(i)).Bind(3, cell.spec);
      st.Bind(4, cell.algorithm).Bind(5, std::string_view(MetricName(cell.metric)));
      st.Bind(6, cell.checkpoint).Bind(7, cell.delta).Bind(8, cell.alpha);
      AB_RETURN_IF_ERROR(st.Run());
    }
    inserted = true;
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  if (created != nullptr) *created = inserted;
  if (inserted) return row;
  return GetSuite(row.name);
}

absl::StatusOr<SuiteRecord> RegressStore::GetSuite(const std::string& name) {
  SuiteRecord out;
  const absl::Status done = store_->RunRead([&](Conn& c) -> absl::Status {
    AB_ASSIGN_OR_RETURN(const int64_t seq, SuiteSeq(c, name));
    AB_ASSIGN_OR_RETURN(out, ReadSuite(c, seq, /*with_spec_bytes=*/true));
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  return out;
}

absl::StatusOr<SuitePage> RegressStore::ListSuites(int page_size, const std::string& page_token) {
  AB_ASSIGN_OR_RETURN(const int size, PageSize(page_size));
  const uint64_t filter = FnvBytes("suites");
  std::vector<int64_t> cursor = {0};
  if (!page_token.empty()) AB_RETURN_IF_ERROR(DecodePageToken(page_token, 'S', filter, &cursor));
  SuitePage page;
  const absl::Status done = store_->RunRead([&](Conn& c) -> absl::Status {
    static constexpr char kSql[] = "SELECT seq FROM suites WHERE seq > ?1 ORDER BY seq LIMIT ?2";
    std::vector<int64_t> seqs;
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
      st.Bind(1, cursor[0]).Bind(2, int64_t{size} + 1);
      for (;;) {
        AB_ASSIGN_OR_RETURN(const bool row, st.Step());
        if (!row) break;
        seqs.push_back(st.Int(0));
      }
    }
    for (size_t i = 0; i < seqs.size() && static_cast<int>(i) < size; ++i) {
      AB_ASSIGN_OR_RETURN(SuiteRecord s, ReadSuite(c, seqs[i], /*with_spec_bytes=*/false));
      page.suites.push_back(std::move(s));
    }
    if (static_cast<int>(seqs.size()) > size) {
      page.next_page_token = EncodePageToken('S', filter, {seqs[size - 1]});
    }
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  return page;
}

absl::StatusOr<RunRecord> RegressStore::CreateRun(const RunRecord& run, bool* created) {
  RunRecord row = run;
  if (row.id.empty()) row.id = NewRunId();
  if (row.create_time_ms == 0) row.create_time_ms = NowMs();
  bool inserted = false;
  std::string id;
  const absl::Status done = store_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kExisting[] = "SELECT id FROM runs WHERE suite_seq = ?1 AND slot = ?2";
    static constexpr char kInsert[] =
        "INSERT INTO runs (id, suite_seq, slot, code_version, platform, platform_digest, "
        "create_time_ms) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7)";
    AB_ASSIGN_OR_RETURN(const int64_t suite_seq, SuiteSeq(c, row.suite));
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kExisting));
      st.Bind(1, suite_seq).Bind(2, row.slot);
      AB_ASSIGN_OR_RETURN(const bool found, st.Step());
      if (found) {
        id = st.Text(0);
        return absl::OkStatus();
      }
    }
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kInsert));
    st.Bind(1, row.id).Bind(2, suite_seq).Bind(3, row.slot).Bind(4, row.code_version);
    st.Bind(5, EncodePlatform(row.platform)).BindU64(6, row.platform_digest);
    st.Bind(7, row.create_time_ms);
    AB_RETURN_IF_ERROR(st.Run());
    id = row.id;
    inserted = true;
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  if (created != nullptr) *created = inserted;
  return GetRun(id);
}

absl::StatusOr<std::string> RegressStore::SetRunJob(const std::string& run_id, int spec_index,
                                                    const std::string& job_id) {
  std::string recorded;
  const absl::Status done = store_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kInsert[] =
        "INSERT OR IGNORE INTO run_jobs (run_seq, spec_idx, job_id) "
        "SELECT seq, ?2, ?3 FROM runs WHERE id = ?1";
    static constexpr char kRead[] =
        "SELECT j.job_id FROM run_jobs j JOIN runs r ON r.seq = j.run_seq "
        "WHERE r.id = ?1 AND j.spec_idx = ?2";
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kInsert));
      st.Bind(1, run_id).Bind(2, int64_t{spec_index}).Bind(3, job_id);
      AB_RETURN_IF_ERROR(st.Run());
    }
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kRead));
    st.Bind(1, run_id).Bind(2, int64_t{spec_index});
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (!row) return absl::NotFoundError(absl::StrCat("run ", run_id, ": not found"));
    recorded = st.Text(0);
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  return recorded;
}

absl::StatusOr<RunRecord> RegressStore::GetRun(const std::string& id) {
  RunRecord out;
  const absl::Status done = store_->RunRead([&](Conn& c) -> absl::Status {
    AB_ASSIGN_OR_RETURN(out, RunById(c, id));
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  return out;
}

absl::StatusOr<RunPage> RegressStore::ListRuns(const std::string& suite, int page_size,
                                               const std::string& page_token) {
  AB_ASSIGN_OR_RETURN(const int size, PageSize(page_size));
  const uint64_t filter = FnvBytes(suite, FnvBytes("runs\x1f"));
  std::vector<int64_t> cursor = {std::numeric_limits<int64_t>::max()};
  if (!page_token.empty()) AB_RETURN_IF_ERROR(DecodePageToken(page_token, 'R', filter, &cursor));
  RunPage page;
  const absl::Status done = store_->RunRead([&](Conn& c) -> absl::Status {
    if (!suite.empty()) AB_RETURN_IF_ERROR(SuiteSeq(c, suite).status());
    static constexpr char kSql[] =
        "SELECT r.id, s.name, r.slot, r.code_version, r.platform, r.platform_digest, "
        "r.create_time_ms, r.seq FROM runs r JOIN suites s ON s.seq = r.suite_seq "
        "WHERE r.seq < ?1 AND (?2 = '' OR s.name = ?2) ORDER BY r.seq DESC LIMIT ?3";
    static_assert(ContainsLiteral(kSql, kRunColumns));
    std::vector<std::string> ids;
    int64_t last_seq = 0;
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
      st.Bind(1, cursor[0]).Bind(2, suite).Bind(3, int64_t{size} + 1);
      for (;;) {
        AB_ASSIGN_OR_RETURN(const bool row, st.Step());
        if (!row) break;
        if (static_cast<int>(ids.size()) == size) {
          page.next_page_token = EncodePageToken('R', filter, {last_seq});
          break;
        }
        ids.push_back(st.Text(0));
        last_seq = st.Int(7);
      }
    }
    for (const std::string& id : ids) {
      AB_ASSIGN_OR_RETURN(RunRecord r, RunById(c, id));
      page.runs.push_back(std::move(r));
    }
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  return page;
}

absl::StatusOr<std::vector<RunRecord>> RegressStore::RecentRuns(const std::string& suite,
                                                                int max_runs) {
  std::vector<RunRecord> out;
  const absl::Status done = store_->RunRead([&](Conn& c) -> absl::Status {
    AB_ASSIGN_OR_RETURN(const int64_t suite_seq, SuiteSeq(c, suite));
    static constexpr char kSql[] =
        "SELECT id FROM runs WHERE suite_seq = ?1 ORDER BY seq DESC LIMIT ?2";
    std::vector<std::string> ids;
    {
      AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
      st.Bind(1, suite_seq).Bind(2, int64_t{max_runs});
      for (;;) {
        AB_ASSIGN_OR_RETURN(const bool row, st.Step());
        if (!row) break;
        ids.push_back(st.Text(0));
      }
    }
    for (auto it = ids.rbegin(); it != ids.rend(); ++it) {
      AB_ASSIGN_OR_RETURN(RunRecord r, RunById(c, *it));
      out.push_back(std::move(r));
    }
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  return out;
}

absl::StatusOr<std::vector<std::string>> RegressStore::CodeVersionRuns(
    const std::string& suite, const std::string& code_version) {
  std::vector<std::string> out;
  const absl::Status done = store_->RunRead([&](Conn& c) -> absl::Status {
    AB_ASSIGN_OR_RETURN(const int64_t suite_seq, SuiteSeq(c, suite));
    static constexpr char kSql[] =
        "SELECT r.id, (SELECT max(b.seq) FROM blessings b WHERE b.run_seq = r.seq) AS blessed "
        "FROM runs r WHERE r.suite_seq = ?1 AND r.code_version = ?2 "
        "ORDER BY blessed IS NULL, blessed DESC, r.seq DESC";
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
    st.Bind(1, suite_seq).Bind(2, code_version);
    for (;;) {
      AB_ASSIGN_OR_RETURN(const bool row, st.Step());
      if (!row) break;
      out.push_back(st.Text(0));
    }
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  return out;
}

absl::StatusOr<BlessingRecord> RegressStore::Bless(const BlessingRecord& blessing) {
  BlessingRecord row = blessing;
  if (row.time_ms == 0) row.time_ms = NowMs();
  const absl::Status done = store_->RunWrite([&](Conn& c) -> absl::Status {
    static constexpr char kInsert[] =
        "INSERT INTO blessings (run_seq, reason, who, time_ms) "
        "SELECT seq, ?2, ?3, ?4 FROM runs WHERE id = ?1";
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kInsert));
    st.Bind(1, row.run_id).Bind(2, row.reason).Bind(3, row.who).Bind(4, row.time_ms);
    AB_RETURN_IF_ERROR(st.Run());
    if (sqlite3_changes(c.db()) == 0) {
      return FieldError(absl::StatusCode::kNotFound, "name",
                        absl::StrCat("run ", row.run_id, ": not found"));
    }
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  return row;
}

absl::StatusOr<std::vector<BlessingRecord>> RegressStore::Blessings(const std::string& run_id) {
  std::vector<BlessingRecord> out;
  const absl::Status done = store_->RunRead([&](Conn& c) -> absl::Status {
    static constexpr char kSql[] =
        "SELECT b.reason, b.who, b.time_ms FROM blessings b JOIN runs r ON r.seq = b.run_seq "
        "WHERE r.id = ?1 ORDER BY b.seq";
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
    st.Bind(1, run_id);
    for (;;) {
      AB_ASSIGN_OR_RETURN(const bool row, st.Step());
      if (!row) break;
      out.push_back(BlessingRecord{run_id, st.Text(0), st.Text(1), st.Int(2)});
    }
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  return out;
}

absl::StatusOr<std::string> RegressStore::LatestBlessedRun(const std::string& suite) {
  std::string out;
  const absl::Status done = store_->RunRead([&](Conn& c) -> absl::Status {
    AB_ASSIGN_OR_RETURN(const int64_t suite_seq, SuiteSeq(c, suite));
    static constexpr char kSql[] =
        "SELECT r.id FROM blessings b JOIN runs r ON r.seq = b.run_seq "
        "WHERE r.suite_seq = ?1 ORDER BY b.seq DESC LIMIT 1";
    AB_ASSIGN_OR_RETURN(Stmt st, c.Prepare(kSql));
    st.Bind(1, suite_seq);
    AB_ASSIGN_OR_RETURN(const bool row, st.Step());
    if (row) out = st.Text(0);
    return absl::OkStatus();
  });
  if (!done.ok()) return done;
  return out;
}

}  // namespace alicebench
