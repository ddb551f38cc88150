#include "server/errors.h"

#include <cctype>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/cord.h"
#include "absl/strings/str_cat.h"
#include "absl/types/optional.h"
#include "grpcpp/support/status.h"
#include "worker/common/field_error.h"
#include "worker/model/quote.h"

namespace alicebench {
namespace {

std::string DefaultReason(absl::StatusCode code) {
  switch (code) {
    case absl::StatusCode::kInvalidArgument:
      return kReasonInvalidRequest;
    case absl::StatusCode::kNotFound:
      return kReasonNotFound;
    case absl::StatusCode::kResourceExhausted:
      return kReasonLimitExceeded;
    case absl::StatusCode::kFailedPrecondition:
      return kReasonFailedPrecondition;
    case absl::StatusCode::kInternal:
      return kReasonInternal;
    default: {
      // The canonical code name in UPPER_SNAKE_CASE ("DEADLINE_EXCEEDED", "UNAVAILABLE", ...).
      std::string name = absl::StatusCodeToString(code);
      for (char& c : name) {
        c = c == ' ' ? '_' : static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
      }
      return name;
    }
  }
}

template <typename M>
absl::optional<M> GetPayloadMessage(const absl::Status& s, const char* type_url) {
  absl::optional<absl::Cord> cord = s.GetPayload(type_url);
  if (!cord) return absl::nullopt;
  M m;
  if (!m.ParseFromString(std::string(*cord))) return absl::nullopt;
  return m;
}

// Every text of an error on the wire: the message (grpc-message, percent-encoded, up to 3x) and
// the same text again in the details (ErrorInfo, BadRequest; base64, 4/3x). gRPC clients refuse
// more than 8 KiB of metadata by default, so each text is bounded well below a quarter of it;
// an engine message is a field path and a sentence, far shorter.
constexpr size_t kMaxErrorTextBytes = 512;
// A field path (BadRequest.field) is made of field names and indices: shorter still.
constexpr size_t kMaxFieldBytes = 200;

std::string Safe(absl::string_view s, size_t max_bytes = kMaxErrorTextBytes) {
  return SanitizeText(std::string_view(s.data(), s.size()), max_bytes);
}

bool IsPathChar(char c) {
  return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '[' ||
         c == ']' || c == '-';
}

// Request and spec paths start with a lower-case field name ("system.A", "quantiles[2]") and
// hold only names and indices; "(root)" or a quoted unknown key ("\"A B\"") are not paths a
// client can address.
bool IsFieldPath(absl::string_view path) {
  if (path.empty() || !std::islower(static_cast<unsigned char>(path[0]))) return false;
  for (char c : path) {
    if (!IsPathChar(c)) return false;
  }
  return true;
}

}  // namespace

absl::Status WithReason(absl::Status s, absl::string_view reason,
                        const std::map<std::string, std::string>& metadata) {
  if (s.ok()) return s;
  v1::ErrorInfo info;
  info.set_reason(std::string(reason));
  info.set_domain(kErrorDomain);
  for (const auto& [k, v] : metadata) (*info.mutable_metadata())[k] = v;
  s.SetPayload(kErrorInfoTypeUrl, absl::Cord(info.SerializeAsString()));
  return s;
}

absl::Status WithField(absl::Status s, absl::string_view field) {
  if (s.ok()) return s;
  v1::BadRequest bad;
  auto* v = bad.add_field_violations();
  v->set_field(std::string(field));
  absl::string_view msg = s.message();
  const std::string prefix = absl::StrCat(field, ": ");
  if (msg.substr(0, prefix.size()) == prefix) msg.remove_prefix(prefix.size());
  v->set_description(std::string(msg));
  s.SetPayload(kBadRequestTypeUrl, absl::Cord(bad.SerializeAsString()));
  return s;
}

absl::Status InvalidRequestField(absl::string_view field, absl::string_view what) {
  return WithField(WithReason(absl::InvalidArgumentError(absl::StrCat(field, ": ", what)),
                              kReasonInvalidRequest),
                   field);
}

std::optional<FieldErrorInfo> FieldOfError(const absl::Status& s) {
  std::optional<FieldErrorInfo> f = GetFieldError(s);
  if (!f || !IsFieldPath(f->path)) return std::nullopt;
  return f;
}

absl::Status InRequestField(absl::Status s, absl::string_view prefix, absl::string_view reason) {
  if (s.ok()) return s;
  absl::string_view root = prefix;  // "spec." -> "spec"
  if (!root.empty() && root.back() == '.') root.remove_suffix(1);
  const std::optional<FieldErrorInfo> field = FieldOfError(s);
  // The parser's "spec: ..." names the whole document, which is the prefix itself.
  const std::string full_field =
      !field || field->path == "spec" ? std::string(root) : absl::StrCat(prefix, field->path);
  absl::Status out =
      FieldError(s.code(), full_field, field ? field->description : std::string(s.message()));
  s.ForEachPayload([&](absl::string_view url, const absl::Cord& payload) {
    if (url != kBadRequestTypeUrl && url != kFieldErrorTypeUrl) out.SetPayload(url, payload);
  });
  out = WithField(out, full_field);
  if (!out.GetPayload(kErrorInfoTypeUrl)) out = WithReason(out, reason);
  return out;
}

v1::RpcStatus ToRpcStatus(const absl::Status& s) {
  v1::RpcStatus st;
  st.set_code(static_cast<int>(s.code()));
  st.set_message(Safe(s.message()));
  if (s.ok()) return st;
  absl::optional<v1::ErrorInfo> info = GetPayloadMessage<v1::ErrorInfo>(s, kErrorInfoTypeUrl);
  if (!info) {
    info.emplace();
    info->set_reason(DefaultReason(s.code()));
    info->set_domain(kErrorDomain);
  }
  // Metadata values may carry input (a limit's requested value): valid UTF-8 and bounded too.
  for (auto& [k, v] : *info->mutable_metadata()) v = Safe(v, kMaxFieldBytes);
  auto* any = st.add_details();
  any->set_type_url(kErrorInfoTypeUrl);
  any->set_value(info->SerializeAsString());
  absl::optional<v1::BadRequest> bad = GetPayloadMessage<v1::BadRequest>(s, kBadRequestTypeUrl);
  if (!bad && s.code() == absl::StatusCode::kInvalidArgument) {
    if (const std::optional<FieldErrorInfo> field = FieldOfError(s)) {
      bad.emplace();
      auto* v = bad->add_field_violations();
      v->set_field(field->path);
      v->set_description(field->description);
    }
  }
  if (bad) {
    for (auto& v : *bad->mutable_field_violations()) {
      v.set_field(Safe(v.field(), kMaxFieldBytes));
      v.set_description(Safe(v.description()));
    }
    auto* b = st.add_details();
    b->set_type_url(kBadRequestTypeUrl);
    b->set_value(bad->SerializeAsString());
  }
  return st;
}

grpc::Status ToGrpcStatus(const absl::Status& s) {
  if (s.ok()) return grpc::Status::OK;
  // absl and gRPC share the canonical code numbering (0..16).
  const auto code = static_cast<grpc::StatusCode>(static_cast<int>(s.code()));
  return grpc::Status(code, Safe(s.message()), ToRpcStatus(s).SerializeAsString());
}

}  // namespace alicebench
