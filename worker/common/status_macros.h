// The tree's one pair of early-return macros for absl::Status and absl::StatusOr.
//
//   AB_RETURN_IF_ERROR(DoThing());          // returns the status if it is not OK
//   AB_ASSIGN_OR_RETURN(auto v, MakeV());   // v = *MakeV(), or returns its status
#ifndef ALICEBENCH_WORKER_COMMON_STATUS_MACROS_H_
#define ALICEBENCH_WORKER_COMMON_STATUS_MACROS_H_

#include <utility>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define AB_RETURN_IF_ERROR(expr)                     \
  do {                                               \
    const absl::Status ab_status_ = (expr);          \
    if (!ab_status_.ok()) return ab_status_;         \
  } while (0)

#define AB_STATUS_CONCAT_INNER_(a, b) a##b
#define AB_STATUS_CONCAT_(a, b) AB_STATUS_CONCAT_INNER_(a, b)
#define AB_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                              \
  if (!tmp.ok()) return tmp.status();             \
  lhs = std::move(*tmp)
#define AB_ASSIGN_OR_RETURN(lhs, expr) \
  AB_ASSIGN_OR_RETURN_IMPL_(AB_STATUS_CONCAT_(ab_status_or_, __LINE__), lhs, expr)

#endif  // ALICEBENCH_WORKER_COMMON_STATUS_MACROS_H_
