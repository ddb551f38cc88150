#include "server/page_token.h"

#include <string_view>

#include "absl/strings/escaping.h"
#include "worker/common/field_error.h"
#include "worker/common/fnv.h"

namespace alicebench {
namespace {

constexpr unsigned char kTokenVersion = 1;

absl::Status BadToken(const std::string& what) {
  return FieldError(absl::StatusCode::kInvalidArgument, "page_token", what);
}

}  // namespace

std::string EncodePageToken(char kind, uint64_t filter, const std::vector<int64_t>& cursor) {
  std::string raw;
  raw.push_back(static_cast<char>(kTokenVersion));
  raw.push_back(kind);
  auto put = [&raw](uint64_t v) {
    for (int i = 0; i < 8; ++i) raw.push_back(static_cast<char>((v >> (8 * i)) & 0xffU));
  };
  put(filter);
  for (int64_t v : cursor) put(static_cast<uint64_t>(v));
  put(FnvBytes(raw));
  return absl::WebSafeBase64Escape(raw);
}

absl::Status DecodePageToken(const std::string& token, char kind, uint64_t filter,
                             std::vector<int64_t>* cursor) {
  std::string raw;
  const size_t expected = 2 + 8 * (cursor->size() + 2);
  if (!absl::WebSafeBase64Unescape(token, &raw) || raw.size() != expected ||
      static_cast<unsigned char>(raw[0]) != kTokenVersion || raw[1] != kind) {
    return BadToken("not a token of this list");
  }
  auto get = [&raw](size_t at) {
    uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= uint64_t{static_cast<unsigned char>(raw[at + i])} << (8 * i);
    return v;
  };
  if (get(expected - 8) != FnvBytes(std::string_view(raw).substr(0, expected - 8))) {
    return BadToken("damaged");
  }
  if (get(2) != filter) {
    return BadToken("was issued for a different request (the filter changed)");
  }
  for (size_t i = 0; i < cursor->size(); ++i) (*cursor)[i] = static_cast<int64_t>(get(10 + 8 * i));
  return absl::OkStatus();
}

}  // namespace alicebench
