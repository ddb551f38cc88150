// A store file as an earlier schema left it, for the migration tests: the current binary writes
// the data, and this rewrites the file into the older form (data included), so that opening it
// runs the migrations on real rows.
#ifndef ALICEBENCH_TESTS_SERVER_STORE_TESTING_H_
#define ALICEBENCH_TESTS_SERVER_STORE_TESTING_H_

#include <sqlite3.h>

#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "server/trial_codec.h"
#include "worker/model/trial.h"

namespace alicebench::testing {

// The trial blob format 2 of `r`, as the binaries of schema version 4 wrote it: format 3
// without a comparator stored apart has the same body after a header 8 bytes longer (the
// comparator key), so the bytes are format 3's with that field cut, the version byte 2, and the
// length and checksum made anew.
inline std::string EncodeTrialSeriesV2(const TrialResult& r) {
  std::string b = *EncodeTrialSeries(r);  // no comparator apart: its key field is 0
  constexpr size_t kV2Header = 40, kV3Header = 48, kTrailer = 8;
  b.erase(kV2Header, kV3Header - kV2Header);
  b[4] = 2;
  b.resize(b.size() - kTrailer);
  const uint64_t total = b.size() + kTrailer;
  for (int i = 0; i < 8; ++i) b[16 + i] = static_cast<char>((total >> (8 * i)) & 0xffU);
  const uint64_t sum = TrialBlobChecksum(b);
  for (int i = 0; i < 8; ++i) b.push_back(static_cast<char>((sum >> (8 * i)) & 0xffU));
  return b;
}

// Rewrites the closed store at `path` as schema version 4 left it: every results row's blob in
// format 2 holding its own comparator, no comparators table, no results.comparator column,
// user_version 4. Then runs `older_sql` (dropping the tables of earlier versions, setting an
// earlier user_version).
inline ::testing::AssertionResult RewriteAsVersion4(const std::string& path,
                                                    const std::string& older_sql = "") {
  sqlite3* db = nullptr;
  if (sqlite3_open(path.c_str(), &db) != SQLITE_OK) {
    return ::testing::AssertionFailure() << "open " << path;
  }
  auto fail = [db](const std::string& what) {
    ::testing::AssertionResult r = ::testing::AssertionFailure()
                                   << what << ": " << sqlite3_errmsg(db);
    sqlite3_close(db);
    return r;
  };
  struct Row {
    int64_t rowid;
    std::string blob;
  };
  std::vector<Row> rows;
  sqlite3_stmt* st = nullptr;
  if (sqlite3_prepare_v2(db,
                         "SELECT r.rowid, r.series, c.series FROM results r LEFT JOIN comparators "
                         "c ON c.job_seq = r.job_seq AND c.trial = r.trial AND "
                         "c.comparator = r.comparator",
                         -1, &st, nullptr) != SQLITE_OK) {
    return fail("select");
  }
  while (sqlite3_step(st) == SQLITE_ROW) {
    auto view = [st](int c) {
      const void* p = sqlite3_column_blob(st, c);
      return p == nullptr ? std::string_view()
                          : std::string_view(static_cast<const char*>(p),
                                             static_cast<size_t>(sqlite3_column_bytes(st, c)));
    };
    TrialResult r;
    if (absl::Status s = DecodeTrialSeries(view(1), &r, kAllTrialFields, view(2)); !s.ok()) {
      sqlite3_finalize(st);
      return fail(absl::StrCat("decode: ", s.message()));
    }
    rows.push_back({sqlite3_column_int64(st, 0), EncodeTrialSeriesV2(r)});
  }
  sqlite3_finalize(st);
  for (const Row& row : rows) {
    if (sqlite3_prepare_v2(db, "UPDATE results SET series = ?2 WHERE rowid = ?1", -1, &st,
                           nullptr) != SQLITE_OK) {
      return fail("update");
    }
    sqlite3_bind_int64(st, 1, row.rowid);
    sqlite3_bind_blob(st, 2, row.blob.data(), static_cast<int>(row.blob.size()), SQLITE_TRANSIENT);
    const int rc = sqlite3_step(st);
    sqlite3_finalize(st);
    if (rc != SQLITE_DONE) return fail("update");
  }
  const std::string sql = absl::StrCat(
      "DROP TABLE comparators; ALTER TABLE results DROP COLUMN comparator; "
      "PRAGMA user_version = 4; ",
      older_sql);
  if (sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr) != SQLITE_OK) {
    return fail(sql);
  }
  sqlite3_close(db);
  return ::testing::AssertionSuccess();
}

}  // namespace alicebench::testing

#endif  // ALICEBENCH_TESTS_SERVER_STORE_TESTING_H_
