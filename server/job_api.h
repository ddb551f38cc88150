// The v1 API's view of jobs: resource names, the checks of a CreateJob request that need
// nothing but the request, and the mapping of stored states and times to the API's types.
// JobManager (the lifecycle) calls these at its edge; docs/cli.md lists the limits.
#ifndef ALICEBENCH_SERVER_JOB_API_H_
#define ALICEBENCH_SERVER_JOB_API_H_

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "alicebench/v1/service.pb.h"
#include "google/protobuf/timestamp.pb.h"
#include "server/config.h"
#include "server/store.h"

namespace alicebench {

// "jobs/<id>" or "<id>" -> "<id>"; InvalidArgument naming `field` otherwise.
absl::StatusOr<std::string> JobIdFromName(const std::string& name, const std::string& field);
std::string JobName(const std::string& id);  // "jobs/<id>"

v1::Job::State ApiState(JobState s);
google::protobuf::Timestamp TimestampMs(int64_t ms);  // Unix milliseconds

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

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_JOB_API_H_
