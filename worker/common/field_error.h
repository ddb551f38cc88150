// Errors about one field of an input (a spec, a request): the field's path and what is wrong
// with it travel with the status as a payload, so a caller that re-roots the path ("system.A"
// -> "spec.system.A") or reports the field (google.rpc.BadRequest) reads them instead of
// parsing the message back. The message is always "<path>: <description>".
//
//   return FieldError(absl::StatusCode::kInvalidArgument, "system.A", "expected 3x3");
//   if (std::optional<FieldErrorInfo> f = GetFieldError(s)) ... f->path ... f->description
#ifndef ALICEBENCH_WORKER_COMMON_FIELD_ERROR_H_
#define ALICEBENCH_WORKER_COMMON_FIELD_ERROR_H_

#include <cstdlib>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "absl/types/optional.h"

namespace alicebench {

// The payload's key. Its value is "<length of path>:<path><description>".
inline constexpr char kFieldErrorTypeUrl[] = "type.alicebench.dev/alicebench.FieldError";

struct FieldErrorInfo {
  std::string path;         // "system.A", "labels[1]", "request_id"
  std::string description;  // "expected 3x3"
};

inline absl::Status FieldError(absl::StatusCode code, const std::string& path,
                               const std::string& description) {
  absl::Status s(code, absl::StrCat(path, ": ", description));
  s.SetPayload(kFieldErrorTypeUrl, absl::Cord(absl::StrCat(path.size(), ":", path, description)));
  return s;
}

// The field of a FieldError status, or nullopt (an OK status, or one without the payload).
inline std::optional<FieldErrorInfo> GetFieldError(const absl::Status& s) {
  const absl::optional<absl::Cord> payload = s.GetPayload(kFieldErrorTypeUrl);
  if (!payload) return std::nullopt;
  const std::string value(*payload);
  const size_t colon = value.find(':');
  if (colon == std::string::npos) return std::nullopt;
  const size_t n = std::strtoull(value.c_str(), nullptr, 10);
  if (colon + 1 + n > value.size()) return std::nullopt;
  return FieldErrorInfo{value.substr(colon + 1, n), value.substr(colon + 1 + n)};
}

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_COMMON_FIELD_ERROR_H_
