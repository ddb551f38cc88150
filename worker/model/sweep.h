// Parameter sweeps (docs/spec-format.md section 8): ExpandSweeps replaces each algorithm entry a
// sweep names by one labelled entry per point of the sweep's grid, so that validation, the
// engine, the store, the digests and every result query see ordinary algorithm entries. It runs
// right after parsing and before ValidateSpec, wherever a submitted spec enters (the server's
// CreateJob, `alicebench run`); ValidateSpec refuses a spec that still has sweeps.
//
//   [[sweeps]]
//   [[sweeps.axes]]
//   parameter = "algorithms[label=alice].alice.gamma"
//   values = [1.1, 1.2]                  # or range = {start, stop, num, scale}
//
// expands the entry "alice" into "alice[gamma=1.1]" and "alice[gamma=1.2]", in its place.
#ifndef ALICEBENCH_WORKER_MODEL_SWEEP_H_
#define ALICEBENCH_WORKER_MODEL_SWEEP_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "alicebench/v1/spec.pb.h"
#include "worker/model/validate.h"

namespace alicebench {

// Points per axis. An axis is a list written by hand or a range; the expansion of a whole spec
// is capped at kMaxAlgorithms entries anyway, so a longer axis could never expand.
inline constexpr int kMaxSweepPoints = kMaxAlgorithms;
// Axes per sweep: every axis adds "name=value" to each expanded label, and a label is at most
// 128 characters (docs/spec-format.md section 4.8); four keep it readable in a table and a key.
inline constexpr int kMaxSweepAxes = 4;
// Sweeps per spec: each names a different entry, of which there are at most kMaxAlgorithms.
inline constexpr int kMaxSweeps = kMaxAlgorithms;
// The copies a sweep makes of its entry, in bytes: an entry may carry its own system (matrices
// of a piecewise schedule), and 64 copies of a large one would multiply what a request can make
// the server hold. 64 MiB is far above any entry of ordinary parameters (about 100 bytes).
inline constexpr int64_t kMaxSweepCopyBytes = int64_t{64} << 20;
// The entries after expansion are capped by kMaxAlgorithms (ResourceExhausted naming `sweeps`).

// Where an entry of the expanded spec comes from.
struct SweepOrigin {
  int entry = 0;           // its index in the submitted spec's algorithms
  int sweep = -1;          // the sweep that made it, or -1 (an entry no sweep names)
  int point = 0;           // its point in that sweep's grid, 0-based, first axis slowest
  int points = 1;          // the grid's size
  std::string assignment;  // "gamma=1.2,lambda=0.001" (empty when sweep == -1)
  std::string label;       // its label in the expanded spec
};

struct SweepExpansion {
  v1::ExperimentSpec spec;          // the expanded spec: ordinary entries, no sweeps
  std::vector<SweepOrigin> origin;  // one per entry of the expanded spec, in its order

  // Attribute reads `origin` only: `spec` may be moved out first.

  // `status` (an error about the expanded spec, e.g. from ValidateSpec or Experiment::Create)
  // with a field error under algorithms[k] told where entry k comes from: its path stays the
  // expanded spec's (the spec that is stored), and its message gains "(algorithms[k] is
  // LABEL: point p of P of sweeps[s], over algorithms[e])", or for an entry no sweep names its
  // index before the expansion. Anything else, and every status of a spec without sweeps, is
  // returned unchanged.
  absl::Status Attribute(const absl::Status& status) const;
  template <typename T>
  absl::StatusOr<T> Attribute(absl::StatusOr<T> result) const {
    if (result.ok()) return result;
    return Attribute(result.status());
  }
};

// Expands every sweep of `spec` (its `sweeps` cleared). A spec without sweeps comes back
// unchanged, byte for byte (CanonicalBytes and SpecHash included). Errors are InvalidArgument
// naming the sweep's field (`sweeps[0].axes[1].values[2]`, `sweeps[0].axes[0].parameter`), or
// ResourceExhausted past the caps above (`sweeps`, `sweeps[i]`, `sweeps[i].axes`, `...values`,
// `...range.num`, or `algorithms` for a spec that already has more than kMaxAlgorithms entries).
// The expanded entries are not validated here: ValidateSpec does that.
absl::StatusOr<SweepExpansion> ExpandSweeps(const v1::ExperimentSpec& spec);

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_MODEL_SWEEP_H_
