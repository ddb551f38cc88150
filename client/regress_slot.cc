#include "client/regress_slot.h"

#include "absl/strings/ascii.h"
#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/civil_time.h"
#include "worker/common/field_error.h"

namespace alicebench {
namespace {

constexpr char kFlag[] = "--slot";

bool IsSlotChar(char c) {
  return absl::ascii_isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == ':' ||
         c == '@' || c == '+' || c == '-';
}

// ISO 8601: a week runs Monday to Sunday and belongs to the year of its Thursday; week 1 is the
// week of that year's first Thursday, so the week number is the Thursday's ordinal day / 7.
std::string IsoWeek(absl::CivilDay day) {
  const absl::CivilDay monday = absl::PrevWeekday(day + 1, absl::Weekday::monday);  // day's week
  const absl::CivilDay thursday = monday + 3;
  const int week = (absl::GetYearDay(thursday) - 1) / 7 + 1;
  return absl::StrFormat("%04d-W%02d", thursday.year(), week);
}

}  // namespace

absl::StatusOr<std::string> ResolveSlot(std::string_view slot_in, absl::Time now) {
  // Debian's Abseil has its own string_view (not an alias of std::string_view).
  const absl::string_view slot(slot_in.data(), slot_in.size());
  if (!slot.empty() && slot.front() == '@') {
    const absl::CivilSecond t = absl::ToCivilSecond(now, absl::UTCTimeZone());
    if (slot == "@hourly") return absl::FormatCivilTime(absl::CivilHour(t));
    if (slot == "@daily") return absl::FormatCivilTime(absl::CivilDay(t));
    if (slot == "@weekly") return IsoWeek(absl::CivilDay(t));
    if (slot == "@monthly") return absl::FormatCivilTime(absl::CivilMonth(t));
    return FieldError(absl::StatusCode::kInvalidArgument, kFlag,
                      absl::StrCat("unknown schedule \"", slot,
                                   "\" (expected @hourly, @daily, @weekly, @monthly or a plain "
                                   "ID)"));
  }
  if (slot.empty() || slot.size() > kMaxSlotLength) {
    return FieldError(
        absl::StatusCode::kInvalidArgument, kFlag,
        absl::StrCat("a slot ID has 1 to ", kMaxSlotLength, " characters, got ", slot.size()));
  }
  for (size_t i = 0; i < slot.size(); ++i) {
    if (!IsSlotChar(slot[i])) {
      return FieldError(absl::StatusCode::kInvalidArgument, kFlag,
                        absl::StrFormat("character %d of \"%s\" is not one of [A-Za-z0-9._:@+-]",
                                        i + 1, absl::CHexEscape(slot)));
    }
  }
  return std::string(slot);
}

}  // namespace alicebench
