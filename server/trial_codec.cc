#include "server/trial_codec.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>
#include <limits>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"

namespace alicebench {
namespace {

// Format v1 (little-endian; docs/storage.md):
//   header, kHeaderSize bytes:
//     0  u32 magic kMagic ("ABTS")      4  u8 version      5  u8 outcome
//     6  u8 series count (5)            7  u8 counter columns (6)
//     8  u32 checkpoints n             12  u32 reserved (0)
//    16  u64 total length of the blob  24  i64 failure_step   32  u64 digest
//   per series, in TrialResult order (cum_cost, cum_comparator_cost, x_norm2, x_norminf,
//   u_norm2): varint m (0 <= m <= n, raw prefix), m raw doubles, then (m < n) one double that
//   repeats for the remaining n - m checkpoints;
//   per counter column (solver_calls, infeasible_steps, max_iter_steps, deadband_steps,
//   fallbacks, epochs): varint r (number of runs), r x (varint run length >= 1, zigzag varint
//   delta): the column's deltas from the previous checkpoint (from 0 for the first), wrapping
//   64-bit arithmetic so every int64 round-trips; run lengths sum to n;
//   trailer: u64 TrialBlobChecksum of every byte before it.
constexpr uint32_t kMagic = 0x53544241;  // bytes "ABTS"
constexpr size_t kHeaderSize = 40;
constexpr size_t kTrailerSize = 8;
constexpr int kSeriesCount = 5;
constexpr int kCounterColumns = 6;
constexpr size_t kMaxVarintBytes = 10;  // ceil(64 / 7)
// A constant tail shorter than this is stored raw: the tail form costs one double, so a tail of
// one value saves nothing.
constexpr size_t kMinTail = 2;

static_assert(std::endian::native == std::endian::little || std::endian::native == std::endian::big,
              "mixed-endian hosts are not supported");
constexpr bool kLittleHost = std::endian::native == std::endian::little;

void PutU64(std::string* out, uint64_t v) {
  char b[8];
  for (int i = 0; i < 8; ++i) b[i] = static_cast<char>((v >> (8 * i)) & 0xffU);
  out->append(b, 8);
}
void PutU32(std::string* out, uint32_t v) {
  char b[4];
  for (int i = 0; i < 4; ++i) b[i] = static_cast<char>((v >> (8 * i)) & 0xffU);
  out->append(b, 4);
}
uint64_t GetU64(const unsigned char* p) {
  if constexpr (kLittleHost) {
    uint64_t v;  // one unaligned load (the byte loop below is not fused by g++ 12: 3x slower)
    std::memcpy(&v, p, sizeof(v));
    return v;
  } else {
    uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= uint64_t{p[i]} << (8 * i);
    return v;
  }
}
uint32_t GetU32(const unsigned char* p) {
  uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= uint32_t{p[i]} << (8 * i);
  return v;
}
void PutVarint(std::string* out, uint64_t v) {
  while (v >= 0x80) {
    out->push_back(static_cast<char>((v & 0x7f) | 0x80));
    v >>= 7;
  }
  out->push_back(static_cast<char>(v));
}
uint64_t ZigZag(uint64_t delta) {  // delta is an int64 in two's complement
  return (delta << 1) ^ (0 - (delta >> 63));
}
uint64_t UnZigZag(uint64_t z) { return (z >> 1) ^ (0 - (z & 1)); }

// Raw doubles: bit patterns, little-endian.
void PutDoubles(std::string* out, const double* v, size_t count) {
  if (count == 0) return;  // `v` may be null (an empty vector's data())
  if constexpr (kLittleHost) {
    out->append(reinterpret_cast<const char*>(v), count * sizeof(double));
  } else {
    for (size_t i = 0; i < count; ++i) PutU64(out, std::bit_cast<uint64_t>(v[i]));
  }
}

absl::Status Corrupt(const std::string& what) {
  return absl::DataLossError(absl::StrCat("trial blob: ", what));
}

// Bounds-checked reader over the blob body.
class Reader {
 public:
  Reader(const unsigned char* p, size_t size) : p_(p), end_(p + size) {}
  size_t remaining() const { return static_cast<size_t>(end_ - p_); }
  bool Varint(uint64_t* v) {
    uint64_t r = 0;
    for (size_t i = 0; i < kMaxVarintBytes; ++i) {
      if (p_ == end_) return false;
      const uint64_t byte = *p_++;
      // The 10th byte may only carry the 64th bit.
      if (i == kMaxVarintBytes - 1 && byte > 1) return false;
      r |= (byte & 0x7f) << (7 * i);
      if ((byte & 0x80) == 0) {
        *v = r;
        return true;
      }
    }
    return false;
  }
  void Skip(size_t bytes) { p_ += bytes; }  // REQUIRES: bytes <= remaining()
  bool Doubles(double* out, size_t count) {
    if (count > remaining() / sizeof(double)) return false;
    if (count == 0) return true;  // `out` may be null (an empty vector's data())
    if constexpr (kLittleHost) {
      std::memcpy(out, p_, count * sizeof(double));
    } else {
      for (size_t i = 0; i < count; ++i)
        out[i] = std::bit_cast<double>(GetU64(p_ + 8 * i));
    }
    p_ += count * sizeof(double);
    return true;
  }

 private:
  const unsigned char* p_;
  const unsigned char* end_;
};

constexpr uint64_t kK1 = 0x9e3779b97f4a7c15ULL;  // odd: x -> x * kK1 is a bijection mod 2^64
constexpr uint64_t kK2 = 0xc2b2ae3d27d4eb4fULL;  // odd
constexpr uint64_t kK3 = 0x165667b19e3779f9ULL;  // odd

// One lane step. For a fixed word it is a bijection of the state (add, rotate, multiply by an
// odd constant), and for a fixed state it is injective in the word: a single changed word
// changes the lane, and every later step keeps it changed.
inline uint64_t Round(uint64_t lane, uint64_t word) {
  return std::rotl(lane + word * kK1, 31) * kK2;
}
inline uint64_t Avalanche(uint64_t h) {  // a bijection (xorshift and odd multiply)
  h ^= h >> 33;
  h *= kK2;
  h ^= h >> 29;
  h *= kK3;
  h ^= h >> 32;
  return h;
}

const std::array<std::vector<double> TrialResult::*, kSeriesCount> kSeries = {
    &TrialResult::cum_cost, &TrialResult::cum_comparator_cost, &TrialResult::x_norm2,
    &TrialResult::x_norminf, &TrialResult::u_norm2};
constexpr std::array<const char*, kSeriesCount> kSeriesNames = {
    "cum_cost", "cum_comparator_cost", "x_norm2", "x_norminf", "u_norm2"};
const std::array<int64_t Counters::*, kCounterColumns> kCounterFields = {
    &Counters::solver_calls, &Counters::infeasible_steps, &Counters::max_iter_steps,
    &Counters::deadband_steps, &Counters::fallbacks, &Counters::epochs};

// The body after the header: the series, then the counter columns. kFill = false only
// validates (no allocation, nothing written to *r).
template <bool kFill>
absl::Status ParseBody(Reader in, uint64_t n, uint32_t fields, TrialResult* r) {
  for (int s = 0; s < kSeriesCount; ++s) {
    uint64_t m = 0;
    if (!in.Varint(&m) || m > n) {
      return Corrupt(absl::StrCat(kSeriesNames[s], ": bad prefix length"));
    }
    const uint64_t stored = m < n ? m + 1 : m;  // the raw prefix, plus the tail value
    if (stored > in.remaining() / sizeof(double)) {
      return Corrupt(absl::StrCat(kSeriesNames[s], ": truncated"));
    }
    if (kFill && (fields & (1u << s)) != 0) {
      std::vector<double>& v = r->*kSeries[s];
      v.resize(n);
      in.Doubles(v.data(), m);
      if (m < n) {
        double tail = 0.0;
        in.Doubles(&tail, 1);
        std::fill(v.begin() + static_cast<std::ptrdiff_t>(m), v.end(), tail);
      }
    } else {
      if (kFill) (r->*kSeries[s]).clear();
      in.Skip(stored * sizeof(double));
    }
  }

  const bool fill_counters = kFill && (fields & kFieldCounters) != 0;
  if (fill_counters) {
    r->counters.assign(n, Counters{});
  } else if (kFill) {
    r->counters.clear();
  }
  for (int c = 0; c < kCounterColumns; ++c) {
    uint64_t runs = 0;
    if (!in.Varint(&runs) || runs > n || (n > 0 && runs == 0)) {
      return Corrupt(absl::StrCat("counter column ", c, ": bad run count"));
    }
    uint64_t k = 0;
    [[maybe_unused]] uint64_t value = 0;
    for (uint64_t j = 0; j < runs; ++j) {
      uint64_t length = 0, zz = 0;
      if (!in.Varint(&length) || !in.Varint(&zz) || length == 0 || length > n - k) {
        return Corrupt(absl::StrCat("counter column ", c, ": bad run"));
      }
      if (fill_counters) {
        const uint64_t delta = UnZigZag(zz);
        for (uint64_t e = k + length; k < e; ++k) {
          value += delta;
          r->counters[k].*kCounterFields[c] = static_cast<int64_t>(value);
        }
      } else {
        k += length;
      }
    }
    if (k != n) return Corrupt(absl::StrCat("counter column ", c, ": runs do not cover it"));
  }
  if (in.remaining() != 0) {
    return Corrupt(absl::StrCat(in.remaining(), " unexpected bytes after the counters"));
  }
  return absl::OkStatus();
}

#define STORE_CODEC_RETURN_IF_ERROR(expr) \
  do {                                    \
    absl::Status _st = (expr);            \
    if (!_st.ok()) return _st;            \
  } while (0)

}  // namespace

uint64_t TrialBlobChecksum(std::string_view bytes) {
  const auto* p = reinterpret_cast<const unsigned char*>(bytes.data());
  const size_t size = bytes.size();
  // Four independent lanes over 32-byte blocks (they pipeline), then the remaining words.
  uint64_t lane[4] = {kK1, kK2, kK3, kK1 ^ kK2};
  size_t i = 0;
  for (; i + 32 <= size; i += 32) {
    for (int l = 0; l < 4; ++l) lane[l] = Round(lane[l], GetU64(p + i + 8 * l));
  }
  for (int l = 0; i + 8 <= size; i += 8, ++l) lane[l] = Round(lane[l], GetU64(p + i));
  if (i < size) {  // the last partial word, zero-padded; the length below separates paddings
    uint64_t w = 0;
    for (size_t j = 0; i + j < size; ++j) w |= uint64_t{p[i + j]} << (8 * j);
    lane[3] = Round(lane[3], w);
  }
  // Each lane enters through a bijection, so a change of one lane changes the sum.
  uint64_t h = std::rotl(lane[0], 1) + std::rotl(lane[1], 7) + std::rotl(lane[2], 12) +
               std::rotl(lane[3], 18);
  h = Round(h, static_cast<uint64_t>(size));
  return Avalanche(h);
}

absl::StatusOr<std::string> EncodeTrialSeries(const TrialResult& r) {
  const size_t n = r.cum_cost.size();
  if (static_cast<uint64_t>(n) > static_cast<uint64_t>(kMaxTrialCheckpoints)) {
    return absl::InvalidArgumentError(absl::StrCat("cum_cost: ", n, " checkpoints, more than ",
                                                   kMaxTrialCheckpoints));
  }
  for (int s = 0; s < kSeriesCount; ++s) {
    const size_t len = (r.*kSeries[s]).size();
    if (len != n) {
      return absl::InvalidArgumentError(absl::StrCat(kSeriesNames[s], ": ", len,
                                                     " checkpoints, cum_cost has ", n));
    }
  }
  if (r.counters.size() != n) {
    return absl::InvalidArgumentError(
        absl::StrCat("counters: ", r.counters.size(), " checkpoints, cum_cost has ", n));
  }
  const int outcome = static_cast<int>(r.outcome);
  if (outcome < 0 || outcome > static_cast<int>(Outcome::kAlgorithmFailed)) {
    return absl::InvalidArgumentError(absl::StrCat("outcome: unknown value ", outcome));
  }

  std::string out;
  out.reserve(kHeaderSize + kSeriesCount * (n * sizeof(double) + 16) + kCounterColumns * 8 +
              kTrailerSize);
  PutU32(&out, kMagic);
  out.push_back(static_cast<char>(kTrialCodecVersion));
  out.push_back(static_cast<char>(outcome));
  out.push_back(static_cast<char>(kSeriesCount));
  out.push_back(static_cast<char>(kCounterColumns));
  PutU32(&out, static_cast<uint32_t>(n));
  PutU32(&out, 0);
  PutU64(&out, 0);  // total length, patched below
  PutU64(&out, static_cast<uint64_t>(r.failure_step));
  PutU64(&out, r.digest);

  for (int s = 0; s < kSeriesCount; ++s) {
    const std::vector<double>& v = r.*kSeries[s];
    // Longest bit-identical tail (compare bit patterns: NaN != NaN and -0.0 == 0.0 as doubles).
    size_t m = n;
    if (n > 0) {
      const uint64_t last = std::bit_cast<uint64_t>(v[n - 1]);
      size_t k = n - 1;
      while (k > 0 && std::bit_cast<uint64_t>(v[k - 1]) == last) --k;
      if (n - k >= kMinTail) m = k;
    }
    PutVarint(&out, m);
    PutDoubles(&out, v.data(), m);
    if (m < n) PutDoubles(&out, &v[n - 1], 1);
  }

  for (int c = 0; c < kCounterColumns; ++c) {
    // Runs of equal deltas: (length, delta) pairs.
    std::vector<std::pair<uint64_t, uint64_t>> runs;
    uint64_t prev = 0;
    for (size_t k = 0; k < n; ++k) {
      const uint64_t value = static_cast<uint64_t>(r.counters[k].*kCounterFields[c]);
      const uint64_t delta = value - prev;  // wrapping: exact for every pair of int64
      prev = value;
      if (!runs.empty() && runs.back().second == delta) {
        ++runs.back().first;
      } else {
        runs.emplace_back(1, delta);
      }
    }
    PutVarint(&out, runs.size());
    for (const auto& [length, delta] : runs) {
      PutVarint(&out, length);
      PutVarint(&out, ZigZag(delta));
    }
  }

  const uint64_t total = out.size() + kTrailerSize;
  for (int i = 0; i < 8; ++i) out[16 + i] = static_cast<char>((total >> (8 * i)) & 0xffU);
  PutU64(&out, TrialBlobChecksum(out));
  return out;
}

absl::StatusOr<int64_t> PeekTrialCheckpoints(std::string_view blob) {
  const auto* p = reinterpret_cast<const unsigned char*>(blob.data());
  if (blob.size() < kHeaderSize + kTrailerSize) {
    return Corrupt(absl::StrCat(blob.size(), " bytes, shorter than the header"));
  }
  if (GetU32(p) != kMagic) return Corrupt("bad magic");
  return static_cast<int64_t>(GetU32(p + 8));
}

absl::Status DecodeTrialSeries(std::string_view blob, TrialResult* r, uint32_t fields) {
  const auto* p = reinterpret_cast<const unsigned char*>(blob.data());
  const size_t size = blob.size();
  if (size < kHeaderSize + kTrailerSize) {
    return Corrupt(absl::StrCat(size, " bytes, shorter than the header"));
  }
  if (GetU32(p) != kMagic) return Corrupt("bad magic (not a trial blob)");
  if (p[4] != kTrialCodecVersion) {
    return Corrupt(absl::StrCat("format version ", int{p[4]}, ", this binary reads version ",
                                int{kTrialCodecVersion}));
  }
  const uint64_t total = GetU64(p + 16);
  if (total != size) {
    return Corrupt(absl::StrCat("header says ", total, " bytes, blob has ", size));
  }
  const uint64_t stored_checksum = GetU64(p + size - kTrailerSize);
  if (stored_checksum != TrialBlobChecksum(blob.substr(0, size - kTrailerSize))) {
    return Corrupt("checksum mismatch");
  }
  // The checksum makes accidental damage past this point vanishingly unlikely, but a blob
  // built to pass it must still not crash us: everything below stays bounds-checked.
  if (p[5] > static_cast<unsigned char>(Outcome::kAlgorithmFailed)) {
    return Corrupt(absl::StrCat("unknown outcome ", int{p[5]}));
  }
  if (p[6] != kSeriesCount || p[7] != kCounterColumns) {
    return Corrupt(absl::StrCat(int{p[6]}, " series and ", int{p[7]},
                                " counter columns, version 1 has ", kSeriesCount, " and ",
                                kCounterColumns));
  }
  const uint64_t n = GetU32(p + 8);
  if (n > static_cast<uint64_t>(kMaxTrialCheckpoints)) {
    return Corrupt(absl::StrCat(n, " checkpoints, more than ", kMaxTrialCheckpoints));
  }
  if (GetU32(p + 12) != 0) return Corrupt("reserved header field is not 0");
  r->outcome = static_cast<Outcome>(p[5]);
  r->failure_step = static_cast<int64_t>(GetU64(p + 24));
  r->digest = GetU64(p + 32);

  // Two passes over the body: the first checks the whole structure without allocating (so a
  // damaged checkpoint count cannot make us size gigabytes of series for a blob that would be
  // rejected anyway), the second fills *r.
  const unsigned char* body = p + kHeaderSize;
  const size_t body_size = size - kHeaderSize - kTrailerSize;
  STORE_CODEC_RETURN_IF_ERROR((ParseBody<false>(Reader(body, body_size), n, fields, r)));
  return ParseBody<true>(Reader(body, body_size), n, fields, r);
}

}  // namespace alicebench
