// FNV-1a, 64 bit: the one hash of the tree (spec hashes, trial digests, page-token checks,
// random stream ids). Offset basis and prime from the FNV specification
// (Fowler, Noll, Vo; draft-eastlake-fnv). Not a cryptographic hash: it detects accidental
// change, never tampering.
#ifndef ALICEBENCH_WORKER_COMMON_FNV_H_
#define ALICEBENCH_WORKER_COMMON_FNV_H_

#include <cstdint>
#include <string_view>

namespace alicebench {

inline constexpr uint64_t kFnvOffset = 0xcbf29ce484222325ULL;
inline constexpr uint64_t kFnvPrime = 0x100000001b3ULL;

// One byte at a time (the specification's FNV-1a).
constexpr uint64_t FnvBytes(std::string_view bytes, uint64_t h = kFnvOffset) {
  for (const char c : bytes) {
    h ^= static_cast<unsigned char>(c);
    h *= kFnvPrime;
  }
  return h;
}

// One 64-bit word per multiply: FNV-1a's step applied to whole words (used where ~10^4 words
// are mixed per record; not the same value as FnvBytes over the word's bytes).
constexpr void FnvMixWord(uint64_t* h, uint64_t word) {
  *h ^= word;
  *h *= kFnvPrime;
}

}  // namespace alicebench

#endif  // ALICEBENCH_WORKER_COMMON_FNV_H_
