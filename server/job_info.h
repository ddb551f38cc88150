// A job as the lifecycle reports it, before any API: its stored row, and its progress (live
// while this process runs it). JobManager and the watch hub speak these; server/job_api.h maps
// them to the v1 messages (Job, JobProgress).
#ifndef ALICEBENCH_SERVER_JOB_INFO_H_
#define ALICEBENCH_SERVER_JOB_INFO_H_

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "alicebench/v1/spec.pb.h"
#include "server/store.h"

namespace alicebench {

// A job's resource name, "jobs/<id>" (the API's, also named by errors' metadata).
inline std::string JobName(const std::string& id) { return "jobs/" + id; }

struct AlgorithmProgressInfo {
  std::string label;
  int64_t trials_done = 0;  // durable (stored) trials
  int64_t trials_total = 0;
};

struct JobProgressInfo {
  std::string job_id;
  JobState state = JobState::kQueued;  // the live state while the job is active
  bool cancel_requested = false;
  int64_t trials_done = 0;  // durable trials, all algorithms
  int64_t trials_total = 0;
  std::vector<AlgorithmProgressInfo> algorithms;  // in the spec's order
  double trials_per_second = 0.0;  // measured since this process started the job; 0 otherwise
  double eta_seconds = -1.0;       // remaining time at that rate; -1 unknown, 0 once terminal
  int64_t update_time_ms = 0;      // Unix milliseconds
};

struct JobInfo {
  // The stored row. For a validate_only CreateJob: the row it would have stored, without id.
  JobRecord record;
  // Nothing was stored (validate_only): only the record's spec hash, code version, name,
  // request id and labels, and progress.trials_total and progress.algorithms (labels, totals)
  // mean anything.
  bool validated_only = false;
  JobProgressInfo progress;
  std::optional<v1::ExperimentSpec> spec;  // when asked for (the API's view FULL)
};

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_JOB_INFO_H_
