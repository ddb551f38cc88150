// --algorithms (client/algorithm_select.h): globs with * and ? only ([ and ] literal), the
// bracket-aware list split, and the selection in the job's order with an error naming an item
// that matches nothing.
#include "client/algorithm_select.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace alicebench {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

TEST(GlobMatchTest, StarAndQuestionMarkOnlyEverythingElseLiteral) {
  EXPECT_TRUE(GlobMatch("alice", "alice"));
  EXPECT_FALSE(GlobMatch("alice", "alice2"));
  EXPECT_TRUE(GlobMatch("alice*", "alice"));
  EXPECT_TRUE(GlobMatch("alice*", "alice[gamma=1.2]"));
  EXPECT_TRUE(GlobMatch("*", ""));
  EXPECT_TRUE(GlobMatch("a?c", "abc"));
  EXPECT_FALSE(GlobMatch("a?c", "ac"));
  EXPECT_TRUE(GlobMatch("*[gamma=1.2,*]", "alice[gamma=1.2,lambda=0.001]"));
  EXPECT_FALSE(GlobMatch("*[gamma=1.2,*]", "alice[gamma=1.25,lambda=0.001]"));
  EXPECT_TRUE(GlobMatch("alice[gamma=*]", "alice[gamma=2]"));
  // `[` is no character class: "alice[ab]" matches only itself, not "alicea".
  EXPECT_FALSE(GlobMatch("alice[ab]", "alicea"));
  EXPECT_TRUE(GlobMatch("alice[ab]", "alice[ab]"));
  EXPECT_TRUE(GlobMatch("*a*b*c*", "xxaxxbxxcxx"));
  EXPECT_FALSE(GlobMatch("*a*b*c*", "xxaxxcxxbxx"));
  EXPECT_FALSE(GlobMatch("", "a"));
}

TEST(SplitAlgorithmListTest, CommasInsideBracketsStayInTheLabel) {
  EXPECT_THAT(SplitAlgorithmList("alice[gamma=1,t_w=2], optimal,,"),
              ElementsAre("alice[gamma=1,t_w=2]", "optimal"));
  EXPECT_THAT(SplitAlgorithmList(""), ElementsAre());
}

TEST(SelectAlgorithmsTest, InTheJobsOrderEachOnceAndAnUnmatchedItemIsAnError) {
  v1::ReportInfo info;
  for (const char* l : {"alice[gamma=1.2,lambda=1e-04]", "alice[gamma=1.5,lambda=1e-04]",
                        "alice[gamma=1.2,lambda=0.01]", "optimal"}) {
    info.add_algorithms()->set_label(l);
  }
  absl::StatusOr<std::vector<std::string>> s =
      SelectAlgorithms(info, "optimal,alice[gamma=1.2,*],*lambda=1e-04]");
  ASSERT_TRUE(s.ok()) << s.status();
  EXPECT_THAT(*s, ElementsAre("alice[gamma=1.2,lambda=1e-04]", "alice[gamma=1.5,lambda=1e-04]",
                              "alice[gamma=1.2,lambda=0.01]", "optimal"));
  s = SelectAlgorithms(info, "alice[gamma=2*]");
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("\"alice[gamma=2*]\" matches no"));
  EXPECT_THAT(std::string(s.status().message()), HasSubstr("optimal"));
  s = SelectAlgorithms(info, "");
  ASSERT_TRUE(s.ok());
  EXPECT_TRUE(s->empty());
}

}  // namespace
}  // namespace alicebench
