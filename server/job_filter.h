// ListJobs' filter: the subset of AIP-160 the store can answer.
//
//   filter := term { "AND" term }
//   term   := "state" "=" STATE | "labels." KEY "=" VALUE
//
// STATE is a Job.State name (QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED); VALUE is a bare
// word or a double-quoted string (\" and \\ escape). At most one term of each kind.
#ifndef ALICEBENCH_SERVER_JOB_FILTER_H_
#define ALICEBENCH_SERVER_JOB_FILTER_H_

#include <string>

#include "absl/status/statusor.h"

namespace alicebench {

struct JobFilter {
  std::string state;  // a stored state name, or empty
  std::string label;  // "key=value" as stored, or empty
};

// InvalidArgument("filter: ...") naming the position of the problem.
absl::StatusOr<JobFilter> ParseJobFilter(const std::string& filter);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_JOB_FILTER_H_
