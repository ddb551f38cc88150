// The BLOB encoding of one TrialResult's series, as the store keeps it (docs/storage.md).
//
// Exact: every double keeps its 64-bit pattern (-0.0, infinities and NaN payloads survive),
// counters their integer values. Compact: each series takes the smallest of three exact forms
// (raw doubles; a copy of an earlier series of the blob; each value XOR its predecessor, with
// only the bytes that differ stored), a constant tail of a series (the +inf tail of a failed
// trial) is stored once, and each counter column as runs of equal deltas (counters are constant
// or grow by a fixed step, so a column usually costs a few bytes for the whole trial).
// Self-describing and checked: a fixed header carries a magic, the format version, the series
// and counter counts, the checkpoint count and the total length; a 64-bit checksum trails the
// blob. Decoding never trusts the input: any truncation, bad length or corruption gives
// DataLoss, never a crash or an over-allocation. Versions 1 and 2 are read; 2 is written.
#ifndef ALICEBENCH_SERVER_TRIAL_CODEC_H_
#define ALICEBENCH_SERVER_TRIAL_CODEC_H_

#include <cstdint>
#include <string>
#include <string_view>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "worker/model/trial.h"

namespace alicebench {

inline constexpr uint8_t kTrialCodecVersion = 2;  // written; version 1 (all raw) is still read

// Encodes outcome, failure_step, digest, the five double series and the counters (algorithm
// and trial are the row's key, not part of the blob). InvalidArgument naming the field when the
// series have unequal lengths (counters included) or there are more than kMaxTrialCheckpoints.
absl::StatusOr<std::string> EncodeTrialSeries(const TrialResult& r);

// The parts of a TrialResult a decode can fill (bit mask).
enum TrialField : uint32_t {
  kFieldCumCost = 1u << 0,
  kFieldCumComparatorCost = 1u << 1,
  kFieldXNorm2 = 1u << 2,
  kFieldXNormInf = 1u << 3,
  kFieldUNorm2 = 1u << 4,
  kFieldCounters = 1u << 5,
  kAllTrialFields = (1u << 6) - 1,
};

// Fills outcome, failure_step, digest and the parts of *r that `fields` selects; unselected
// series (and counters) are cleared, so with a partial mask r->digest no longer describes *r.
// algorithm and trial are left alone. The whole blob is checked (checksum and structure)
// whatever the mask. DataLoss("trial blob: ...") on any malformed input; *r is then
// unspecified.
absl::Status DecodeTrialSeries(std::string_view blob, TrialResult* r,
                               uint32_t fields = kAllTrialFields);

// The checkpoint count a blob's header declares (cheap: header only, checksum not verified).
absl::StatusOr<int64_t> PeekTrialCheckpoints(std::string_view blob);

// 2^28 checkpoints (~10 GB of series) is far beyond any spec the service accepts; the cap keeps
// a corrupt header from asking for a huge allocation.
inline constexpr int64_t kMaxTrialCheckpoints = int64_t{1} << 28;

// The blob checksum (exposed for tests): a 64-bit word-wise hash in which every step is a
// bijection of the state, so ANY change confined to one 8-byte word is always detected.
uint64_t TrialBlobChecksum(std::string_view bytes);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_TRIAL_CODEC_H_
