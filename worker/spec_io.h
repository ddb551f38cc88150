// Spec files -> ExperimentSpec, and the validation every entry point runs.
//
// TOML (toml++) or JSON, matrices as nested arrays. The parser walks the document against the
// proto descriptors so that unknown fields, wrong types and ragged or non-finite matrices are
// reported with their field path ("system.A: row 2 has 2 entries, expected 3"), then hands the
// normalised JSON to protobuf's JsonStringToMessage.
#ifndef ALICEBENCH_WORKER_SPEC_IO_H_
#define ALICEBENCH_WORKER_SPEC_IO_H_

#include <cstdint>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "alicebench/v1/spec.pb.h"

namespace alicebench {

enum class SpecFormat { kToml, kJson };

// Documented caps (docs/spec-format.md): a job larger than these is refused at the edge.
inline constexpr int64_t kMaxHorizon = 10'000'000;
inline constexpr int64_t kMaxTrials = 100'000;
inline constexpr int64_t kMaxTrialSteps = 2'000'000'000;  // trials * horizon * algorithms
inline constexpr int kMaxDimension = 64;                   // n and m
inline constexpr int kMaxAlgorithms = 64;

// AliceParams defaults: the paper's Section 5 settings (SPEC section 3), used where a field is
// absent. ValidateSpec checks the effective values (e.g. alpha in (1/gamma, 1)).
inline constexpr double kAliceDefaultAlpha = 0.9;
inline constexpr double kAliceDefaultLambda = 0.001;
inline constexpr double kAliceDefaultGamma = 1.2;
inline constexpr int64_t kAliceDefaultTw = 1;
inline constexpr int64_t kAliceDefaultTc = 1;
inline constexpr double kAliceDefaultExploreScale = 1.0;

// Parses `text`. Relative paths inside the spec (disturbance.csv_path) resolve against
// `base_dir`; an explicit CSV sequence is loaded into disturbance.sequence and csv_path cleared,
// so the returned spec is self-contained. Returns InvalidArgument naming the field on any error.
// Does not run ValidateSpec.
absl::StatusOr<v1::ExperimentSpec> ParseSpec(std::string_view text, SpecFormat format,
                                             const std::string& base_dir = ".");

// Reads and parses a file; the format follows the extension (.toml, .json).
absl::StatusOr<v1::ExperimentSpec> ParseSpecFile(const std::string& path);

// Every rule of the schema (shapes, finiteness, ranges, caps, unique labels, ...). The first
// violation is returned as InvalidArgument "field.path: what is wrong"; caps give
// ResourceExhausted with the limit in the message.
absl::Status ValidateSpec(const v1::ExperimentSpec& spec);

// Deterministic serialisation (for hashing and storage) and its FNV-1a 64 hash.
std::string CanonicalBytes(const v1::ExperimentSpec& spec);
uint64_t SpecHash(const v1::ExperimentSpec& spec);

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_SPEC_IO_H_
