// ValidateSpec: every rule of the schema, and the documented caps and defaults it applies
// (docs/spec-format.md, "Validation"). Parsing is worker/model/spec_io.h.
#ifndef ALICEBENCH_WORKER_MODEL_VALIDATE_H_
#define ALICEBENCH_WORKER_MODEL_VALIDATE_H_

#include <cstdint>

#include "absl/status/status.h"
#include "alicebench/v1/spec.pb.h"

namespace alicebench {

// Documented caps (docs/spec-format.md): a job larger than these is refused at the edge.
inline constexpr int64_t kMaxHorizon = 10'000'000;
inline constexpr int64_t kMaxTrials = 100'000;
inline constexpr int64_t kMaxTrialSteps = 2'000'000'000;  // trials * horizon * algorithms
inline constexpr int kMaxDimension = 64;                  // n and m
inline constexpr int kMaxAlgorithms = 64;
// Checkpoints of a trial's series (each stored trial holds six series of this length, and the
// grid is built while the request is validated): 50x the default grid of 2200.
inline constexpr int64_t kMaxCheckpoints = 100'000;

// The default checkpoint grid (SPEC section 2): every step up to kDefaultDenseCheckpoints,
// then kDefaultLogCheckpoints geometric points to T.
inline constexpr int64_t kDefaultDenseCheckpoints = 2000;
inline constexpr int64_t kDefaultLogCheckpoints = 200;

// AliceParams defaults: the paper's Section 5 settings (SPEC section 3), used where a field is
// absent. ValidateSpec checks the effective values (e.g. alpha in (1/gamma, 1)).
inline constexpr double kAliceDefaultAlpha = 0.9;
inline constexpr double kAliceDefaultLambda = 0.001;
inline constexpr double kAliceDefaultGamma = 1.2;
inline constexpr int64_t kAliceDefaultTw = 1;
inline constexpr int64_t kAliceDefaultTc = 1;
inline constexpr double kAliceDefaultExploreScale = 1.0;

// Every rule of the schema (shapes, finiteness, ranges, caps, unique labels, ...). The first
// violation is returned as InvalidArgument "field.path: what is wrong"; caps give
// ResourceExhausted with the limit in the message.
absl::Status ValidateSpec(const v1::ExperimentSpec& spec);

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_MODEL_VALIDATE_H_
