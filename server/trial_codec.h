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
// DataLoss, never a crash or an over-allocation. Versions 1 to 3 are read; 3 is written.
//
// From version 3 the comparator series may be stored apart (the store keeps it once per trial
// and distinct comparator, docs/storage.md): the blob then names it by its key, and every series
// of the blob bit-identical to it (the comparator itself, and the cost of `optimal`, which is
// the comparator) costs no bytes; a decode needs that comparator blob beside it.
#ifndef ALICEBENCH_SERVER_TRIAL_CODEC_H_
#define ALICEBENCH_SERVER_TRIAL_CODEC_H_

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "worker/model/trial.h"

namespace alicebench {

// Written; versions 1 (all raw) and 2 (no comparator stored apart) are still read.
inline constexpr uint8_t kTrialCodecVersion = 3;

// Encodes outcome, failure_step, digest, the five double series and the counters (algorithm
// and trial are the row's key, not part of the blob). InvalidArgument naming the field when the
// series have unequal lengths (counters included) or there are more than kMaxTrialCheckpoints.
// With `comparator` (and at least one checkpoint), cum_comparator_cost is stored apart:
// *comparator receives its comparator blob (EncodeComparatorSeries), the returned blob refers
// to it by ComparatorKey, and a decode of it needs it. Without (or with no checkpoints),
// *comparator is cleared and the blob holds every series itself.
absl::StatusOr<std::string> EncodeTrialSeries(const TrialResult& r,
                                              std::string* comparator = nullptr);
// The same into *blob, whose capacity is reused (the store recycles its buffers: writing into
// memory the process has already touched saves the page faults of fresh memory). On an error
// *blob is unspecified.
absl::Status EncodeTrialSeriesInto(const TrialResult& r, std::string* blob,
                                   std::string* comparator);

// A comparator series stored apart: a small self-checked blob of its own (magic, checkpoint
// count, length, the series in the trial blob's raw or XOR form, a trailing checksum).
// Deterministic: bit-identical series give identical bytes.
std::string EncodeComparatorSeries(const std::vector<double>& series);
// The same into *blob, whose capacity is reused.
void EncodeComparatorSeriesInto(const std::vector<double>& series, std::string* blob);
// The key a trial blob refers to a comparator blob by: its trailing checksum (0 for a blob
// shorter than the trailer). Not verified: DecodeComparatorSeries checks it.
uint64_t ComparatorKey(std::string_view comparator_blob);
// Decodes a comparator blob into *series, or only checks it (header, length, checksum and
// structure) when series is null. DataLoss("trial blob: comparator: ...") when malformed.
absl::Status DecodeComparatorSeries(std::string_view comparator_blob, std::vector<double>* series);
// The key of the comparator a trial blob refers to, or nullopt when it holds its own (header
// only, checksum not verified).
absl::StatusOr<std::optional<uint64_t>> PeekTrialComparator(std::string_view blob);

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
// whatever the mask, and so is the comparator blob it refers to (`comparator`: present, its key
// the one the blob names, its checksum and checkpoint count), which is decoded only when a
// selected series is stored as that comparator. DataLoss("trial blob: ...") on any malformed
// input or a missing or wrong comparator; *r is then unspecified.
absl::Status DecodeTrialSeries(std::string_view blob, TrialResult* r,
                               uint32_t fields = kAllTrialFields, std::string_view comparator = {});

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
