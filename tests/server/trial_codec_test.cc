#include "server/trial_codec.h"

#include <bit>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "gtest/gtest.h"
#include "tests/server/trial_testing.h"

namespace alicebench {
namespace {

using testing::BitDiff;
using testing::MakeDivergedTrial;
using testing::MakeTrial;
using testing::SpecialDoubles;

// Decodes into a result that already has the row key, as the store does.
TrialResult RoundTrip(const TrialResult& r) {
  absl::StatusOr<std::string> blob = EncodeTrialSeries(r);
  EXPECT_TRUE(blob.ok()) << blob.status();
  TrialResult back;
  back.algorithm = r.algorithm;
  back.trial = r.trial;
  if (blob.ok()) {
    absl::Status s = DecodeTrialSeries(*blob, &back);
    EXPECT_TRUE(s.ok()) << s;
  }
  return back;
}

TEST(TrialCodecTest, RoundTripsTypicalTrialsOfEveryLength) {
  for (int n : {0, 1, 2, 3, 17, 1000}) {
    const TrialResult r = MakeTrial(1, 42, n);
    EXPECT_EQ(BitDiff(r, RoundTrip(r)), "") << "n = " << n;
  }
}

TEST(TrialCodecTest, AlgorithmAndTrialAreNotPartOfTheBlob) {
  TrialResult a = MakeTrial(0, 7, 10);
  TrialResult b = a;
  b.algorithm = 3;
  b.trial = 99;
  EXPECT_EQ(*EncodeTrialSeries(a), *EncodeTrialSeries(b));
  TrialResult out;
  out.algorithm = 5;
  out.trial = 6;
  ASSERT_TRUE(DecodeTrialSeries(*EncodeTrialSeries(a), &out).ok());
  EXPECT_EQ(out.algorithm, 5);
  EXPECT_EQ(out.trial, 6);
}

TEST(TrialCodecTest, SpecialDoublesSurviveBitForBit) {
  const std::vector<double> special = SpecialDoubles();
  TrialResult r = MakeTrial(0, 1, static_cast<int>(special.size()) * 3);
  // Every special value in every series, at shifted positions, plus constant special tails
  // (the tail encoding must compare bit patterns: NaN != NaN, -0.0 == 0.0 as doubles).
  std::vector<double>* series[] = {&r.cum_cost, &r.cum_comparator_cost, &r.x_norm2,
                                   &r.x_norminf, &r.u_norm2};
  for (int s = 0; s < 5; ++s) {
    for (size_t i = 0; i < special.size(); ++i) (*series[s])[(i + s) % special.size()] = special[i];
    const double tail = special[(4 + s) % special.size()];  // NaNs and -0.0 among them
    for (size_t i = special.size() * 2; i < series[s]->size(); ++i) (*series[s])[i] = tail;
  }
  // A tail that differs from its predecessor only in the NaN payload.
  r.u_norm2[r.u_norm2.size() - 2] = testing::FromBits(0x7ff8000000000001ULL);
  r.u_norm2.back() = testing::FromBits(0x7ff8000000000002ULL);
  // -0.0 followed by +0.0: equal as doubles, different bits.
  r.x_norm2[r.x_norm2.size() - 2] = -0.0;
  r.x_norm2.back() = 0.0;
  r.digest = ComputeDigest(r);
  EXPECT_EQ(BitDiff(r, RoundTrip(r)), "");
}

TEST(TrialCodecTest, CountersOfAnyValueRoundTrip) {
  TrialResult r = MakeTrial(0, 1, 8);
  const int64_t lo = std::numeric_limits<int64_t>::min();
  const int64_t hi = std::numeric_limits<int64_t>::max();
  const int64_t values[] = {lo, hi, 0, -1, hi, lo, 5, 5};
  for (int k = 0; k < 8; ++k) {
    r.counters[k].solver_calls = values[k];       // wrapping deltas at both ends
    r.counters[k].fallbacks = values[7 - k];
    r.counters[k].epochs = -k;                    // decreasing
    r.counters[k].max_iter_steps = k * k;         // no two equal deltas
  }
  r.digest = ComputeDigest(r);
  EXPECT_EQ(BitDiff(r, RoundTrip(r)), "");
}

TEST(TrialCodecTest, FailedTrialKeepsItsOutcomeAndInfTail) {
  const TrialResult r = MakeDivergedTrial(2, 3, 1000, 100);
  const TrialResult back = RoundTrip(r);
  EXPECT_EQ(BitDiff(r, back), "");
  EXPECT_EQ(back.outcome, Outcome::kDiverged);
  EXPECT_EQ(back.failure_step, 101);
  // The +inf tail is stored once per series: far smaller than the 100-checkpoint prefix raw.
  const std::string blob = *EncodeTrialSeries(r);
  EXPECT_LT(blob.size(), 100 * 5 * sizeof(double) + 200) << blob.size();
}

TEST(TrialCodecTest, CountersCostAlmostNothingAndSizeIsReported) {
  constexpr int kCheckpoints = 1000;
  const TrialResult r = MakeTrial(0, 0, kCheckpoints);
  TrialResult constant = r;  // the same series, every counter 0: one run per column
  for (Counters& c : constant.counters) c = Counters{};
  const std::string blob = *EncodeTrialSeries(r);
  const std::string base = *EncodeTrialSeries(constant);
  std::printf("[ bytes    ] %zu bytes for %d checkpoints: %.2f bytes per trial-checkpoint "
              "(raw doubles alone: 40)\n",
              blob.size(), kCheckpoints, static_cast<double>(blob.size()) / kCheckpoints);
  // Runs of equal deltas: constant columns and unit-step columns are one run each, so the six
  // counters must not add a byte per checkpoint.
  EXPECT_LT(blob.size() - base.size(), static_cast<size_t>(kCheckpoints));
}

// Series whose forms are known: random bit patterns (nothing to gain: raw), mostly zeros with a
// few values (Alice's ||u|| in the deadband: XOR), and a copy of an earlier series (optimal's
// comparator is its own cost: one reference).
TrialResult MakeMixedTrial(int checkpoints, uint64_t seed) {
  TrialResult r = MakeTrial(1, 2, checkpoints, seed);
  std::mt19937_64 rng(seed);
  for (double& v : r.x_norminf) v = testing::FromBits(rng());  // NaNs and infinities among them
  for (int k = 0; k < checkpoints; ++k) r.u_norm2[k] = k % 17 == 3 ? 0.25 * (rng() % 9) : 0.0;
  r.cum_comparator_cost = r.cum_cost;
  r.digest = ComputeDigest(r);
  return r;
}

TEST(TrialCodecTest, EachSeriesTakesItsSmallestExactForm) {
  constexpr int kCheckpoints = 1000;
  constexpr size_t kRawSeries = kCheckpoints * sizeof(double);
  const TrialResult mixed = MakeMixedTrial(kCheckpoints, 11);
  EXPECT_EQ(BitDiff(mixed, RoundTrip(mixed)), "");
  // Size of the blob when series `s` of `mixed` is replaced by `v` (the others unchanged).
  auto size_with = [&](int s, const std::vector<double>& v) {
    TrialResult r = mixed;
    std::vector<double>* series[] = {&r.cum_cost, &r.cum_comparator_cost, &r.x_norm2,
                                     &r.x_norminf, &r.u_norm2};
    *series[s] = v;
    r.digest = ComputeDigest(r);
    const TrialResult back = RoundTrip(r);
    EXPECT_EQ(BitDiff(r, back), "") << "series " << s;
    return EncodeTrialSeries(r)->size();
  };
  std::mt19937_64 rng(5);
  std::vector<double> noise(kCheckpoints);
  for (double& v : noise) v = testing::FromBits(rng());
  const size_t all_noise = size_with(1, noise);  // comparator: noise instead of a copy
  // The copy costs two bytes (mode and index) where noise costs the raw series, a mode byte and
  // the prefix length (a 2-byte varint for 1000).
  const size_t copy = EncodeTrialSeries(mixed)->size();
  EXPECT_EQ(all_noise - copy, kRawSeries + 1 + 2 - 2);
  // x_norminf is noise already: other noise in its place is raw too, so the size is the same.
  std::vector<double> other_noise(kCheckpoints);
  for (double& v : other_noise) v = testing::FromBits(rng());
  EXPECT_EQ(size_with(3, other_noise), copy);
  // The zero-heavy series: half a byte per repeated value, and the 59 values that differ from
  // zero and back cost 8 bytes each way: under a quarter of raw (1444 bytes against 8000).
  const size_t zeros_as_noise = size_with(4, other_noise);
  EXPECT_GT(zeros_as_noise - copy, kRawSeries - kRawSeries / 4);
  // Smooth cumulative costs share sign, exponent and leading mantissa bytes with their
  // predecessor: the XOR form must save at least one byte per value.
  const TrialResult typical = MakeTrial(0, 9, kCheckpoints);
  TrialResult cost_as_noise = typical;
  cost_as_noise.cum_cost = noise;
  EXPECT_GT(EncodeTrialSeries(cost_as_noise)->size() - EncodeTrialSeries(typical)->size(),
            static_cast<size_t>(kCheckpoints));
}

TEST(TrialCodecTest, ACopiedSeriesDecodesAloneAndItsSourceIsNotLeftBehind) {
  const TrialResult r = MakeMixedTrial(50, 3);  // cum_comparator_cost repeats cum_cost
  const std::string blob = *EncodeTrialSeries(r);
  TrialResult out = MakeTrial(0, 0, 7);  // stale content
  ASSERT_TRUE(DecodeTrialSeries(blob, &out, kFieldCumComparatorCost).ok());
  ASSERT_EQ(out.cum_comparator_cost.size(), r.cum_cost.size());
  EXPECT_EQ(std::memcmp(out.cum_comparator_cost.data(), r.cum_comparator_cost.data(),
                        r.cum_cost.size() * sizeof(double)),
            0);
  EXPECT_TRUE(out.cum_cost.empty());  // decoded for the copy, then dropped: not selected
  EXPECT_TRUE(out.x_norminf.empty());
  ASSERT_TRUE(DecodeTrialSeries(blob, &out, kFieldCumCost).ok());
  EXPECT_EQ(out.cum_cost, r.cum_cost);
  EXPECT_TRUE(out.cum_comparator_cost.empty());
}

// Blobs the store wrote in format version 1 (tests/data/trial_blobs_v1.txt, from the build
// before version 2) still decode, bit for bit: the decoded series give back the digest the
// blob's header carries, and re-encoding them (version 3) decodes to the same bits.
TEST(TrialCodecTest, Version1BlobsFromEarlierDatabasesStillDecode) {
  std::ifstream in(std::string(ALICEBENCH_SOURCE_DIR) + "/tests/data/trial_blobs_v1.txt");
  ASSERT_TRUE(in) << "tests/data/trial_blobs_v1.txt";
  int blobs = 0;
  for (std::string line; std::getline(in, line);) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream fields(line);
    int algorithm = -1;
    int64_t trial = -1;
    std::string hex;
    ASSERT_TRUE(fields >> algorithm >> trial >> hex) << line;
    const std::string blob = absl::HexStringToBytes(hex);
    ASSERT_EQ(blob[4], 1) << "not a version 1 blob: " << line.substr(0, 20);
    TrialResult r;
    r.algorithm = algorithm;
    r.trial = trial;
    absl::Status s = DecodeTrialSeries(blob, &r);
    ASSERT_TRUE(s.ok()) << s;
    EXPECT_EQ(r.cum_cost.size(), 12u);
    EXPECT_EQ(ComputeDigest(r), r.digest) << "algorithm " << algorithm << " trial " << trial;
    const std::string v3 = *EncodeTrialSeries(r);
    EXPECT_EQ(v3[4], 3);
    EXPECT_EQ(BitDiff(r, RoundTrip(r)), "");
    // optimal (algorithm 1): its comparator is its own cost, stored once since version 2 (the
    // header of version 3 is 8 bytes longer).
    if (algorithm == 1) {
      EXPECT_LT(v3.size() + 12 * sizeof(double) - 16, blob.size());
    }
    ++blobs;
  }
  EXPECT_EQ(blobs, 2);
}

TEST(TrialCodecTest, DecodesOnlyTheSelectedFields) {
  const TrialResult r = MakeTrial(0, 3, 40);
  const std::string blob = *EncodeTrialSeries(r);
  TrialResult full = MakeTrial(1, 1, 7);  // stale content must not survive a partial decode
  ASSERT_TRUE(DecodeTrialSeries(blob, &full, kFieldCumCost | kFieldXNormInf).ok());
  EXPECT_EQ(full.cum_cost, r.cum_cost);
  EXPECT_EQ(full.x_norminf, r.x_norminf);
  EXPECT_TRUE(full.cum_comparator_cost.empty());
  EXPECT_TRUE(full.x_norm2.empty());
  EXPECT_TRUE(full.u_norm2.empty());
  EXPECT_TRUE(full.counters.empty());
  EXPECT_EQ(full.digest, r.digest);
  TrialResult counters_only;
  ASSERT_TRUE(DecodeTrialSeries(blob, &counters_only, kFieldCounters).ok());
  EXPECT_EQ(counters_only.counters, r.counters);
  EXPECT_TRUE(counters_only.cum_cost.empty());
  // A partial decode still checks the whole blob.
  std::string bad = blob;
  bad[bad.size() / 2] ^= 0x40;
  EXPECT_EQ(DecodeTrialSeries(bad, &counters_only, kFieldCumCost).code(),
            absl::StatusCode::kDataLoss);
}

TEST(TrialCodecTest, RejectsUnequalSeriesNamingTheField) {
  TrialResult r = MakeTrial(0, 0, 10);
  r.x_norminf.pop_back();
  absl::StatusOr<std::string> blob = EncodeTrialSeries(r);
  ASSERT_FALSE(blob.ok());
  EXPECT_EQ(blob.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(blob.status().message().find("x_norminf"), std::string::npos) << blob.status();

  r = MakeTrial(0, 0, 10);
  r.counters.push_back({});
  blob = EncodeTrialSeries(r);
  ASSERT_FALSE(blob.ok());
  EXPECT_NE(blob.status().message().find("counters"), std::string::npos) << blob.status();

  r = MakeTrial(0, 0, 10);
  r.outcome = static_cast<Outcome>(9);
  blob = EncodeTrialSeries(r);
  ASSERT_FALSE(blob.ok());
  EXPECT_NE(blob.status().message().find("outcome"), std::string::npos) << blob.status();
}

// `body` (a blob without its trailer) with a fixed total length and a valid checksum appended.
std::string Reseal(std::string body) {
  const uint64_t total = body.size() + 8;
  for (int i = 0; i < 8; ++i) body[16 + i] = static_cast<char>((total >> (8 * i)) & 0xff);
  const uint64_t sum = TrialBlobChecksum(body);
  for (int i = 0; i < 8; ++i) body.push_back(static_cast<char>((sum >> (8 * i)) & 0xff));
  return body;
}

// The blobs the corruption tests damage: every series form (raw, XOR, a copy), a constant tail.
std::vector<std::string> CorruptionSubjects() {
  return {*EncodeTrialSeries(MakeDivergedTrial(1, 5, 80, 70)),
          *EncodeTrialSeries(MakeMixedTrial(80, 4))};
}

TEST(TrialCodecTest, RejectsEveryTruncation) {
  TrialResult r = MakeDivergedTrial(0, 0, 60, 40);
  r.counters[10].fallbacks = 3;
  std::vector<std::string> blobs = CorruptionSubjects();
  blobs.push_back(*EncodeTrialSeries(r));
  for (const std::string& blob : blobs) {
    for (size_t len = 0; len < blob.size(); ++len) {
      TrialResult out;
      absl::Status s = DecodeTrialSeries(std::string_view(blob).substr(0, len), &out);
      ASSERT_EQ(s.code(), absl::StatusCode::kDataLoss) << "length " << len << ": " << s;
    }
    // And an extension.
    TrialResult out;
    EXPECT_EQ(DecodeTrialSeries(blob + '\0', &out).code(), absl::StatusCode::kDataLoss);
  }
}

TEST(TrialCodecTest, RejectsRandomCorruption) {
  for (const std::string& blob : CorruptionSubjects()) {
    std::mt19937_64 rng(20240601);
    constexpr int kTrials = 3000;
    for (int t = 0; t < kTrials; ++t) {
      std::string bad = blob;
      const int flips = 1 + static_cast<int>(rng() % 4);
      for (int f = 0; f < flips; ++f) {
        const size_t at = rng() % bad.size();
        bad[at] = static_cast<char>(bad[at] ^ static_cast<char>(1 + rng() % 255));
      }
      TrialResult out;
      ASSERT_EQ(DecodeTrialSeries(bad, &out).code(), absl::StatusCode::kDataLoss)
          << "case " << t;
    }
  }
}

// Corruption that also fixes up the length and checksum (what a buggy writer, not bit rot,
// would produce) must still be rejected or decoded without crashing or over-allocating.
TEST(TrialCodecTest, SurvivesCorruptionBehindAValidChecksum) {
  for (const std::string& blob : CorruptionSubjects()) {
    std::mt19937_64 rng(7);
    int rejected = 0;
    constexpr int kTrials = 3000;
    for (int t = 0; t < kTrials; ++t) {
      std::string bad = blob;
      if (t % 3 == 0) bad.resize(40 + rng() % (bad.size() - 40));  // truncated body
      const int flips = 1 + static_cast<int>(rng() % 3);
      for (int f = 0; f < flips; ++f) {
        // Skip the length field (16..23) so the header stays consistent; hit header and body.
        size_t at = 4 + rng() % (bad.size() - 4);
        if (at >= 16 && at < 24) at = 8 + rng() % 4;  // the checkpoint count instead
        bad[at] = static_cast<char>(rng());
      }
      // Re-seal: fix the total length and append a valid checksum over the damaged bytes.
      const std::string body =
          Reseal(bad.size() >= blob.size() ? bad.substr(0, bad.size() - 8) : bad);
      TrialResult out;
      absl::Status s = DecodeTrialSeries(body, &out);
      if (!s.ok()) {
        ASSERT_EQ(s.code(), absl::StatusCode::kDataLoss) << s;
        ++rejected;
      } else {
        // Accepted: then it must describe a self-consistent result.
        const size_t n = out.cum_cost.size();
        ASSERT_EQ(out.cum_comparator_cost.size(), n);
        ASSERT_EQ(out.x_norm2.size(), n);
        ASSERT_EQ(out.x_norminf.size(), n);
        ASSERT_EQ(out.u_norm2.size(), n);
        ASSERT_EQ(out.counters.size(), n);
        ASSERT_LE(n, static_cast<size_t>(kMaxTrialCheckpoints));
      }
    }
    // A flip inside a raw double is a different but well-formed value, so only part of the
    // cases can be rejected; the structural checks must have fired on some of them.
    std::printf("[ corrupt  ] %d of %d re-sealed corruptions rejected\n", rejected, kTrials);
    EXPECT_GT(rejected, 0);
  }
}

// A trial whose five series are all `values`: series 0 in the XOR form, 1-4 copies of it.
TrialResult AllSeriesEqual(const std::vector<double>& values) {
  TrialResult r;
  r.cum_cost = r.cum_comparator_cost = r.x_norm2 = r.x_norminf = r.u_norm2 = values;
  r.counters.assign(values.size(), Counters{});
  r.digest = ComputeDigest(r);
  return r;
}

// The structure behind a valid checksum, form by form: each damage is named, none is decoded.
TEST(TrialCodecTest, RejectsMalformedSeriesFormsBehindAValidChecksum) {
  // Layout from offset 48 (the header of version 3): mode 2, varint m = 4, control bytes 0x00 0x80
  // (three repeats, then 8 bytes), the 8 payload bytes of 0.5, then four copies (mode 1, index 0).
  const TrialResult four = AllSeriesEqual({0.0, 0.0, 0.0, 0.5});
  EXPECT_EQ(BitDiff(four, RoundTrip(four)), "");
  const std::string even = *EncodeTrialSeries(four);
  ASSERT_EQ(even.substr(48, 4), std::string("\x02\x04\x00\x80", 4));
  ASSERT_EQ(even.substr(60, 8), std::string("\x01\x00\x01\x00\x01\x00\x01\x00", 8));
  const std::string body = even.substr(0, even.size() - 8);
  auto expect_loss = [](const std::string& blob, const std::string& what) {
    TrialResult out;
    absl::Status s = DecodeTrialSeries(blob, &out);
    EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss) << what << ": " << s;
    EXPECT_NE(s.message().find(what), std::string::npos) << s;
  };
  std::string bad = body;
  bad[51] = static_cast<char>(0x90);  // a nibble of 9 bytes
  expect_loss(Reseal(bad), "cum_cost: bad control byte");
  bad = body;
  bad[50] = 0x01;  // the nibbles claim a byte more than the payload holds
  TrialResult out;
  EXPECT_EQ(DecodeTrialSeries(Reseal(bad), &out).code(), absl::StatusCode::kDataLoss);
  bad = body;
  bad[48] = 4;
  expect_loss(Reseal(bad), "cum_cost: unknown mode 4");
  bad = body;
  bad[60] = 3;  // series 1 stored apart, but the header names no comparator
  bad.erase(61, 1);
  expect_loss(Reseal(bad), "cum_comparator_cost: a shared comparator, but the header");
  bad = body;
  bad[61] = 1;  // series 1 repeats itself
  expect_loss(Reseal(bad), "cum_comparator_cost: bad reference");
  bad = body;
  bad[63] = 1;  // series 2 repeats series 1, itself a copy
  expect_loss(Reseal(bad), "x_norm2: bad reference");
  bad = body;
  bad[60] = 2;  // series 1 claims the XOR form where a copy was written
  EXPECT_EQ(DecodeTrialSeries(Reseal(bad), &out).code(), absl::StatusCode::kDataLoss);

  // A raw prefix longer than the series (m = n + 1, with the extra double present): the rest of
  // the blob still validates, so only the prefix check stands between it and an overflow.
  TrialResult noise;
  std::mt19937_64 rng(17);
  for (std::vector<double>* v : {&noise.cum_cost, &noise.cum_comparator_cost, &noise.x_norm2,
                                 &noise.x_norminf, &noise.u_norm2}) {
    for (int k = 0; k < 2; ++k) v->push_back(testing::FromBits(rng()));
  }
  noise.counters.assign(2, Counters{});
  const std::string raw = *EncodeTrialSeries(noise);
  // Five raw series of 18 bytes from offset 48: mode 0, m = 2, two doubles.
  ASSERT_EQ(raw.substr(120, 2), std::string("\x00\x02", 2));
  bad = raw.substr(0, raw.size() - 8);
  bad[121] = 3;
  bad.insert(138, 8, '\x7f');
  expect_loss(Reseal(bad), "u_norm2: bad prefix length");

  // Odd m: the unused high nibble of the last control byte must be 0.
  const std::string odd = *EncodeTrialSeries(AllSeriesEqual({0.0, 0.0, 0.5}));
  ASSERT_EQ(odd.substr(48, 4), std::string("\x02\x03\x00\x08", 4));
  bad = odd.substr(0, odd.size() - 8);
  bad[51] = 0x18;
  expect_loss(Reseal(bad), "cum_cost: bad control byte");
}

// Re-sealed blobs with a wrong checkpoint count: the counter runs no longer cover it, so each
// is rejected before any series is sized for it.
TEST(TrialCodecTest, RejectsAWrongCheckpointCountBehindAValidChecksum) {
  const std::string blob = *EncodeTrialSeries(MakeDivergedTrial(1, 5, 80, 70));
  for (uint32_t n : {0u, 1u, 79u, 81u, 160u, 1u << 20, 1u << 24, 0xffffffffu}) {
    std::string bad = blob.substr(0, blob.size() - 8);
    for (int i = 0; i < 4; ++i) bad[8 + i] = static_cast<char>((n >> (8 * i)) & 0xff);
    TrialResult out;
    EXPECT_EQ(DecodeTrialSeries(Reseal(bad), &out).code(), absl::StatusCode::kDataLoss) << n;
  }
}

TEST(TrialCodecTest, RejectsOtherVersionsAndForeignBytes) {
  std::string blob = *EncodeTrialSeries(MakeTrial(0, 0, 5));
  TrialResult out;
  for (char version : {0, 4}) {
    std::string other = blob;
    other[4] = version;
    absl::Status s = DecodeTrialSeries(other, &out);
    EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss);
    EXPECT_NE(s.message().find(absl::StrCat("version ", int{version})), std::string::npos) << s;
  }
  EXPECT_EQ(DecodeTrialSeries(std::string(blob.size(), 'x'), &out).code(),
            absl::StatusCode::kDataLoss);
  EXPECT_EQ(DecodeTrialSeries("", &out).code(), absl::StatusCode::kDataLoss);
  EXPECT_EQ(*PeekTrialCheckpoints(blob), 5);
}

// The checksum's guarantee: any change confined to one aligned 8-byte word is detected.
TEST(TrialCodecTest, ChecksumDetectsEverySingleWordChange) {
  const std::string blob = *EncodeTrialSeries(MakeTrial(0, 0, 30));
  const std::string body = blob.substr(0, blob.size() - 8);
  const uint64_t good = TrialBlobChecksum(body);
  std::mt19937_64 rng(11);
  for (size_t w = 0; w * 8 < body.size(); ++w) {
    for (int rep = 0; rep < 8; ++rep) {
      std::string bad = body;
      bool changed = false;
      for (size_t i = w * 8; i < std::min(body.size(), w * 8 + 8); ++i) {
        if (rng() & 1) {
          bad[i] = static_cast<char>(bad[i] ^ static_cast<char>(1 + rng() % 255));
          changed = true;
        }
      }
      if (!changed) bad[w * 8] = static_cast<char>(bad[w * 8] ^ 1);
      ASSERT_NE(TrialBlobChecksum(bad), good) << "word " << w;
    }
  }
}

// ---- The comparator stored apart (format 3)

// An `optimal`-like trial: its cost is its comparator.
TrialResult OptimalLike(int64_t trial, int n) {
  TrialResult r = MakeTrial(1, trial, n);
  r.cum_cost = r.cum_comparator_cost;
  r.digest = ComputeDigest(r);
  return r;
}

TEST(TrialCodecTest, AComparatorStoredApartRoundTripsAndIsRequired) {
  const TrialResult r = OptimalLike(3, 200);
  std::string comparator;
  const std::string blob = *EncodeTrialSeries(r, &comparator);
  ASSERT_FALSE(comparator.empty());
  EXPECT_EQ(blob[4], 3);
  EXPECT_EQ(*PeekTrialComparator(blob), ComparatorKey(comparator));
  EXPECT_EQ(*PeekTrialComparator(*EncodeTrialSeries(r)), std::nullopt);
  // Both series equal to the comparator cost no bytes: the blob lost at least the one stored
  // series of the comparator that the inline form had to keep.
  EXPECT_LT(blob.size() + comparator.size() / 2, EncodeTrialSeries(r)->size());
  EXPECT_EQ(EncodeComparatorSeries(r.cum_comparator_cost), comparator);  // deterministic
  TrialResult back;
  ASSERT_TRUE(DecodeTrialSeries(blob, &back, kAllTrialFields, comparator).ok());
  back.algorithm = r.algorithm;
  back.trial = r.trial;
  EXPECT_EQ(BitDiff(back, r), "");
  for (uint32_t field : {kFieldCumCost, kFieldCumComparatorCost, kFieldXNorm2}) {
    TrialResult part;
    ASSERT_TRUE(DecodeTrialSeries(blob, &part, field, comparator).ok());
    EXPECT_EQ(part.cum_cost.size(), field == kFieldCumCost ? 200u : 0u);
    EXPECT_EQ(part.cum_comparator_cost.size(), field == kFieldCumComparatorCost ? 200u : 0u);
    EXPECT_EQ(part.x_norm2.size(), field == kFieldXNorm2 ? 200u : 0u);
  }
  TrialResult cost_only;
  ASSERT_TRUE(DecodeTrialSeries(blob, &cost_only, kFieldCumCost, comparator).ok());
  EXPECT_EQ(std::memcmp(cost_only.cum_cost.data(), r.cum_cost.data(), 200 * sizeof(double)), 0);

  auto expect_loss = [&](std::string_view with, const std::string& what) {
    TrialResult out;
    for (uint32_t fields : {0u, uint32_t{kAllTrialFields}}) {  // checked whatever the mask
      absl::Status s = DecodeTrialSeries(blob, &out, fields, with);
      EXPECT_EQ(s.code(), absl::StatusCode::kDataLoss) << what;
      EXPECT_NE(s.message().find(what), std::string::npos) << s;
    }
  };
  expect_loss({}, "comparator");
  expect_loss({}, "is missing");
  std::string other;
  ASSERT_TRUE(EncodeTrialSeries(OptimalLike(4, 200), &other).ok());
  expect_loss(other, "the comparator given is");
  std::string shorter;
  ASSERT_TRUE(EncodeTrialSeries(OptimalLike(3, 199), &shorter).ok());
  expect_loss(shorter, "the comparator given is");
  for (size_t i = 0; i < comparator.size(); i += 7) {  // damage anywhere in it
    std::string damaged = comparator;
    damaged[i] = static_cast<char>(damaged[i] ^ 0x10);
    TrialResult out;
    EXPECT_EQ(DecodeTrialSeries(blob, &out, 0, damaged).code(), absl::StatusCode::kDataLoss) << i;
  }
  for (size_t cut = 0; cut < comparator.size(); ++cut) {
    EXPECT_EQ(DecodeComparatorSeries(comparator.substr(0, cut), nullptr).code(),
              absl::StatusCode::kDataLoss)
        << cut;
  }
}

TEST(TrialCodecTest, ComparatorBlobsKeepEveryBitPattern) {
  std::vector<double> v = SpecialDoubles();
  for (int k = 0; k < 9; ++k) v.push_back(v.back());  // a constant tail
  const std::string blob = EncodeComparatorSeries(v);
  std::vector<double> back;
  ASSERT_TRUE(DecodeComparatorSeries(blob, &back).ok());
  ASSERT_EQ(back.size(), v.size());
  EXPECT_EQ(std::memcmp(back.data(), v.data(), v.size() * sizeof(double)), 0);
  ASSERT_TRUE(DecodeComparatorSeries(EncodeComparatorSeries({}), &back).ok());
  EXPECT_TRUE(back.empty());
}

TEST(TrialCodecTest, ATrialWithoutCheckpointsKeepsNoComparatorApart) {
  TrialResult empty;
  empty.digest = ComputeDigest(empty);
  std::string comparator = "stale";
  const std::string blob = *EncodeTrialSeries(empty, &comparator);
  EXPECT_TRUE(comparator.empty());
  EXPECT_EQ(*PeekTrialComparator(blob), std::nullopt);
  TrialResult out;
  EXPECT_TRUE(DecodeTrialSeries(blob, &out).ok());
}

}  // namespace
}  // namespace alicebench
