#include "worker/model/quote.h"

#include <cstdint>
#include <cstdio>

namespace alicebench {
namespace {

// The length of the valid UTF-8 sequence at s[i] (RFC 3629: no overlong forms, no surrogates,
// at most U+10FFFF), or 0 when the bytes there are not one.
size_t Utf8Length(std::string_view s, size_t i) {
  const auto b = [&](size_t k) { return static_cast<uint8_t>(s[k]); };
  const uint8_t c = b(i);
  if (c < 0x80) return 1;
  size_t len = 0;
  uint8_t lo = 0x80, hi = 0xBF;  // the allowed range of the second byte
  if (c >= 0xC2 && c <= 0xDF) {
    len = 2;
  } else if (c >= 0xE0 && c <= 0xEF) {
    len = 3;
    if (c == 0xE0) lo = 0xA0;
    if (c == 0xED) hi = 0x9F;
  } else if (c >= 0xF0 && c <= 0xF4) {
    len = 4;
    if (c == 0xF0) lo = 0x90;
    if (c == 0xF4) hi = 0x8F;
  } else {
    return 0;
  }
  if (i + len > s.size()) return 0;
  if (b(i + 1) < lo || b(i + 1) > hi) return 0;
  for (size_t k = 2; k < len; ++k) {
    if (b(i + k) < 0x80 || b(i + k) > 0xBF) return 0;
  }
  return len;
}

void AppendHex(uint8_t c, std::string* out) {
  char buf[5];
  std::snprintf(buf, sizeof buf, "\\x%02X", c);
  out->append(buf);
}

void AppendCut(size_t left, std::string* out) {
  out->append("...(");
  out->append(std::to_string(left));
  out->append(" more bytes)");
}

}  // namespace

std::string EscapeText(std::string_view s, size_t max_chars, bool escape_quotes) {
  std::string out;
  size_t chars = 0;
  size_t i = 0;
  while (i < s.size()) {
    if (chars == max_chars) {
      AppendCut(s.size() - i, &out);
      return out;
    }
    const uint8_t c = static_cast<uint8_t>(s[i]);
    const size_t len = Utf8Length(s, i);
    if (len == 0) {
      AppendHex(c, &out);
      i += 1;
    } else if (len > 1) {
      out.append(s.substr(i, len));
      i += len;
    } else if (c == '\n') {
      out.append("\\n"), ++i;
    } else if (c == '\t') {
      out.append("\\t"), ++i;
    } else if (c == '\r') {
      out.append("\\r"), ++i;
    } else if (c < 0x20 || c == 0x7F) {
      AppendHex(c, &out), ++i;
    } else if (escape_quotes && (c == '"' || c == '\\')) {
      out.push_back('\\'), out.push_back(static_cast<char>(c)), ++i;
    } else {
      out.push_back(static_cast<char>(c)), ++i;
    }
    ++chars;
  }
  return out;
}

namespace {

std::string Quoted(std::string_view s, size_t max_chars) {
  // Appended, not "\"" + ...: g++ 12 warns falsely (-Wrestrict) on operator+(const char*, &&).
  std::string out(1, '"');
  out.append(EscapeText(s, max_chars, /*escape_quotes=*/true));
  out.push_back('"');
  return out;
}

}  // namespace

std::string QuoteInput(std::string_view s) { return Quoted(s, kMaxQuotedChars); }

std::string QuotePath(std::string_view path) { return Quoted(path, kMaxQuotedPathChars); }

std::string SanitizeText(std::string_view s, size_t max_bytes) {
  bool clean = s.size() <= max_bytes;
  for (size_t i = 0; clean && i < s.size();) {
    const size_t len = Utf8Length(s, i);
    if (len == 0) clean = false;
    i += len == 0 ? 1 : len;
  }
  if (clean) return std::string(s);
  // Invalid bytes become \xNN (4 bytes each): cut the input so the output stays in budget.
  std::string out;
  size_t i = 0;
  while (i < s.size()) {
    const size_t len = Utf8Length(s, i);
    const size_t step = len == 0 ? 1 : len;
    const size_t add = len == 0 ? 4 : len;
    if (out.size() + add > max_bytes) {
      AppendCut(s.size() - i, &out);
      return out;
    }
    if (len == 0) {
      AppendHex(static_cast<uint8_t>(s[i]), &out);
    } else {
      out.append(s.substr(i, len));
    }
    i += step;
  }
  return out;
}

}  // namespace alicebench
