#include "server/sqlite.h"

#include <cstdlib>

#include "absl/strings/str_cat.h"
#include "worker/common/status_macros.h"

namespace alicebench::sqlite {

absl::Status SqlError(sqlite3* db, int rc, const std::string& context) {
  const std::string msg = absl::StrCat("store: ", context, ": ",
                                       db != nullptr ? sqlite3_errmsg(db) : sqlite3_errstr(rc),
                                       " (", sqlite3_errstr(rc), ")");
  switch (rc & 0xff) {
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
    case SQLITE_CANTOPEN:
    case SQLITE_IOERR:
      return absl::UnavailableError(msg);
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
      return absl::DataLossError(msg);
    case SQLITE_FULL:
      return absl::ResourceExhaustedError(msg);
    case SQLITE_READONLY:
    case SQLITE_PERM:
      return absl::FailedPreconditionError(msg);
    default:
      return absl::InternalError(msg);
  }
}

absl::StatusOr<std::unique_ptr<Conn>> Conn::Open(const std::string& path, int flags,
                                                 int busy_timeout_ms) {
  sqlite3* db = nullptr;
  const int rc = sqlite3_open_v2(path.c_str(), &db, flags | SQLITE_OPEN_NOMUTEX, nullptr);
  if (rc != SQLITE_OK) {
    absl::Status s = SqlError(db, rc, absl::StrCat("opening ", path));
    sqlite3_close_v2(db);
    return s;
  }
  sqlite3_extended_result_codes(db, 1);
  sqlite3_busy_timeout(db, busy_timeout_ms);
  return std::unique_ptr<Conn>(new Conn(db));
}

Conn::~Conn() {
  for (auto& [sql, s] : stmts_) sqlite3_finalize(s);
  sqlite3_close_v2(db_);
}

absl::StatusOr<Stmt> Conn::Prepare(const char* sql) {
  auto it = stmts_.find(sql);
  if (it == stmts_.end()) {
    sqlite3_stmt* s = nullptr;
    const int rc = sqlite3_prepare_v3(db_, sql, -1, SQLITE_PREPARE_PERSISTENT, &s, nullptr);
    if (rc != SQLITE_OK) return SqlError(db_, rc, absl::StrCat("preparing ", sql));
    it = stmts_.emplace(sql, s).first;
  }
  return Stmt(it->second);
}

absl::Status Conn::Exec(const std::string& sql) {
  char* err = nullptr;
  const int rc = sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, &err);
  sqlite3_free(err);
  if (rc != SQLITE_OK) return SqlError(db_, rc, sql);
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::string>> Conn::QueryColumn(const std::string& sql) {
  sqlite3_stmt* s = nullptr;
  int rc = sqlite3_prepare_v2(db_, sql.c_str(), -1, &s, nullptr);
  if (rc != SQLITE_OK) return SqlError(db_, rc, sql);
  std::vector<std::string> rows;
  while ((rc = sqlite3_step(s)) == SQLITE_ROW) {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
    rows.emplace_back(p == nullptr ? "" : p);
  }
  sqlite3_finalize(s);
  if (rc != SQLITE_DONE) return SqlError(db_, rc, sql);
  return rows;
}

absl::StatusOr<int64_t> Conn::QueryInt(const std::string& sql) {
  AB_ASSIGN_OR_RETURN(std::vector<std::string> rows, QueryColumn(sql));
  if (rows.empty()) return absl::InternalError(absl::StrCat("store: ", sql, ": no row"));
  return std::strtoll(rows[0].c_str(), nullptr, 10);
}

}  // namespace alicebench::sqlite
