// `regress run --slot`: the idempotency key of a scheduled run. A run of a suite is unique per
// (suite, slot) on the server, so every trigger that names the same slot (a duplicate timer, a
// retry, systemd's catch-up of a missed run) gets the same run back. A schedule names its slot
// with an `@` form that the client resolves against the clock at the moment of the trigger:
//
//   @hourly   "2026-12-17T02"  the UTC hour that contains `now`
//   @daily    "2026-12-17"     the UTC day
//   @weekly   "2026-W51"       the ISO 8601 week (Monday to Sunday, week-year of its Thursday)
//   @monthly  "2026-12"        the UTC month
//
// A catch-up after a missed day runs in, and so resolves to, the day it runs: the missed slot
// is not filled afterwards (the schedule wants the latest code measured, not the past).
#ifndef ALICEBENCH_CLIENT_REGRESS_SLOT_H_
#define ALICEBENCH_CLIENT_REGRESS_SLOT_H_

#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "alicebench/v1/regress_limits.h"  // kMaxSlotLength

namespace alicebench {

// `slot` resolved at `now`: an `@` form (above) gives the UTC slot containing `now`; any other
// value is a plain ID, returned unchanged after a check: 1 to kMaxSlotLength characters of
// [A-Za-z0-9._:@+-], not starting with `@`. Anything else is InvalidArgument naming `--slot`.
absl::StatusOr<std::string> ResolveSlot(std::string_view slot, absl::Time now);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_REGRESS_SLOT_H_
