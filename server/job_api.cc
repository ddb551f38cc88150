#include "server/job_api.h"

#include <algorithm>
#include <cctype>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "google/protobuf/util/time_util.h"
#include "server/errors.h"
#include "worker/common/status_macros.h"
#include "worker/model/quote.h"

namespace alicebench {
namespace {

// AIP-155 request ids and labels: bounded and plain, so they can be logged and stored safely.
constexpr size_t kMaxRequestIdLength = 64;
constexpr int kMaxLabels = 32;
constexpr size_t kMaxLabelKeyLength = 63;
// The strings of a job (CheckRequestSizes). Each is stored with the job and returned by
// GetJob/ListJobs, so an unbounded one makes every listing that reaches it fail (a 5 MB name
// broke ListJobs for clients with gRPC's default 4 MB receive limit).
// spec.name is every job's display_name, one line of `jobs list`: a title, not a document.
constexpr size_t kMaxSpecNameBytes = 256;
// spec.description comes back with the spec (view FULL): a paragraph or two.
constexpr size_t kMaxSpecDescriptionBytes = 4096;

absl::Status TooLong(const std::string& field, size_t size, size_t limit, const char* reason) {
  return WithField(WithReason(absl::InvalidArgumentError(
                                  absl::StrCat(field, ": ", size, " bytes; at most ", limit)),
                              reason),
                   field);
}

}  // namespace

google::protobuf::Timestamp TimestampMs(int64_t ms) {
  return google::protobuf::util::TimeUtil::MillisecondsToTimestamp(ms);
}

v1::Job::State ApiState(JobState s) {
  switch (s) {
    case JobState::kQueued:
      return v1::Job::QUEUED;
    case JobState::kRunning:
      return v1::Job::RUNNING;
    case JobState::kSucceeded:
      return v1::Job::SUCCEEDED;
    case JobState::kFailed:
      return v1::Job::FAILED;
    case JobState::kCancelled:
      return v1::Job::CANCELLED;
  }
  return v1::Job::STATE_UNSPECIFIED;
}

absl::Status ValidateRequestId(const std::string& id) {
  if (id.size() > kMaxRequestIdLength) {
    return WithReason(absl::InvalidArgumentError(absl::StrCat(
                          "request_id: ", id.size(), " characters; at most ", kMaxRequestIdLength)),
                      kReasonInvalidRequest);
  }
  for (char c : id) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '_' && c != '-') {
      return WithReason(
          absl::InvalidArgumentError("request_id: only letters, digits and . _ - are allowed"),
          kReasonInvalidRequest);
    }
  }
  return absl::OkStatus();
}

// Labels are stored as "key=value" strings (the store keeps a list of plain labels).
absl::StatusOr<std::vector<std::string>> EncodeLabels(
    const google::protobuf::Map<std::string, std::string>& labels) {
  if (labels.size() > static_cast<size_t>(kMaxLabels)) {
    return WithReason(absl::InvalidArgumentError(
                          absl::StrCat("labels: ", labels.size(), " labels; at most ", kMaxLabels)),
                      kReasonInvalidRequest);
  }
  std::vector<std::string> out;
  for (const auto& [k, v] : labels) {
    const std::string field = absl::StrCat("labels[\"", k, "\"]");
    bool ok = !k.empty() && k.size() <= kMaxLabelKeyLength &&
              std::islower(static_cast<unsigned char>(k[0]));
    for (char c : k) {
      ok = ok && (std::islower(static_cast<unsigned char>(c)) ||
                  std::isdigit(static_cast<unsigned char>(c)) || c == '_' || c == '-');
    }
    if (!ok) {
      return WithField(WithReason(absl::InvalidArgumentError(
                                      absl::StrCat(field, ": a key is [a-z][a-z0-9_-]*, at most ",
                                                   kMaxLabelKeyLength, " characters")),
                                  kReasonInvalidRequest),
                       field);
    }
    for (char c : v) {
      if (c == ',' || !std::isprint(static_cast<unsigned char>(c))) {
        return WithField(WithReason(absl::InvalidArgumentError(absl::StrCat(
                                        field, ": a value is printable ASCII without ','")),
                                    kReasonInvalidRequest),
                         field);
      }
    }
    std::string label = absl::StrCat(k, "=", v);
    if (label.size() > kMaxStoredLabelBytes) {
      return WithField(WithReason(absl::InvalidArgumentError(absl::StrCat(
                                      field, ": key=value is longer than ", kMaxStoredLabelBytes)),
                                  kReasonInvalidRequest),
                       field);
    }
    out.push_back(std::move(label));
  }
  std::sort(out.begin(), out.end());
  return out;
}

// The spec's own strings, which every GetJob and ListJobs returns: checked however the spec
// came (`prefix` "spec." or "spec_text.").
absl::Status CheckSpecStrings(const v1::ExperimentSpec& spec, const std::string& prefix) {
  if (spec.name().size() > kMaxSpecNameBytes) {
    return TooLong(prefix + "name", spec.name().size(), kMaxSpecNameBytes, kReasonInvalidSpec);
  }
  if (spec.description().size() > kMaxSpecDescriptionBytes) {
    return TooLong(prefix + "description", spec.description().size(), kMaxSpecDescriptionBytes,
                   kReasonInvalidSpec);
  }
  return absl::OkStatus();
}

// Every size and string length of a CreateJob request that can be checked before anything is
// parsed or copied: the spec text (limits.max_spec_text_bytes, RESOURCE_EXHAUSTED), a `spec`'s
// name and description (a spec text's are checked once it is parsed, which its cap bounds),
// and the labels (count, key and value lengths).
absl::Status CheckRequestSizes(const v1::CreateJobRequest& req, const ServerConfig& config) {
  if (req.has_spec_text()) {
    const std::string& text = req.spec_text().text();
    if (static_cast<int64_t>(text.size()) > config.max_spec_text_bytes) {
      return WithField(
          WithReason(absl::ResourceExhaustedError(absl::StrCat(
                         "spec_text.text: ", text.size(), " bytes; the server parses at most ",
                         config.max_spec_text_bytes,
                         " (limits.max_spec_text_bytes); parse larger specs on the client and "
                         "send `spec` (alicebench submit does)")),
                     kReasonLimitExceeded,
                     {{"limit", "max_spec_text_bytes"},
                      {"value", absl::StrCat(config.max_spec_text_bytes)},
                      {"requested", absl::StrCat(text.size())}}),
          "spec_text.text");
    }
  } else if (req.has_spec()) {
    AB_RETURN_IF_ERROR(CheckSpecStrings(req.spec(), "spec."));
  }
  if (req.labels().size() > static_cast<size_t>(kMaxLabels)) {
    return WithField(
        WithReason(absl::InvalidArgumentError(absl::StrCat("labels: ", req.labels().size(),
                                                           " labels; at most ", kMaxLabels)),
                   kReasonInvalidRequest),
        "labels");
  }
  for (const auto& [k, v] : req.labels()) {
    // The key is quoted in the field path: cut it, so a hostile key is not echoed whole.
    const std::string field = absl::StrCat("labels[\"", k.substr(0, kMaxLabelKeyLength), "\"]");
    if (k.size() > kMaxLabelKeyLength) {
      return TooLong(field, k.size(), kMaxLabelKeyLength, kReasonInvalidRequest);
    }
    if (v.size() > kMaxStoredLabelBytes) {
      return TooLong(field, v.size(), kMaxStoredLabelBytes, kReasonInvalidRequest);
    }
  }
  return absl::OkStatus();
}

std::string JobName(const std::string& id) { return absl::StrCat("jobs/", id); }

absl::StatusOr<std::string> JobIdFromName(const std::string& name, const std::string& field) {
  std::string id = name;
  if (absl::StartsWith(id, "jobs/")) id = id.substr(5);
  bool ok = !id.empty() && id.size() <= kMaxJobIdBytes;
  for (char c : id) {
    ok = ok && (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_');
  }
  if (!ok) {
    return WithField(
        WithReason(absl::InvalidArgumentError(absl::StrCat(field, ": ", QuoteInput(name),
                                                           " is not a job name (jobs/<id>)")),
                   kReasonInvalidRequest),
        field);
  }
  return id;
}

}  // namespace alicebench
