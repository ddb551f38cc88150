#include "server/job_filter.h"

#include <cctype>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "server/errors.h"
#include "server/store.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

// A filter is a short expression; this bound keeps a hostile one from costing anything.
constexpr size_t kMaxFilterLength = 1024;

struct Token {
  enum Kind { kWord, kString, kEquals, kHas } kind;
  std::string text;
  size_t pos;
};

absl::Status FilterError(size_t pos, const std::string& what) {
  return WithField(WithReason(absl::InvalidArgumentError(
                                  absl::StrCat("filter: at character ", pos + 1, ": ", what)),
                              kReasonInvalidRequest),
                   "filter");
}

absl::StatusOr<std::vector<Token>> Tokenize(const std::string& s) {
  std::vector<Token> out;
  size_t i = 0;
  while (i < s.size()) {
    const char c = s[i];
    if (std::isspace(static_cast<unsigned char>(c))) {
      ++i;
    } else if (c == '=') {
      out.push_back({Token::kEquals, "=", i});
      ++i;
    } else if (c == ':') {
      out.push_back({Token::kHas, ":", i});
      ++i;
    } else if (c == '*') {
      out.push_back({Token::kWord, "*", i});
      ++i;
    } else if (c == '"') {
      const size_t start = i++;
      std::string text;
      bool closed = false;
      while (i < s.size()) {
        if (s[i] == '\\' && i + 1 < s.size()) {
          text.push_back(s[i + 1]);
          i += 2;
        } else if (s[i] == '"') {
          closed = true;
          ++i;
          break;
        } else {
          text.push_back(s[i++]);
        }
      }
      if (!closed) return FilterError(start, "unterminated string");
      out.push_back({Token::kString, text, start});
    } else if (std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '-') {
      const size_t start = i;
      while (i < s.size() && (std::isalnum(static_cast<unsigned char>(s[i])) || s[i] == '_' ||
                              s[i] == '.' || s[i] == '-')) {
        ++i;
      }
      out.push_back({Token::kWord, s.substr(start, i - start), start});
    } else {
      return FilterError(i, absl::StrCat("unexpected '", std::string(1, c), "'"));
    }
  }
  return out;
}

}  // namespace

absl::StatusOr<JobFilter> ParseJobFilter(const std::string& filter) {
  JobFilter f;
  if (filter.size() > kMaxFilterLength) {
    return FilterError(kMaxFilterLength, absl::StrCat("longer than ", kMaxFilterLength));
  }
  AB_ASSIGN_OR_RETURN(std::vector<Token> tokens, Tokenize(filter));
  const std::vector<Token>& t = tokens;
  size_t i = 0;
  while (i < t.size()) {
    if (i > 0) {
      if (t[i].kind != Token::kWord || t[i].text != "AND") {
        return FilterError(t[i].pos, "expected AND between terms");
      }
      if (++i >= t.size()) return FilterError(filter.size(), "a term must follow AND");
    }
    if (t[i].kind != Token::kWord) return FilterError(t[i].pos, "expected a field name");
    const Token& field = t[i];
    if (i + 1 >= t.size() || (t[i + 1].kind != Token::kEquals && t[i + 1].kind != Token::kHas)) {
      return FilterError(i + 1 < t.size() ? t[i + 1].pos : filter.size(),
                         "expected '=' or ':' (the only operators supported)");
    }
    const bool has = t[i + 1].kind == Token::kHas;
    if (i + 2 >= t.size() || t[i + 2].kind == Token::kEquals || t[i + 2].kind == Token::kHas) {
      return FilterError(i + 2 < t.size() ? t[i + 2].pos : filter.size(), "expected a value");
    }
    const Token& value = t[i + 2];
    if (value.kind == Token::kWord && value.text == "*" && !has) {
      return FilterError(value.pos, "'*' is only a value after ':' (labels.KEY:*)");
    }
    if (has) {
      if (!absl::StartsWith(field.text, "labels.") || field.text.size() <= 7) {
        return FilterError(field.pos, "':' applies to labels.KEY only (labels.KEY:*)");
      }
      if (value.kind != Token::kWord || value.text != "*") {
        return FilterError(value.pos, "expected '*' after ':' (labels.KEY:* has the label)");
      }
      if (!f.label_key.empty()) return FilterError(field.pos, "at most one labels.KEY:* term");
      f.label_key = field.text.substr(7);
    } else if (field.text == "state") {
      if (f.state) return FilterError(field.pos, "at most one state term");
      f.state = JobStateFromName(value.text);
      if (!f.state) {
        return FilterError(value.pos, absl::StrCat("\"", value.text,
                                                   "\" is not a state (QUEUED, RUNNING, "
                                                   "SUCCEEDED, FAILED, CANCELLED)"));
      }
    } else if (absl::StartsWith(field.text, "labels.") && field.text.size() > 7) {
      if (!f.label.empty()) return FilterError(field.pos, "at most one label term");
      f.label = absl::StrCat(field.text.substr(7), "=", value.text);
    } else {
      return FilterError(field.pos, absl::StrCat("unknown field \"", field.text,
                                                 "\" (state, labels.KEY)"));
    }
    i += 3;
  }
  return f;
}

}  // namespace alicebench
