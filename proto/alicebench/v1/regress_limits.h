// Limits of the Regress API that the client checks before it asks and the server enforces
// (server/regress_api.cc): one definition for both. Part of alicebench_api_job_state's headers.
#ifndef ALICEBENCH_PROTO_ALICEBENCH_V1_REGRESS_LIMITS_H_
#define ALICEBENCH_PROTO_ALICEBENCH_V1_REGRESS_LIMITS_H_

#include <cstddef>

namespace alicebench {

// A run's schedule slot (StartRunRequest.slot), in characters of [A-Za-z0-9._:@+-].
inline constexpr size_t kMaxSlotLength = 64;

}  // namespace alicebench

#endif  // ALICEBENCH_PROTO_ALICEBENCH_V1_REGRESS_LIMITS_H_
