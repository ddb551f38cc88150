// The v1 API's view of jobs, the edge between the gRPC handlers (server/server.cc) and
// JobManager (the lifecycle, which knows nothing of the API): resource names, the checks of a
// CreateJob request that need nothing but the request, the mapping of the lifecycle's JobInfo,
// states and times to the API's messages, and, in namespace job_api, the Jobs service's calls
// (request -> internal types -> JobManager -> v1 message). docs/cli.md lists the limits.
#ifndef ALICEBENCH_SERVER_JOB_API_H_
#define ALICEBENCH_SERVER_JOB_API_H_

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/time/time.h"
#include "alicebench/v1/service.pb.h"
#include "google/protobuf/timestamp.pb.h"
#include "server/config.h"
#include "server/job_info.h"
#include "server/job_manager.h"
#include "server/store.h"
#include "server/watch_hub.h"

namespace alicebench {

// "jobs/<id>" or "<id>" -> "<id>"; InvalidArgument naming `field` otherwise.
absl::StatusOr<std::string> JobIdFromName(const std::string& name, const std::string& field);

v1::Job::State ApiState(JobState s);
google::protobuf::Timestamp TimestampMs(int64_t ms);  // Unix milliseconds

// The API's messages of a job and of its progress (view FULL: with the spec, if `job` has it).
v1::JobProgress ApiProgress(const JobProgressInfo& p);
v1::Job ApiJob(JobInfo job);

// AIP-155: at most 64 characters of [A-Za-z0-9._-] (empty: none).
absl::Status ValidateRequestId(const std::string& id);
// The request's labels as the store keeps them: sorted "key=value" strings.
absl::StatusOr<std::vector<std::string>> EncodeLabels(
    const google::protobuf::Map<std::string, std::string>& labels);
// The spec's own strings (name, description), which every GetJob and ListJobs returns: checked
// however the spec came (`prefix` "spec." or "spec_text.").
absl::Status CheckSpecStrings(const v1::ExperimentSpec& spec, const std::string& prefix);
// Every size and string length of a CreateJob request that can be checked before anything is
// parsed or copied (see job_api.cc).
absl::Status CheckRequestSizes(const v1::CreateJobRequest& req, const ServerConfig& config);

// The Jobs service over `jobs`: names are "jobs/<id>" or "<id>" (InvalidArgument naming the
// field `name` otherwise), errors are JobManager's (see there).
namespace job_api {

// The request checks (sizes, request id, labels, the spec as sent or parsed from spec_text,
// whose errors name their field under "spec." or "spec_text."), then JobManager::CreateJob.
absl::StatusOr<v1::Job> CreateJob(JobManager& jobs, const v1::CreateJobRequest& req,
                                  const std::function<bool()>& abandoned = nullptr);
absl::StatusOr<v1::Job> GetJob(JobManager& jobs, const std::string& name, v1::JobView view);
// The request's filter (AIP-160 subset, server/job_filter.h) and page; a reply holds at most
// about 1 MiB of jobs (and always one), a short page with its next_page_token beyond that.
absl::StatusOr<v1::ListJobsResponse> ListJobs(JobManager& jobs, const v1::ListJobsRequest& req);
absl::StatusOr<v1::Job> CancelJob(JobManager& jobs, const std::string& name);
absl::Status DeleteJob(JobManager& jobs, const std::string& name);
absl::StatusOr<v1::Job> ResumeJob(JobManager& jobs, const std::string& name);
// InvalidArgument (field `timeout`) for a negative timeout.
absl::StatusOr<v1::Job> WaitJob(JobManager& jobs, const std::string& name, absl::Duration timeout,
                                const std::function<bool()>& abandoned);
absl::Status WatchJob(JobManager& jobs, const std::string& name, const std::string& peer,
                      WatchHub::Stream* stream);

}  // namespace job_api

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_JOB_API_H_
