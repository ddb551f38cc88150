// ListJobs' filter: the subset of AIP-160 the store can answer.
//
//   filter := term { "AND" term }
//   term   := "state" "=" STATE | "labels." KEY "=" VALUE | "labels." KEY ":" "*"
//
// STATE is a Job.State name (QUEUED, RUNNING, SUCCEEDED, FAILED, CANCELLED); VALUE is a bare
// word or a double-quoted string (\" and \\ escape); `labels.KEY:*` is AIP-160's "has": jobs
// with a label KEY, whatever its value. At most one term of each kind.
#ifndef ALICEBENCH_SERVER_JOB_FILTER_H_
#define ALICEBENCH_SERVER_JOB_FILTER_H_

#include <optional>
#include <string>

#include "absl/status/statusor.h"
#include "server/store.h"

namespace alicebench {

struct JobFilter {
  std::optional<JobState> state;  // unset: any state
  std::string label;  // "key=value" as stored, or empty
  std::string label_key;  // "key" of a labels.KEY:* term, or empty
};

// InvalidArgument("filter: ...") naming the position of the problem.
absl::StatusOr<JobFilter> ParseJobFilter(const std::string& filter);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_JOB_FILTER_H_
