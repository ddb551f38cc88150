// `regress run --slot` (client/regress_slot.h): the `@` forms resolved against an injected
// clock, at the boundaries of their UTC slots and at the ISO week-year's edges, and the check
// of a plain ID. The expected ISO weeks are calendar facts (Python's date.isocalendar() agrees):
// 2026 starts on a Thursday, so it has 53 ISO weeks and 2027-01-01..03 still belong to 2026-W53.
#include "client/regress_slot.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>

#include "absl/time/civil_time.h"
#include "worker/common/field_error.h"

namespace alicebench {
namespace {

using ::testing::HasSubstr;

absl::Time Utc(int y, int mo, int d, int h = 0, int mi = 0, int s = 0) {
  return absl::FromCivil(absl::CivilSecond(y, mo, d, h, mi, s), absl::UTCTimeZone());
}

// The last representable instant before a UTC second, at the API's resolution (milliseconds:
// the store and NowMs count in them).
absl::Time JustBefore(absl::Time t) { return t - absl::Milliseconds(1); }

std::string Resolve(std::string_view slot, absl::Time now) {
  absl::StatusOr<std::string> r = ResolveSlot(slot, now);
  EXPECT_TRUE(r.ok()) << r.status();
  return r.ok() ? *r : std::string();
}

TEST(ResolveSlotTest, DailyIsTheUtcDayThatContainsNow) {
  EXPECT_EQ(Resolve("@daily", Utc(2026, 12, 17, 2, 0, 0)), "2026-12-17");
  // 23:59:59.999 is still the 17th; midnight is the 18th.
  EXPECT_EQ(Resolve("@daily", JustBefore(Utc(2026, 12, 18))), "2026-12-17");
  EXPECT_EQ(Resolve("@daily", Utc(2026, 12, 18)), "2026-12-18");
}

TEST(ResolveSlotTest, UtcNotTheLocalZone) {
  // 00:30 on the 18th in UTC+01:00 is 23:30 on the 17th in UTC.
  const absl::Time t =
      absl::FromCivil(absl::CivilSecond(2026, 12, 18, 0, 30, 0), absl::FixedTimeZone(3600));
  EXPECT_EQ(Resolve("@daily", t), "2026-12-17");
  EXPECT_EQ(Resolve("@hourly", t), "2026-12-17T23");
}

TEST(ResolveSlotTest, HourlyIsTheUtcHour) {
  EXPECT_EQ(Resolve("@hourly", Utc(2026, 12, 17, 2, 0, 0)), "2026-12-17T02");
  EXPECT_EQ(Resolve("@hourly", JustBefore(Utc(2026, 12, 17, 2, 0, 0))), "2026-12-17T01");
  EXPECT_EQ(Resolve("@hourly", JustBefore(Utc(2026, 12, 18))), "2026-12-17T23");
  EXPECT_EQ(Resolve("@hourly", Utc(2026, 12, 18)), "2026-12-18T00");
}

TEST(ResolveSlotTest, MonthlyIsTheUtcMonth) {
  EXPECT_EQ(Resolve("@monthly", Utc(2026, 12, 17)), "2026-12");
  EXPECT_EQ(Resolve("@monthly", JustBefore(Utc(2027, 1, 1))), "2026-12");
  EXPECT_EQ(Resolve("@monthly", Utc(2027, 1, 1)), "2027-01");
}

TEST(ResolveSlotTest, WeeklyIsTheIsoWeekOfTheWeekYear) {
  EXPECT_EQ(Resolve("@weekly", Utc(2026, 12, 17)), "2026-W51");  // a Thursday
  // 2026-12-31 (Thursday) and 2027-01-01 (Friday) are the same ISO week, of week-year 2026.
  EXPECT_EQ(Resolve("@weekly", Utc(2026, 12, 31, 12)), "2026-W53");
  EXPECT_EQ(Resolve("@weekly", JustBefore(Utc(2027, 1, 1))), "2026-W53");
  EXPECT_EQ(Resolve("@weekly", Utc(2027, 1, 1)), "2026-W53");
  // The week ends on Sunday 2027-01-03 at 24:00; Monday 2027-01-04 starts 2027-W01.
  EXPECT_EQ(Resolve("@weekly", JustBefore(Utc(2027, 1, 4))), "2026-W53");
  EXPECT_EQ(Resolve("@weekly", Utc(2027, 1, 4)), "2027-W01");
  EXPECT_EQ(Resolve("@weekly", Utc(2026, 12, 28)), "2026-W53");  // its Monday
  EXPECT_EQ(Resolve("@weekly", JustBefore(Utc(2026, 12, 28))), "2026-W52");
  // The other direction: Monday 2024-12-30 is already week 1 of week-year 2025.
  EXPECT_EQ(Resolve("@weekly", Utc(2024, 12, 30)), "2025-W01");
  EXPECT_EQ(Resolve("@weekly", JustBefore(Utc(2024, 12, 30))), "2024-W52");
  EXPECT_EQ(Resolve("@weekly", Utc(2026, 1, 1)), "2026-W01");
}

// A property over eleven years of days: the weekly slot changes exactly when a Monday starts,
// the week number goes up by one within a week-year, and a week-year has 52 or 53 weeks, the
// 53rd exactly when it starts on a Thursday or is a leap year starting on a Wednesday.
TEST(ResolveSlotTest, WeeklyChangesOnMondaysOnlyAndCountsEveryWeek) {
  std::string prev = Resolve("@weekly", Utc(2019, 12, 31));
  for (absl::CivilDay d(2020, 1, 1); d < absl::CivilDay(2031, 1, 1); ++d) {
    const absl::Time t = absl::FromCivil(d, absl::UTCTimeZone());
    const std::string cur = Resolve("@weekly", t);
    ASSERT_EQ(cur.size(), 8u) << cur;
    if (absl::GetWeekday(d) != absl::Weekday::monday) {
      EXPECT_EQ(cur, prev) << absl::FormatCivilTime(d);
      continue;
    }
    ASSERT_NE(cur, prev) << absl::FormatCivilTime(d);
    const int prev_year = std::stoi(prev.substr(0, 4)), prev_week = std::stoi(prev.substr(6));
    const int year = std::stoi(cur.substr(0, 4)), week = std::stoi(cur.substr(6));
    if (year == prev_year) {
      EXPECT_EQ(week, prev_week + 1) << absl::FormatCivilTime(d);
    } else {
      EXPECT_EQ(year, prev_year + 1) << absl::FormatCivilTime(d);
      EXPECT_EQ(week, 1) << absl::FormatCivilTime(d);
      const absl::Weekday jan1 = absl::GetWeekday(absl::CivilDay(prev_year, 1, 1));
      const bool leap = absl::GetYearDay(absl::CivilDay(prev_year, 12, 31)) == 366;
      const bool long_year =
          jan1 == absl::Weekday::thursday || (leap && jan1 == absl::Weekday::wednesday);
      EXPECT_EQ(prev_week, long_year ? 53 : 52) << prev_year;
    }
    prev = cur;
  }
}

// The schedule's guarantees (deploy/systemd/alicebench-regress@.timer): every trigger on one UTC
// day, the 02:00 one after its randomised delay, a duplicate, a manual one at 23:59, names the
// same slot; a catch-up after a missed day (the machine was off on the 17th, systemd's
// Persistent=true fires at boot on the 18th) names the day it runs.
TEST(ResolveSlotTest, TriggersOfOneDayShareASlotACatchUpGetsTheDayItRuns) {
  const std::string slot = Resolve("@daily", Utc(2026, 12, 17, 2, 0, 0));
  EXPECT_EQ(Resolve("@daily", Utc(2026, 12, 17, 2, 0, 0) + absl::Minutes(59)), slot);
  EXPECT_EQ(Resolve("@daily", Utc(2026, 12, 17, 14, 7, 3)), slot);
  EXPECT_EQ(Resolve("@daily", JustBefore(Utc(2026, 12, 18))), slot);
  EXPECT_EQ(Resolve("@daily", Utc(2026, 12, 18, 9, 13, 0)), "2026-12-18");
}

TEST(ResolveSlotTest, PlainIdsPassUnchanged) {
  for (const char* id :
       {"nightly-2026-12-17", "2026-W51", "2026-12-17T02", "pr-1234+retry.2", "a", "v1:x_y@host"}) {
    EXPECT_EQ(Resolve(id, Utc(2026, 12, 17)), id);
  }
  const std::string longest(kMaxSlotLength, 'x');
  EXPECT_EQ(Resolve(longest, Utc(2026, 12, 17)), longest);
}

void ExpectSlotError(std::string_view slot, std::string_view what) {
  absl::StatusOr<std::string> r = ResolveSlot(slot, Utc(2026, 12, 17));
  ASSERT_FALSE(r.ok()) << slot;
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(r.status().message(), HasSubstr(what)) << r.status();
  std::optional<FieldErrorInfo> field = GetFieldError(r.status());
  ASSERT_TRUE(field.has_value()) << r.status();
  EXPECT_EQ(field->path, "--slot");
}

TEST(ResolveSlotTest, BadSlotsAreRefusedNamingTheFlag) {
  ExpectSlotError("", "1 to 64 characters, got 0");
  ExpectSlotError(std::string(kMaxSlotLength + 1, 'x'), "1 to 64 characters, got 65");
  ExpectSlotError("a b", "character 2");
  ExpectSlotError("../etc", "character 3");
  ExpectSlotError("nightly\n", "character 8");
  ExpectSlotError("@yearly", "unknown schedule \"@yearly\"");
  ExpectSlotError("@Daily", "unknown schedule");  // the forms are lower case, like cron's
  ExpectSlotError("@", "unknown schedule");
}

}  // namespace
}  // namespace alicebench
