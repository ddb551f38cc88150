// The v1 API's job states as a client reads them (client/ includes this; the server's lifecycle
// works on its own JobState, server/store.h). Target alicebench_api_job_state, which
// alicebench_proto_grpc brings along.
#ifndef ALICEBENCH_PROTO_ALICEBENCH_V1_JOB_STATE_H_
#define ALICEBENCH_PROTO_ALICEBENCH_V1_JOB_STATE_H_

#include "alicebench/v1/service.pb.h"

namespace alicebench {

// SUCCEEDED, FAILED or CANCELLED: the job does not change any more.
inline bool IsTerminal(v1::Job::State s) {
  return s == v1::Job::SUCCEEDED || s == v1::Job::FAILED || s == v1::Job::CANCELLED;
}

}  // namespace alicebench

#endif  // ALICEBENCH_PROTO_ALICEBENCH_V1_JOB_STATE_H_
