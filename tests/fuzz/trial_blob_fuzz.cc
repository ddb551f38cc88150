// libFuzzer target: the trial blob codec (server/trial_codec.h), which decodes bytes read back
// from the database file. Any crash, sanitizer report or over-allocation is a bug.
//
// The first byte picks what the rest is:
//  - even: a blob. It is decoded as it is, and also re-sealed (total length patched, a valid
//    checksum appended), so the structure checks behind the checksum are reached. A blob that
//    decodes must describe equal-length series, and encoding what it decoded must decode to
//    the same bits.
//  - odd: the bit patterns of a trial's series (5 series of n doubles each, n from the next
//    byte; later bytes repeat the earlier ones, so copies and runs occur). Encoding then
//    decoding must give back every bit, for the whole blob and for each single-series mask.
//
// Built like spec_fuzz (tests/CMakeLists.txt): a libFuzzer binary with -DALICEBENCH_FUZZ=ON
// (test `trial_blob_fuzz_run`), and in every build `trial_blob_fuzz_corpus` over
// tests/fuzz/trial_blob_corpus.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "server/trial_codec.h"

namespace {

using alicebench::Counters;
using alicebench::TrialResult;

std::vector<double> TrialResult::*const kSeries[] = {
    &TrialResult::cum_cost, &TrialResult::cum_comparator_cost, &TrialResult::x_norm2,
    &TrialResult::x_norminf, &TrialResult::u_norm2};

// Not a gtest binary: a broken property aborts, which libFuzzer reports with the input.
void Require(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "trial_blob_fuzz: %s\n", what);
    std::abort();
  }
}

bool SameBits(const std::vector<double>& a, const std::vector<double>& b) {
  return a.size() == b.size() &&
         (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(double)) == 0);
}

bool SameResult(const TrialResult& a, const TrialResult& b) {
  for (auto s : kSeries) {
    if (!SameBits(a.*s, b.*s)) return false;
  }
  return a.counters == b.counters && a.outcome == b.outcome &&
         a.failure_step == b.failure_step && a.digest == b.digest;
}

void CheckDecoded(const std::string& blob) {
  TrialResult r;
  if (!alicebench::DecodeTrialSeries(blob, &r).ok()) return;
  const size_t n = r.cum_cost.size();
  for (auto s : kSeries) Require((r.*s).size() == n, "decoded series of unequal length");
  Require(r.counters.size() == n, "decoded counters of another length");
  absl::StatusOr<std::string> again = alicebench::EncodeTrialSeries(r);
  Require(again.ok(), "a decoded trial does not encode");
  TrialResult back;
  Require(alicebench::DecodeTrialSeries(*again, &back).ok(), "a re-encoded trial does not decode");
  Require(SameResult(r, back), "re-encoding a decoded trial changed it");
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < 2) return 0;
  const std::string rest(reinterpret_cast<const char*>(data + 1), size - 1);
  if ((data[0] & 1) == 0) {
    CheckDecoded(rest);
    if (rest.size() >= 40) {  // re-sealed: past the header's length and the checksum
      std::string body = rest;
      const uint64_t total = body.size() + 8;
      for (int i = 0; i < 8; ++i) body[16 + i] = static_cast<char>((total >> (8 * i)) & 0xff);
      const uint64_t sum = alicebench::TrialBlobChecksum(body);
      for (int i = 0; i < 8; ++i) body.push_back(static_cast<char>((sum >> (8 * i)) & 0xff));
      CheckDecoded(body);
    }
    return 0;
  }
  // A trial from the bytes: n checkpoints (at most 255), every double's 8 bytes taken in turn
  // from the input, cycling.
  const size_t n = static_cast<uint8_t>(rest[0]);
  const std::string bits = rest.substr(1);
  if (bits.empty()) return 0;
  size_t at = 0;
  auto next_u64 = [&] {
    uint64_t v = 0;
    for (int i = 0; i < 8; ++i) {
      v |= uint64_t{static_cast<uint8_t>(bits[at++ % bits.size()])} << (8 * i);
    }
    return v;
  };
  TrialResult r;
  for (auto s : kSeries) {
    for (size_t k = 0; k < n; ++k) {
      uint64_t b = next_u64();
      (r.*s).push_back(0.0);
      std::memcpy(&(r.*s).back(), &b, sizeof(b));
    }
  }
  for (size_t k = 0; k < n; ++k) {
    Counters c;
    c.solver_calls = static_cast<int64_t>(next_u64());
    c.epochs = static_cast<int64_t>(k);
    r.counters.push_back(c);
  }
  r.digest = next_u64();
  absl::StatusOr<std::string> blob = alicebench::EncodeTrialSeries(r);
  Require(blob.ok(), "a well-formed trial does not encode");
  TrialResult back;
  Require(alicebench::DecodeTrialSeries(*blob, &back).ok(), "an encoded trial does not decode");
  Require(SameResult(r, back), "the round trip changed a bit");
  for (uint32_t field = 0; field < 5; ++field) {
    TrialResult one;
    Require(alicebench::DecodeTrialSeries(*blob, &one, 1u << field).ok(), "a masked decode failed");
    for (uint32_t s = 0; s < 5; ++s) {
      Require(s == field ? SameBits(one.*kSeries[s], r.*kSeries[s]) : (one.*kSeries[s]).empty(),
              "a masked decode filled the wrong series");
    }
  }
  return 0;
}
