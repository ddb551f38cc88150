// Errors of the service: absl::Status inside, grpc::Status with AIP-193 details on the wire.
//
// A status may carry its machine-readable reason and the offending request field as payloads
// (keyed by the googleapis type URLs, holding the serialised ErrorInfo / BadRequest of
// proto/alicebench/v1/rpc_status.proto). ToGrpcStatus() is the one place that maps an
// absl::Status to a grpc::Status: the canonical code, the message, and a serialised
// google.rpc.Status (wire-compatible) in the binary details, always with an ErrorInfo (a reason
// derived from the code when none was attached) and, for INVALID_ARGUMENT, a BadRequest field
// violation (from a BadRequest payload, else from FieldOfError).
#ifndef ALICEBENCH_SERVER_ERRORS_H_
#define ALICEBENCH_SERVER_ERRORS_H_

#include <map>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "alicebench/v1/rpc_status.pb.h"
#include "worker/common/field_error.h"

namespace grpc {
class Status;
}

namespace alicebench {

inline constexpr char kErrorDomain[] = "alicebench";
inline constexpr char kErrorInfoTypeUrl[] = "type.googleapis.com/google.rpc.ErrorInfo";
inline constexpr char kBadRequestTypeUrl[] = "type.googleapis.com/google.rpc.BadRequest";

// Reasons (ErrorInfo.reason), stable across releases.
inline constexpr char kReasonInvalidSpec[] = "INVALID_SPEC";
inline constexpr char kReasonInvalidRequest[] = "INVALID_REQUEST";
inline constexpr char kReasonRequestIdReused[] = "REQUEST_ID_REUSED";
inline constexpr char kReasonLimitExceeded[] = "LIMIT_EXCEEDED";
inline constexpr char kReasonJobNotFound[] = "JOB_NOT_FOUND";
inline constexpr char kReasonNotFound[] = "NOT_FOUND";
inline constexpr char kReasonShuttingDown[] = "SHUTTING_DOWN";
inline constexpr char kReasonFailedPrecondition[] = "FAILED_PRECONDITION";
// A query needs what retention removed from a compacted job (docs/regress.md, Retention).
inline constexpr char kReasonCompacted[] = "COMPACTED";
inline constexpr char kReasonInternal[] = "INTERNAL";

// Attaches a reason (and metadata) to `s` (a no-op for OK).
absl::Status WithReason(absl::Status s, absl::string_view reason,
                        const std::map<std::string, std::string>& metadata = {});
// Attaches a BadRequest violation naming `field` (a path into the request).
absl::Status WithField(absl::Status s, absl::string_view field);
// InvalidArgument "<field>: <what>" with reason INVALID_REQUEST and the BadRequest field.
absl::Status InvalidRequestField(absl::string_view field, absl::string_view what);
// Prefixes the field path of an engine error (its FieldError payload, "system.A") with `prefix`
// ("spec."), in the payload, the message and the BadRequest; adds the reason when none is
// attached. An error without a field names the root (`prefix` without its dot).
absl::Status InRequestField(absl::Status s, absl::string_view prefix, absl::string_view reason);

// The request field an error names and what is wrong with it: its FieldError payload
// (worker/common/field_error.h); the message is never parsed. nullopt without the payload, or
// when its path is not one a client can address (names and indices: not "(root)" or a quoted
// key).
std::optional<FieldErrorInfo> FieldOfError(const absl::Status& s);

// The google.rpc.Status equivalent of `s` (details as described above).
v1::RpcStatus ToRpcStatus(const absl::Status& s);

// The one mapping absl::Status -> grpc::Status.
grpc::Status ToGrpcStatus(const absl::Status& s);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_ERRORS_H_
