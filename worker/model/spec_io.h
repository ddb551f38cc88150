// Spec files -> ExperimentSpec, and the spec's canonical bytes and hash. The validation every
// entry point runs is worker/model/validate.h.
//
// TOML (toml++) or JSON, matrices as nested arrays. The parser walks the document against the
// proto descriptors so that unknown fields, wrong types and ragged or non-finite matrices are
// reported with their field path ("system.A: row 2 has 2 entries, expected 3"), then hands the
// normalised JSON to protobuf's JsonStringToMessage.
#ifndef ALICEBENCH_WORKER_MODEL_SPEC_IO_H_
#define ALICEBENCH_WORKER_MODEL_SPEC_IO_H_

#include <cstdint>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "alicebench/v1/spec.pb.h"

namespace alicebench {

enum class SpecFormat { kToml, kJson };

struct ParseOptions {
  // Relative paths inside the spec (disturbance.csv_path) resolve against this directory.
  std::string base_dir = ".";
  // false: the parser opens no file at all. Every field marked `(file_reference)` in
  // spec.proto is refused (InvalidArgument naming it) whichever spelling of its key the
  // document uses, before anything is read: what a server parsing a request's text needs.
  bool resolve_files = true;
};

// Parses `text`. With file resolution on, an explicit CSV sequence is loaded into
// disturbance.sequence and csv_path cleared, so the returned spec is self-contained. Returns
// InvalidArgument naming the field on any error. Does not run ValidateSpec.
absl::StatusOr<v1::ExperimentSpec> ParseSpec(std::string_view text, SpecFormat format,
                                             const ParseOptions& options);
// The same, resolving files against `base_dir`.
absl::StatusOr<v1::ExperimentSpec> ParseSpec(std::string_view text, SpecFormat format,
                                             const std::string& base_dir = ".");

// InvalidArgument "disturbance.csv_path: ..." when any field marked `(file_reference)` is set
// in `spec`, at any depth: a spec that reaches the engine is self-contained.
absl::Status RefuseFileReferences(const v1::ExperimentSpec& spec);

// Reads and parses a file; the format follows the extension (.toml, .json).
absl::StatusOr<v1::ExperimentSpec> ParseSpecFile(const std::string& path);

// The values an integer field of a spec message can hold, and its type's name: one table for
// the parser's range check and the sweeps' (worker/model/sweep.cc).
struct IntegerFieldRange {
  __int128 lo = 0;
  __int128 hi = 0;
  const char* type = "";  // "int32", "uint32", "int64" or "uint64"
};
IntegerFieldRange IntegerRangeOf(const google::protobuf::FieldDescriptor* f);

// Deterministic serialisation (for hashing and storage) and its FNV-1a 64 hash.
std::string CanonicalBytes(const v1::ExperimentSpec& spec);
uint64_t SpecHash(const v1::ExperimentSpec& spec);

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_MODEL_SPEC_IO_H_
