// The store's thin layer over the SQLite C API: a connection with its cache of prepared
// statements (Conn), a statement in use (Stmt), and the one mapping of SQLite result codes to
// absl::Status (SqlError). Nothing here knows the schema; server/store.cc does.
#ifndef ALICEBENCH_SERVER_SQLITE_H_
#define ALICEBENCH_SERVER_SQLITE_H_

#include <sqlite3.h>

#include <cstdint>
#include <limits>
#include <memory>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace alicebench::sqlite {

// "store: <context>: <SQLite's message> (<code>)" with the canonical code that says what a
// caller can do: Unavailable (busy, locked, I/O: retry), DataLoss (corrupt, not a database),
// ResourceExhausted (full), FailedPrecondition (read-only, permissions), Internal otherwise.
absl::Status SqlError(sqlite3* db, int rc, const std::string& context);

// A cached prepared statement in use; resets it (and drops its bindings) when it goes away.
class Stmt {
 public:
  explicit Stmt(sqlite3_stmt* s) : s_(s) {}
  Stmt(Stmt&& o) noexcept : s_(std::exchange(o.s_, nullptr)) {}
  Stmt& operator=(Stmt&&) = delete;
  ~Stmt() {
    if (s_ != nullptr) {
      sqlite3_reset(s_);
      sqlite3_clear_bindings(s_);
    }
  }
  Stmt& Bind(int i, int64_t v) {
    sqlite3_bind_int64(s_, i, v);
    return *this;
  }
  Stmt& BindU64(int i, uint64_t v) { return Bind(i, static_cast<int64_t>(v)); }
  Stmt& Bind(int i, double v) {
    sqlite3_bind_double(s_, i, v);
    return *this;
  }
  Stmt& Bind(int i, std::string_view text) {
    sqlite3_bind_text(s_, i, text.data(), static_cast<int>(text.size()), SQLITE_TRANSIENT);
    return *this;
  }
  Stmt& BindNull(int i) {
    sqlite3_bind_null(s_, i);
    return *this;
  }
  // The bytes must outlive this Stmt (SQLITE_STATIC: result blobs are not copied).
  Stmt& BindBlobStatic(int i, std::string_view bytes) {
    sqlite3_bind_blob(s_, i, bytes.data(), static_cast<int>(bytes.size()), SQLITE_STATIC);
    return *this;
  }
  Stmt& BindBlob(int i, std::string_view bytes) {
    sqlite3_bind_blob(s_, i, bytes.data(), static_cast<int>(bytes.size()), SQLITE_TRANSIENT);
    return *this;
  }
  // true: a row is ready; false: done.
  absl::StatusOr<bool> Step() {
    const int rc = sqlite3_step(s_);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    return SqlError(sqlite3_db_handle(s_), rc, sqlite3_sql(s_));
  }
  absl::Status Run() {  // a statement that returns no rows
    absl::StatusOr<bool> r = Step();
    return r.ok() ? absl::OkStatus() : r.status();
  }
  int64_t Int(int c) const { return sqlite3_column_int64(s_, c); }
  uint64_t U64(int c) const { return static_cast<uint64_t>(sqlite3_column_int64(s_, c)); }
  // REAL columns: NULL (how SQLite stores a NaN) reads back as NaN.
  double Real(int c) const {
    return sqlite3_column_type(s_, c) == SQLITE_NULL ? std::numeric_limits<double>::quiet_NaN()
                                                     : sqlite3_column_double(s_, c);
  }
  std::string Text(int c) const {
    const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(s_, c));
    return p == nullptr ? std::string() : std::string(p, sqlite3_column_bytes(s_, c));
  }
  // Valid until the next Step or the end of this Stmt.
  std::string_view Blob(int c) const {
    const void* p = sqlite3_column_blob(s_, c);
    const int n = sqlite3_column_bytes(s_, c);
    return p == nullptr ? std::string_view() : std::string_view(static_cast<const char*>(p), n);
  }

 private:
  sqlite3_stmt* s_;
};

// One SQLite connection and its prepared statements. Used by one thread at a time.
class Conn {
 public:
  // sqlite3_open_v2 with `flags` (| NOMUTEX), extended result codes and the busy timeout.
  static absl::StatusOr<std::unique_ptr<Conn>> Open(const std::string& path, int flags,
                                                    int busy_timeout_ms);
  ~Conn();
  Conn(const Conn&) = delete;
  Conn& operator=(const Conn&) = delete;
  sqlite3* db() const { return db_; }

  // `sql` must be a string literal (the cache is keyed by its address).
  absl::StatusOr<Stmt> Prepare(const char* sql);
  absl::Status Exec(const std::string& sql);
  // Every row of a PRAGMA (or any query) as text, first column.
  absl::StatusOr<std::vector<std::string>> QueryColumn(const std::string& sql);
  // The first row's first column as an integer.
  absl::StatusOr<int64_t> QueryInt(const std::string& sql);

 private:
  explicit Conn(sqlite3* db) : db_(db) {}
  sqlite3* db_;
  std::unordered_map<const char*, sqlite3_stmt*> stmts_;
};

}  // namespace alicebench::sqlite

#endif  // ALICEBENCH_SERVER_SQLITE_H_
