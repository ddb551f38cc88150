#include "server/trial_codec.h"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>
#include <limits>
#include <optional>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"

namespace alicebench {
namespace {

// Format (little-endian; docs/storage.md). Version 3 is written; versions 1 to 3 are read.
//   header, kHeaderSize bytes (kHeaderSizeV3 in version 3):
//     0  u32 magic kMagic ("ABTS")      4  u8 version      5  u8 outcome
//     6  u8 series count (5)            7  u8 counter columns (6)
//     8  u32 checkpoints n             12  u32 flags (0 before version 3)
//    16  u64 total length of the blob  24  i64 failure_step   32  u64 digest
//    40  u64 comparator key (version 3 only; 0 unless flags has kFlagSharedComparator)
//   per series, in TrialResult order (cum_cost, cum_comparator_cost, x_norm2, x_norminf,
//   u_norm2), from version 2 a mode byte first (version 1 has none and is always kModeRaw):
//     kModeRaw:  varint m (0 <= m <= n, the prefix), m raw doubles, then (m < n) one double that
//                repeats for the remaining n - m checkpoints;
//     kModeSame: u8 j: the series is bit-identical to the earlier series j, which is neither
//                kModeSame nor kModeShared;
//     kModeShared (version 3, with kFlagSharedComparator): no bytes: the series is bit-identical
//                to the comparator stored apart, the comparator blob whose key (its checksum)
//                the header holds (the comparator of every arm of a trial, and the cost of
//                `optimal`, which is the comparator itself);
//     kModeXor:  varint m (as kModeRaw), ceil(m / 2) control bytes, the payload (sum of the c_i
//                bytes), then (m < n) the tail double. Value i is the bit pattern of value i - 1
//                (0 before the first) XOR d_i; d_i's low c_i bytes are in the payload, in order,
//                and c_i (0..8, the low nibble of control byte i / 2 for even i, the high one for
//                odd i; an unused last nibble is 0) is the fewest bytes that hold it.
//                Neighbouring values of a series share sign, exponent and leading mantissa bits,
//                so d_i has leading zero bytes; a repeated value costs half a byte.
//   per counter column (solver_calls, infeasible_steps, max_iter_steps, deadband_steps,
//   fallbacks, epochs): varint r (number of runs), r x (varint run length >= 1, zigzag varint
//   delta): the column's deltas from the previous checkpoint (from 0 for the first), wrapping
//   64-bit arithmetic so every int64 round-trips; run lengths sum to n;
//   trailer: u64 TrialBlobChecksum of every byte before it.
//
// A comparator blob (one series stored apart, EncodeComparatorSeries):
//     0  u32 magic kComparatorMagic ("ABTC")   4  u8 version (1)   5..7 zero
//     8  u32 checkpoints n   12  u32 zero   16  u64 total length of the blob
//   the series as above (a mode byte, kModeRaw or kModeXor, and its body), then the trailer:
//   u64 TrialBlobChecksum of every byte before it, which is also the blob's key.
constexpr uint32_t kMagic = 0x53544241;            // bytes "ABTS"
constexpr uint32_t kComparatorMagic = 0x43544241;  // bytes "ABTC"
constexpr uint8_t kComparatorVersion = 1;
constexpr size_t kHeaderSize = 40;
constexpr size_t kHeaderSizeV3 = 48;
constexpr size_t kComparatorHeaderSize = 24;
constexpr uint32_t kFlagSharedComparator = 1;
constexpr size_t kTrailerSize = 8;
constexpr int kSeriesCount = 5;
constexpr int kCounterColumns = 6;
constexpr size_t kMaxVarintBytes = 10;  // ceil(64 / 7)
constexpr uint8_t kFirstReadableVersion = 1;
enum SeriesMode : uint8_t { kModeRaw = 0, kModeSame = 1, kModeXor = 2, kModeShared = 3 };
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
size_t VarintSize(uint64_t v) {
  size_t bytes = 1;
  for (; v >= 0x80; v >>= 7) ++bytes;
  return bytes;
}
uint64_t ZigZag(uint64_t delta) {  // delta is an int64 in two's complement
  return (delta << 1) ^ (0 - (delta >> 63));
}
uint64_t UnZigZag(uint64_t z) { return (z >> 1) ^ (0 - (z & 1)); }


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
  bool Byte(uint8_t* b) {
    if (p_ == end_) return false;
    *b = *p_++;
    return true;
  }
  const unsigned char* pos() const { return p_; }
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

// Bytes needed for d (0 for 0): its low bytes up to the highest non-zero one. Branch-free.
inline unsigned SignificantBytes(uint64_t d) {
  return (64u - static_cast<unsigned>(std::countl_zero(d)) + 7u) / 8u;
}

// kLowBytes[c]: the mask of the low c bytes.
constexpr std::array<uint64_t, 9> kLowBytes = {
    0, 0xff, 0xffff, 0xffffff, 0xffffffff, 0xffffffffff, 0xffffffffffff, 0xffffffffffffff,
    ~uint64_t{0}};

// The low `count` (0..8) bytes at p, little-endian. `p + 8 <= hard_end` allows one 8-byte load;
// the bytes past `count` are masked off.
inline uint64_t LoadLowBytes(const unsigned char* p, unsigned count,
                             const unsigned char* hard_end) {
  if (kLittleHost && hard_end - p >= 8) return GetU64(p) & kLowBytes[count];
  uint64_t v = 0;
  for (unsigned i = 0; i < count; ++i) v |= uint64_t{p[i]} << (8 * i);
  return v;
}

// kControlBytes[b]: the payload bytes control byte b announces (both nibbles, each 0..8), or
// kBadControl when a nibble is above 8.
constexpr unsigned kBadControl = 1u << 16;
constexpr std::array<unsigned, 256> kControlBytes = [] {
  std::array<unsigned, 256> t{};
  for (unsigned b = 0; b < 256; ++b) {
    const unsigned lo = b & 0x0fU, hi = b >> 4;
    t[b] = lo > 8 || hi > 8 ? kBadControl : lo + hi;
  }
  return t;
}();

// Writes the 8 bytes of d little-endian at p (the caller keeps the low `SignificantBytes`).
inline void StoreU64(char* p, uint64_t d) {
  if constexpr (kLittleHost) {
    std::memcpy(p, &d, sizeof(d));
  } else {
    for (int b = 0; b < 8; ++b) p[b] = static_cast<char>((d >> (8 * b)) & 0xffU);
  }
}

// How each series of a blob is stored, from the validating pass, for the filling pass.
struct SeriesLayout {
  uint8_t mode = kModeRaw;
  uint8_t same_as = 0;   // kModeSame: the series it repeats
  uint64_t payload = 0;  // kModeXor: payload bytes (the sum of the control nibbles)
};

// One kModeXor or kModeRaw series body (after its mode byte). kFill = false validates, records
// the payload size in *layout and skips; kFill = true skips, or with `out` writes n values.
template <bool kFill>
absl::Status ParseSeries(Reader& in, uint8_t mode, uint64_t n, int s,
                         const unsigned char* hard_end, SeriesLayout* layout, double* out) {
  uint64_t m = 0;
  if (!in.Varint(&m) || m > n) {
    return Corrupt(absl::StrCat(kSeriesNames[s], ": bad prefix length"));
  }
  const uint64_t tail_doubles = m < n ? 1 : 0;
  if (mode == kModeRaw) {
    if (m + tail_doubles > in.remaining() / sizeof(double)) {
      return Corrupt(absl::StrCat(kSeriesNames[s], ": truncated"));
    }
    if (kFill && out != nullptr) {
      in.Doubles(out, m);
    } else {
      in.Skip(m * sizeof(double));
    }
  } else {  // kModeXor
    const uint64_t control = (m + 1) / 2;
    if (control > in.remaining()) return Corrupt(absl::StrCat(kSeriesNames[s], ": truncated"));
    const unsigned char* ctl = in.pos();
    uint64_t payload = layout->payload;
    if (!kFill) {  // the nibbles: each at most 8, the unused last one 0, their sum the payload
      payload = 0;
      unsigned bad = 0;
      for (uint64_t i = 0; i < control; ++i) {
        payload += kControlBytes[ctl[i]];
        bad |= kControlBytes[ctl[i]];
      }
      if ((bad & kBadControl) != 0 || (m % 2 == 1 && (ctl[control - 1] >> 4) != 0)) {
        return Corrupt(absl::StrCat(kSeriesNames[s], ": bad control byte"));
      }
      layout->payload = payload;
    }
    if (payload > in.remaining() - control ||
        tail_doubles * sizeof(double) > in.remaining() - control - payload) {
      return Corrupt(absl::StrCat(kSeriesNames[s], ": truncated"));
    }
    if (kFill && out != nullptr) {
      const unsigned char* data = ctl + control;
      uint64_t bits = 0;
      uint64_t i = 0;
      if constexpr (kLittleHost) {  // a pair takes at most 16 bytes: two unmasked loads
        for (; i + 2 <= m && hard_end - data >= 16; i += 2) {
          const unsigned c0 = ctl[i / 2] & 0x0fU, c1 = ctl[i / 2] >> 4;
          bits ^= GetU64(data) & kLowBytes[c0];
          data += c0;
          out[i] = std::bit_cast<double>(bits);
          bits ^= GetU64(data) & kLowBytes[c1];
          data += c1;
          out[i + 1] = std::bit_cast<double>(bits);
        }
      }
      for (; i < m; ++i) {
        const unsigned count = (ctl[i / 2] >> (4 * (i & 1))) & 0x0fU;
        bits ^= LoadLowBytes(data, count, hard_end);
        data += count;
        out[i] = std::bit_cast<double>(bits);
      }
    }
    in.Skip(control + payload);
  }
  if (m < n) {
    double tail = 0.0;
    in.Doubles(&tail, 1);
    if (kFill && out != nullptr) std::fill(out + m, out + n, tail);
  }
  return absl::OkStatus();
}

// The body after the header: the series, then the counter columns. kFill = false only
// validates (no allocation, nothing written to *r) and fills *layout; kFill = true reads it.
// `shared`: the blob may hold kModeShared series; `comparator` is then the comparator blob,
// already checked by the caller (its key and checkpoint count match the header).
template <bool kFill>
absl::Status ParseBody(Reader in, uint8_t version, uint64_t n, uint32_t fields,
                       const unsigned char* hard_end, bool shared, std::string_view comparator,
                       std::array<SeriesLayout, kSeriesCount>* layout, TrialResult* r) {
  int decoded_shared = -1;  // kFill: a series already filled from the comparator
  // A series is decoded if it is selected or a selected kModeSame series repeats it.
  uint32_t decode = fields;
  if (kFill) {
    for (int s = 0; s < kSeriesCount; ++s) {
      if ((*layout)[s].mode == kModeSame && (fields & (1u << s)) != 0) {
        decode |= 1u << (*layout)[s].same_as;
      }
    }
  }
  for (int s = 0; s < kSeriesCount; ++s) {
    uint8_t mode = kModeRaw;
    if (version >= 2 && !in.Byte(&mode)) {
      return Corrupt(absl::StrCat(kSeriesNames[s], ": truncated"));
    }
    if (mode == kModeSame) {
      uint8_t j = 0;
      if (!in.Byte(&j) || j >= s || (*layout)[j].mode == kModeSame ||
          (*layout)[j].mode == kModeShared) {
        return Corrupt(absl::StrCat(kSeriesNames[s], ": bad reference to an earlier series"));
      }
      if (!kFill) {
        (*layout)[s] = {kModeSame, j, 0};
      } else if ((fields & (1u << s)) != 0) {
        r->*kSeries[s] = r->*kSeries[j];
      } else {
        (r->*kSeries[s]).clear();
      }
      continue;
    }
    if (mode == kModeShared) {
      if (!shared) {
        return Corrupt(
            absl::StrCat(kSeriesNames[s], ": a shared comparator, but the header announces none"));
      }
      if (!kFill) {
        (*layout)[s] = {kModeShared, 0, 0};
      } else if ((decode & (1u << s)) == 0) {
        (r->*kSeries[s]).clear();
      } else if (decoded_shared >= 0) {
        r->*kSeries[s] = r->*kSeries[decoded_shared];
      } else {
        AB_RETURN_IF_ERROR(DecodeComparatorSeries(comparator, &(r->*kSeries[s])));
        decoded_shared = s;
      }
      continue;
    }
    if (mode != kModeRaw && mode != kModeXor) {
      return Corrupt(absl::StrCat(kSeriesNames[s], ": unknown mode ", int{mode}));
    }
    SeriesLayout& l = (*layout)[s];
    if (!kFill) {
      l = {mode, 0, 0};
      AB_RETURN_IF_ERROR((ParseSeries<false>(in, mode, n, s, hard_end, &l, nullptr)));
    } else if ((decode & (1u << s)) != 0) {
      std::vector<double>& v = r->*kSeries[s];
      v.resize(n);
      AB_RETURN_IF_ERROR((ParseSeries<true>(in, mode, n, s, hard_end, &l, v.data())));
    } else {
      (r->*kSeries[s]).clear();
      AB_RETURN_IF_ERROR((ParseSeries<true>(in, mode, n, s, hard_end, &l, nullptr)));
    }
  }
  if (kFill) {  // series decoded only because a selected one repeats them
    for (int s = 0; s < kSeriesCount; ++s) {
      if ((fields & (1u << s)) == 0) (r->*kSeries[s]).clear();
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

namespace {

// Writes one series of n values (its mode byte, kModeXor or kModeRaw, and its body) at w and
// returns the end. REQUIRES room for SeriesBound(n) bytes at w.
char* PutSeries(const std::vector<double>& v, size_t n, char* w) {
  auto put64 = [&w](uint64_t x) {
    for (int i = 0; i < 8; ++i) *w++ = static_cast<char>((x >> (8 * i)) & 0xffU);
  };
  auto put_varint = [&w](uint64_t x) {
    while (x >= 0x80) {
      *w++ = static_cast<char>((x & 0x7f) | 0x80);
      x >>= 7;
    }
    *w++ = static_cast<char>(x);
  };
  // Longest bit-identical tail (compare bit patterns: NaN != NaN and -0.0 == 0.0 as doubles).
  size_t m = n;
  if (n > 0) {
    const uint64_t last = std::bit_cast<uint64_t>(v[n - 1]);
    size_t k = n - 1;
    while (k > 0 && std::bit_cast<uint64_t>(v[k - 1]) == last) --k;
    if (n - k >= kMinTail) m = k;
  }
  // The XOR form, written at once; the raw form replaces it when that is not larger.
  *w++ = static_cast<char>(kModeXor);
  put_varint(m);
  char* const series_start = w;
  char* ctl = w;
  char* data = w + (m + 1) / 2;
  uint64_t prev = 0;
  size_t i = 0;
  for (; i + 2 <= m; i += 2) {
    const uint64_t b0 = std::bit_cast<uint64_t>(v[i]);
    const uint64_t b1 = std::bit_cast<uint64_t>(v[i + 1]);
    const uint64_t d0 = b0 ^ prev, d1 = b1 ^ b0;
    prev = b1;
    const unsigned c0 = SignificantBytes(d0), c1 = SignificantBytes(d1);
    *ctl++ = static_cast<char>(c0 | (c1 << 4));
    StoreU64(data, d0);  // 8 bytes written, c0 kept (the slack covers the last ones)
    data += c0;
    StoreU64(data, d1);
    data += c1;
  }
  if (i < m) {
    const uint64_t d = std::bit_cast<uint64_t>(v[i]) ^ prev;
    const unsigned c = SignificantBytes(d);
    *ctl++ = static_cast<char>(c);
    StoreU64(data, d);
    data += c;
  }
  w = data;
  if (static_cast<size_t>(data - series_start) >= m * sizeof(double)) {
    series_start[-1 - static_cast<std::ptrdiff_t>(VarintSize(m))] = static_cast<char>(kModeRaw);
    w = series_start;
    if (m > 0) {
      if constexpr (kLittleHost) {
        std::memcpy(w, v.data(), m * sizeof(double));
        w += m * sizeof(double);
      } else {
        for (size_t k = 0; k < m; ++k) put64(std::bit_cast<uint64_t>(v[k]));
      }
    }
  }
  if (m < n) put64(std::bit_cast<uint64_t>(v[n - 1]));
  return w;
}

// The most bytes PutSeries writes for n values: mode, a varint, control bytes, n doubles, a
// tail.
size_t SeriesBound(size_t n) { return 1 + kMaxVarintBytes + (n + 1) / 2 + (n + 1) * 8; }

void PatchU64(std::string* out, size_t at, uint64_t v) {
  for (int i = 0; i < 8; ++i) (*out)[at + i] = static_cast<char>((v >> (8 * i)) & 0xffU);
}

// Header and checksum of a comparator blob (the structure of its series is not looked at):
// the checkpoint count it declares.
absl::StatusOr<uint64_t> CheckComparatorEnvelope(std::string_view blob) {
  const auto* p = reinterpret_cast<const unsigned char*>(blob.data());
  const size_t size = blob.size();
  if (size < kComparatorHeaderSize + kTrailerSize) {
    return Corrupt(absl::StrCat("comparator: ", size, " bytes, shorter than the header"));
  }
  if (GetU32(p) != kComparatorMagic) return Corrupt("comparator: bad magic");
  if (p[4] != kComparatorVersion) {
    return Corrupt(absl::StrCat("comparator: format version ", int{p[4]}, ", this binary reads ",
                                int{kComparatorVersion}));
  }
  if (GetU64(p + 16) != size) {
    return Corrupt(
        absl::StrCat("comparator: header says ", GetU64(p + 16), " bytes, blob has ", size));
  }
  if (GetU64(p + size - kTrailerSize) != TrialBlobChecksum(blob.substr(0, size - kTrailerSize))) {
    return Corrupt("comparator: checksum mismatch");
  }
  if (p[5] != 0 || p[6] != 0 || p[7] != 0 || GetU32(p + 12) != 0) {
    return Corrupt("comparator: reserved header field is not 0");
  }
  const uint64_t n = GetU32(p + 8);
  if (n > static_cast<uint64_t>(kMaxTrialCheckpoints)) {
    return Corrupt(
        absl::StrCat("comparator: ", n, " checkpoints, more than ", kMaxTrialCheckpoints));
  }
  return n;
}

}  // namespace

std::string EncodeComparatorSeries(const std::vector<double>& v) {
  std::string out;
  EncodeComparatorSeriesInto(v, &out);
  return out;
}

void EncodeComparatorSeriesInto(const std::vector<double>& v, std::string* blob) {
  const size_t n = v.size();
  std::string& out = *blob;
  out.assign(kComparatorHeaderSize + SeriesBound(n) + 8, '\0');  // 8: StoreU64's slack
  for (int i = 0; i < 4; ++i) out[i] = static_cast<char>((kComparatorMagic >> (8 * i)) & 0xffU);
  out[4] = static_cast<char>(kComparatorVersion);
  for (int i = 0; i < 4; ++i) out[8 + i] = static_cast<char>((n >> (8 * i)) & 0xffU);
  char* const end = PutSeries(v, n, out.data() + kComparatorHeaderSize);
  out.resize(static_cast<size_t>(end - out.data()));
  PatchU64(&out, 16, out.size() + kTrailerSize);
  PutU64(&out, TrialBlobChecksum(out));
}

uint64_t ComparatorKey(std::string_view comparator_blob) {
  if (comparator_blob.size() < kTrailerSize) return 0;
  return GetU64(reinterpret_cast<const unsigned char*>(comparator_blob.data()) +
                comparator_blob.size() - kTrailerSize);
}

absl::Status DecodeComparatorSeries(std::string_view blob, std::vector<double>* out) {
  AB_ASSIGN_OR_RETURN(const uint64_t n, CheckComparatorEnvelope(blob));
  const auto* p = reinterpret_cast<const unsigned char*>(blob.data());
  Reader in(p + kComparatorHeaderSize, blob.size() - kComparatorHeaderSize - kTrailerSize);
  const unsigned char* hard_end = p + blob.size();
  uint8_t mode = 0;
  if (!in.Byte(&mode) || (mode != kModeRaw && mode != kModeXor)) {
    return Corrupt("comparator: bad series mode");
  }
  SeriesLayout layout{mode, 0, 0};
  Reader check = in;
  AB_RETURN_IF_ERROR((ParseSeries<false>(check, mode, n, 1, hard_end, &layout, nullptr)));
  if (check.remaining() != 0) {
    return Corrupt(absl::StrCat("comparator: ", check.remaining(), " unexpected bytes"));
  }
  if (out == nullptr) return absl::OkStatus();
  out->resize(n);
  return ParseSeries<true>(in, mode, n, 1, hard_end, &layout, out->data());
}

absl::StatusOr<std::string> EncodeTrialSeries(const TrialResult& r, std::string* comparator) {
  std::string out;
  AB_RETURN_IF_ERROR(EncodeTrialSeriesInto(r, &out, comparator));
  return out;
}

absl::Status EncodeTrialSeriesInto(const TrialResult& r, std::string* blob,
                                   std::string* comparator) {
  const size_t n = r.cum_cost.size();
  if (static_cast<uint64_t>(n) > static_cast<uint64_t>(kMaxTrialCheckpoints)) {
    return FieldError(absl::StatusCode::kInvalidArgument, "cum_cost",
                      absl::StrCat(n, " checkpoints, more than ", kMaxTrialCheckpoints));
  }
  for (int s = 0; s < kSeriesCount; ++s) {
    const size_t len = (r.*kSeries[s]).size();
    if (len != n) {
      return FieldError(absl::StatusCode::kInvalidArgument, kSeriesNames[s],
                        absl::StrCat(len, " checkpoints, cum_cost has ", n));
    }
  }
  if (r.counters.size() != n) {
    return FieldError(absl::StatusCode::kInvalidArgument, "counters",
                      absl::StrCat(r.counters.size(), " checkpoints, cum_cost has ", n));
  }
  const int outcome = static_cast<int>(r.outcome);
  if (outcome < 0 || outcome > static_cast<int>(Outcome::kAlgorithmFailed)) {
    return FieldError(absl::StatusCode::kInvalidArgument, "outcome",
                      absl::StrCat("unknown value ", outcome));
  }
  // The comparator goes apart only when it has values (an empty series costs nothing here).
  const bool shared = comparator != nullptr && n > 0;
  if (comparator != nullptr) comparator->clear();
  if (shared) EncodeComparatorSeriesInto(r.cum_comparator_cost, comparator);

  // Worst case of the header and series plus 8 bytes of slack for StoreU64's whole-word
  // writes; cut to size before the counters.
  const size_t series_bound = kHeaderSizeV3 + kSeriesCount * SeriesBound(n) + 8;
  std::string& out = *blob;
  out.assign(series_bound, '\0');
  char* const base = out.data();
  char* w = base;
  auto put32 = [&w](uint32_t v) {
    for (int i = 0; i < 4; ++i) *w++ = static_cast<char>((v >> (8 * i)) & 0xffU);
  };
  auto put64 = [&w](uint64_t v) {
    for (int i = 0; i < 8; ++i) *w++ = static_cast<char>((v >> (8 * i)) & 0xffU);
  };
  put32(kMagic);
  *w++ = static_cast<char>(kTrialCodecVersion);
  *w++ = static_cast<char>(outcome);
  *w++ = static_cast<char>(kSeriesCount);
  *w++ = static_cast<char>(kCounterColumns);
  put32(static_cast<uint32_t>(n));
  put32(shared ? kFlagSharedComparator : 0);
  put64(0);  // total length, patched below
  put64(static_cast<uint64_t>(r.failure_step));
  put64(r.digest);
  put64(shared ? ComparatorKey(*comparator) : 0);

  const size_t bytes = n * sizeof(double);
  std::array<bool, kSeriesCount> copy{};  // series stored as kModeSame or kModeShared
  for (int s = 0; s < kSeriesCount; ++s) {
    const std::vector<double>& v = r.*kSeries[s];
    // Bit-identical to the comparator stored apart (memcmp compares bit patterns).
    if (shared && (s == 1 || std::memcmp(v.data(), r.cum_comparator_cost.data(), bytes) == 0)) {
      copy[s] = true;
      *w++ = static_cast<char>(kModeShared);
      continue;
    }
    // Bit-identical to an earlier stored series.
    int same = -1;
    for (int j = 0; j < s && same < 0 && n > 0; ++j) {
      if (!copy[j] && std::memcmp(v.data(), (r.*kSeries[j]).data(), bytes) == 0) same = j;
    }
    if (same >= 0) {
      copy[s] = true;
      *w++ = static_cast<char>(kModeSame);
      *w++ = static_cast<char>(same);
      continue;
    }
    w = PutSeries(v, n, w);
  }
  out.resize(static_cast<size_t>(w - base));

  // Each counter column as runs of equal deltas, all six in one pass over the checkpoints.
  struct Column {
    uint64_t prev = 0, delta = 0, length = 0, runs = 0;
    std::string bytes;  // the (length, zigzag delta) pairs
    void Flush() {
      if (length == 0) return;
      PutVarint(&bytes, length);
      PutVarint(&bytes, ZigZag(delta));
      ++runs;
    }
  };
  std::array<Column, kCounterColumns> columns;
  for (size_t k = 0; k < n; ++k) {
    for (int c = 0; c < kCounterColumns; ++c) {
      Column& col = columns[c];
      const uint64_t value = static_cast<uint64_t>(r.counters[k].*kCounterFields[c]);
      const uint64_t delta = value - col.prev;  // wrapping: exact for every pair of int64
      col.prev = value;
      if (col.length > 0 && delta == col.delta) {
        ++col.length;
      } else {
        col.Flush();
        col.delta = delta;
        col.length = 1;
      }
    }
  }
  for (Column& col : columns) {
    col.Flush();
    PutVarint(&out, col.runs);
    out.append(col.bytes);
  }

  PatchU64(&out, 16, out.size() + kTrailerSize);
  PutU64(&out, TrialBlobChecksum(out));
  return absl::OkStatus();
}

absl::StatusOr<int64_t> PeekTrialCheckpoints(std::string_view blob) {
  const auto* p = reinterpret_cast<const unsigned char*>(blob.data());
  if (blob.size() < kHeaderSize + kTrailerSize) {
    return Corrupt(absl::StrCat(blob.size(), " bytes, shorter than the header"));
  }
  if (GetU32(p) != kMagic) return Corrupt("bad magic");
  return static_cast<int64_t>(GetU32(p + 8));
}

absl::StatusOr<std::optional<uint64_t>> PeekTrialComparator(std::string_view blob) {
  const auto* p = reinterpret_cast<const unsigned char*>(blob.data());
  if (blob.size() < kHeaderSize + kTrailerSize) {
    return Corrupt(absl::StrCat(blob.size(), " bytes, shorter than the header"));
  }
  if (GetU32(p) != kMagic) return Corrupt("bad magic");
  if (p[4] < 3 || (GetU32(p + 12) & kFlagSharedComparator) == 0) return std::nullopt;
  if (blob.size() < kHeaderSizeV3 + kTrailerSize) {
    return Corrupt(absl::StrCat(blob.size(), " bytes, shorter than the header"));
  }
  return GetU64(p + 40);
}

absl::Status DecodeTrialSeries(std::string_view blob, TrialResult* r, uint32_t fields,
                               std::string_view comparator) {
  const auto* p = reinterpret_cast<const unsigned char*>(blob.data());
  const size_t size = blob.size();
  if (size < kHeaderSize + kTrailerSize) {
    return Corrupt(absl::StrCat(size, " bytes, shorter than the header"));
  }
  if (GetU32(p) != kMagic) return Corrupt("bad magic (not a trial blob)");
  const uint8_t version = p[4];
  if (version < kFirstReadableVersion || version > kTrialCodecVersion) {
    return Corrupt(absl::StrCat("format version ", int{version}, ", this binary reads versions ",
                                int{kFirstReadableVersion}, " to ", int{kTrialCodecVersion}));
  }
  const size_t header = version >= 3 ? kHeaderSizeV3 : kHeaderSize;
  if (size < header + kTrailerSize) {
    return Corrupt(absl::StrCat(size, " bytes, shorter than the header"));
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
                                " counter columns, the format has ", kSeriesCount, " and ",
                                kCounterColumns));
  }
  const uint64_t n = GetU32(p + 8);
  if (n > static_cast<uint64_t>(kMaxTrialCheckpoints)) {
    return Corrupt(absl::StrCat(n, " checkpoints, more than ", kMaxTrialCheckpoints));
  }
  const uint32_t flags = GetU32(p + 12);
  const uint32_t known_flags = version >= 3 ? kFlagSharedComparator : 0;
  if ((flags & ~known_flags) != 0) return Corrupt("reserved header field is not 0");
  const bool shared = (flags & kFlagSharedComparator) != 0;
  if (version >= 3 && !shared && GetU64(p + 40) != 0) {
    return Corrupt("comparator key without a shared comparator");
  }
  if (shared) {  // the comparator stored apart: present, the one the header names, sound
    const uint64_t key = GetU64(p + 40);
    if (comparator.empty()) {
      return Corrupt(absl::StrFormat("the trial's comparator %016x is missing", key));
    }
    absl::StatusOr<uint64_t> cn = CheckComparatorEnvelope(comparator);
    if (!cn.ok()) return cn.status();
    if (ComparatorKey(comparator) != key) {
      return Corrupt(absl::StrFormat("the comparator given is %016x, the blob's is %016x",
                                     ComparatorKey(comparator), key));
    }
    if (*cn != n) {
      return Corrupt(absl::StrCat("the comparator has ", *cn, " checkpoints, the blob ", n));
    }
  }
  r->outcome = static_cast<Outcome>(p[5]);
  r->failure_step = static_cast<int64_t>(GetU64(p + 24));
  r->digest = GetU64(p + 32);

  // Two passes over the body: the first checks the whole structure without allocating (so a
  // damaged checkpoint count cannot make us size gigabytes of series for a blob that would be
  // rejected anyway), the second fills *r.
  const unsigned char* body = p + header;
  const size_t body_size = size - header - kTrailerSize;
  const unsigned char* hard_end = p + size;  // the trailer may be over-read, never past it
  std::array<SeriesLayout, kSeriesCount> layout;
  AB_RETURN_IF_ERROR((ParseBody<false>(Reader(body, body_size), version, n, fields, hard_end,
                                       shared, comparator, &layout, r)));
  return ParseBody<true>(Reader(body, body_size), version, n, fields, hard_end, shared, comparator,
                         &layout, r);
}

}  // namespace alicebench
