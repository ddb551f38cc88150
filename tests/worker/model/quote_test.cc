// worker/model/quote.h: quotes of user input in error messages are valid UTF-8, escaped and bounded.
// The UTF-8 judge is protobuf's own validator (the one that decides whether a proto3 string
// can be parsed), not ours.
#include "worker/model/quote.h"

#include <google/protobuf/stubs/common.h>

#include <random>
#include <string>

#include "gmock/gmock.h"
#include "gtest/gtest.h"

namespace alicebench {
namespace {

using ::testing::EndsWith;
using ::testing::HasSubstr;

bool ValidUtf8(const std::string& s) {
  return google::protobuf::internal::IsStructurallyValidUTF8(s.data(), static_cast<int>(s.size()));
}

TEST(QuoteTest, KeepsShortPrintableTextAsIs) {
  EXPECT_EQ(QuoteInput("EXPLICIT"), "\"EXPLICIT\"");
  EXPECT_EQ(QuoteInput("caf\xc3\xa9 \xe2\x82\xac"), "\"caf\xc3\xa9 \xe2\x82\xac\"");  // é €
  EXPECT_EQ(SanitizeText("system.A: expected 3x3", 512), "system.A: expected 3x3");
}

TEST(QuoteTest, EscapesQuotesControlsAndInvalidBytes) {
  EXPECT_EQ(QuoteInput("a\"b\\c"), "\"a\\\"b\\\\c\"");
  EXPECT_EQ(QuoteInput(std::string("x\ny\t\r\x01\x7f", 7)), "\"x\\ny\\t\\r\\x01\\x7F\"");
  // Each kind of invalid UTF-8: a lone continuation byte, a truncated sequence, an overlong
  // '/', a surrogate, a code point above U+10FFFF, bytes that never occur.
  for (const std::string& bad :
       {std::string("\x80"), std::string("\xe2\x82"), std::string("\xc0\xaf"),
        std::string("\xed\xa0\x80"), std::string("\xf4\x90\x80\x80"), std::string("\xff\xfe")}) {
    ASSERT_FALSE(ValidUtf8(bad));
    const std::string q = QuoteInput(bad);
    EXPECT_TRUE(ValidUtf8(q)) << q;
    EXPECT_THAT(q, HasSubstr("\\x")) << q;
    EXPECT_TRUE(ValidUtf8(SanitizeText(bad, 512)));
  }
}

TEST(QuoteTest, BoundsLongInputAndSaysHowMuchWasCut) {
  const std::string q = QuoteInput(std::string(5000, 'k'));
  EXPECT_EQ(q.substr(0, kMaxQuotedChars + 1), "\"" + std::string(kMaxQuotedChars, 'k'));
  EXPECT_THAT(q, EndsWith("...(4900 more bytes)\""));
  // Multi-byte characters count as one and are never split.
  std::string e;
  for (int i = 0; i < 300; ++i) e += "\xc3\xa9";
  const std::string qe = QuoteInput(e);
  EXPECT_TRUE(ValidUtf8(qe));
  EXPECT_THAT(qe, HasSubstr("...(400 more bytes)"));
  EXPECT_EQ(qe.find(std::string("\xc3\xa9") + "..."), 1 + 2 * (kMaxQuotedChars - 1));
}

TEST(QuoteTest, SanitizeTextNeverExceedsItsBudgetByMoreThanTheNote) {
  const std::string long_text(10000, 'm');
  const std::string s = SanitizeText(long_text, 512);
  EXPECT_EQ(s.substr(0, 512), long_text.substr(0, 512));
  EXPECT_THAT(s, EndsWith("...(9488 more bytes)"));
  // Invalid bytes grow 4x when escaped: still within the budget.
  const std::string garbage(3000, '\xff');
  const std::string g = SanitizeText(garbage, 512);
  EXPECT_LE(g.size(), 512u + 32u);
  EXPECT_TRUE(ValidUtf8(g));
}

// Property: for random bytes (weighted towards the UTF-8 lead and continuation ranges), the
// result is always valid UTF-8, bounded, and equal to the input when the input was valid,
// short and printable.
TEST(QuoteTest, RandomBytesAlwaysGiveValidBoundedText) {
  std::mt19937 rng(20261217);
  std::uniform_int_distribution<int> len(0, 400), byte(0, 255), pick(0, 3);
  for (int trial = 0; trial < 5000; ++trial) {
    std::string in;
    const int n = len(rng);
    for (int i = 0; i < n; ++i) {
      const int p = pick(rng);
      in.push_back(static_cast<char>(p == 0   ? 0x80 + byte(rng) % 64  // continuation
                                     : p == 1 ? 0xC0 + byte(rng) % 64  // lead bytes
                                     : p == 2 ? 0x20 + byte(rng) % 95  // printable ASCII
                                              : byte(rng)));
    }
    const std::string q = QuoteInput(in);
    ASSERT_TRUE(ValidUtf8(q)) << trial;
    ASSERT_LE(q.size(), 2 + 4 * kMaxQuotedChars + 32) << trial;
    const std::string s = SanitizeText(in, 256);
    ASSERT_TRUE(ValidUtf8(s)) << trial;
    ASSERT_LE(s.size(), 256u + 32u) << trial;
    if (ValidUtf8(in) && in.size() <= 256) {
      ASSERT_EQ(s, in) << trial;
    }
  }
}

}  // namespace
}  // namespace alicebench
