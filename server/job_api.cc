#include "server/job_api.h"

#include <algorithm>
#include <cctype>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "google/protobuf/util/time_util.h"
#include "server/errors.h"
#include "server/job_filter.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"
#include "worker/model/quote.h"
#include "worker/model/spec_io.h"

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

// A ListJobs reply holds at most this many bytes of serialised jobs (and always one job), well
// under the 4 MiB every gRPC client accepts by default, whatever the jobs hold; the page is
// then short and carries a next_page_token (AIP-158 allows short pages).
constexpr int64_t kMaxListJobsReplyBytes = int64_t{1} << 20;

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
    return WithReason(
        FieldError(absl::StatusCode::kInvalidArgument, "request_id",
                   absl::StrCat(id.size(), " characters; at most ", kMaxRequestIdLength)),
        kReasonInvalidRequest);
  }
  for (char c : id) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '.' && c != '_' && c != '-') {
      return WithReason(FieldError(absl::StatusCode::kInvalidArgument, "request_id",
                                   "only letters, digits and . _ - are allowed"),
                        kReasonInvalidRequest);
    }
  }
  return absl::OkStatus();
}

// Labels are stored as "key=value" strings (the store keeps a list of plain labels).
absl::StatusOr<std::vector<std::string>> EncodeLabels(
    const google::protobuf::Map<std::string, std::string>& labels) {
  if (labels.size() > static_cast<size_t>(kMaxLabels)) {
    return WithReason(FieldError(absl::StatusCode::kInvalidArgument, "labels",
                                 absl::StrCat(labels.size(), " labels; at most ", kMaxLabels)),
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

v1::JobProgress ApiProgress(const JobProgressInfo& p) {
  v1::JobProgress out;
  out.set_job(JobName(p.job_id));
  out.set_state(ApiState(p.state));
  out.set_cancel_requested(p.cancel_requested);
  for (const AlgorithmProgressInfo& a : p.algorithms) {
    auto* ap = out.add_algorithms();
    ap->set_label(a.label);
    ap->set_trials_done(a.trials_done);
    ap->set_trials_total(a.trials_total);
  }
  out.set_trials_done(p.trials_done);
  out.set_trials_total(p.trials_total);
  out.set_trials_per_second(p.trials_per_second);
  out.set_eta_seconds(p.eta_seconds);
  *out.mutable_update_time() = TimestampMs(p.update_time_ms);
  return out;
}

v1::Job ApiJob(JobInfo info) {
  const JobRecord& rec = info.record;
  v1::Job job;
  for (const std::string& l : rec.labels) {
    const size_t eq = l.find('=');
    if (eq == std::string::npos) {
      (*job.mutable_labels())[l] = "";
    } else {
      (*job.mutable_labels())[l.substr(0, eq)] = l.substr(eq + 1);
    }
  }
  job.set_spec_hash(absl::StrFormat("%016x", rec.spec_hash));
  job.set_code_version(rec.code_version);
  job.set_allow_version_skew(AllowsVersionSkew(rec));
  job.set_request_id(rec.request_id);
  job.set_display_name(rec.name);
  if (info.validated_only) {  // nothing stored: no name, state, times or live progress
    job.set_state(v1::Job::STATE_UNSPECIFIED);
    auto* p = job.mutable_progress();
    p->set_trials_total(info.progress.trials_total);
    for (const AlgorithmProgressInfo& a : info.progress.algorithms) {
      auto* ap = p->add_algorithms();
      ap->set_label(a.label);
      ap->set_trials_total(a.trials_total);
    }
    return job;
  }
  job.set_name(JobName(rec.id));
  *job.mutable_create_time() = TimestampMs(rec.create_time_ms);
  *job.mutable_update_time() = TimestampMs(rec.update_time_ms);
  job.set_nondeterministic(rec.nondeterministic);
  job.set_state(ApiState(info.progress.state));
  job.set_cancel_requested(info.progress.cancel_requested);
  // Only a job that has ended is FAILED (an active one is QUEUED or RUNNING): the stored error.
  if (info.progress.state == JobState::kFailed) {
    job.mutable_error()->set_code(static_cast<int>(absl::StatusCode::kInternal));
    job.mutable_error()->set_message(rec.error);
  }
  *job.mutable_progress() = ApiProgress(info.progress);
  if (info.spec) *job.mutable_spec() = std::move(*info.spec);
  return job;
}

namespace job_api {

absl::StatusOr<v1::Job> CreateJob(JobManager& jobs, const v1::CreateJobRequest& req,
                                  const std::function<bool()>& abandoned) {
  AB_RETURN_IF_ERROR(CheckRequestSizes(req, jobs.config()));
  AB_RETURN_IF_ERROR(jobs.CheckAccepting());
  AB_RETURN_IF_ERROR(ValidateRequestId(req.request_id()));
  JobSubmission sub;
  sub.request_id = req.request_id();
  AB_ASSIGN_OR_RETURN(sub.labels, EncodeLabels(req.labels()));
  sub.validate_only = req.validate_only();

  // The spec, parsed (spec_text) or as sent.
  if (req.has_spec_text()) {
    sub.field_prefix = "spec_text.";
    const std::string& text = req.spec_text().text();
    const SpecFormat format =
        req.spec_text().format() == v1::SpecText::JSON ? SpecFormat::kJson : SpecFormat::kToml;
    // File resolution off: the server opens no file a request names, whatever the spelling of
    // the key (the parser refuses every field marked (file_reference) in spec.proto).
    ParseOptions parse;
    parse.resolve_files = false;
    absl::StatusOr<v1::ExperimentSpec> parsed = ParseSpec(text, format, parse);
    if (!parsed.ok()) {
      return InRequestField(parsed.status(), sub.field_prefix,
                            parsed.status().code() == absl::StatusCode::kResourceExhausted
                                ? kReasonLimitExceeded
                                : kReasonInvalidSpec);
    }
    sub.spec = std::move(*parsed);
    AB_RETURN_IF_ERROR(CheckSpecStrings(sub.spec, sub.field_prefix));
  } else if (req.has_spec()) {
    sub.field_prefix = "spec.";
    sub.spec = req.spec();
  } else {
    return WithField(WithReason(absl::InvalidArgumentError("spec: required"), kReasonInvalidSpec),
                     "spec");
  }
  AB_ASSIGN_OR_RETURN(JobInfo job, jobs.CreateJob(sub, abandoned));
  return ApiJob(std::move(job));
}

absl::StatusOr<v1::Job> GetJob(JobManager& jobs, const std::string& name, v1::JobView view) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(name, "name"));
  AB_ASSIGN_OR_RETURN(JobInfo job, jobs.GetJob(id, /*with_spec=*/view == v1::FULL));
  return ApiJob(std::move(job));
}

absl::StatusOr<v1::ListJobsResponse> ListJobs(JobManager& jobs, const v1::ListJobsRequest& req) {
  AB_ASSIGN_OR_RETURN(const JobFilter filter, ParseJobFilter(req.filter()));
  if (req.page_size() < 0) {
    return WithField(
        WithReason(absl::InvalidArgumentError("page_size: negative"), kReasonInvalidRequest),
        "page_size");
  }
  JobQuery query;
  query.state = filter.state;
  query.label = filter.label;
  query.label_key = filter.label_key;
  query.page_size = req.page_size();
  query.page_token = req.page_token();
  // The store stops reading rows once their bytes pass the reply's budget (the spec only counts
  // when it is sent), so a page of large jobs is not read into memory only to be cut below.
  query.max_bytes = kMaxListJobsReplyBytes;
  const bool with_spec = req.view() == v1::FULL;
  query.count_spec_bytes = with_spec;
  AB_ASSIGN_OR_RETURN(const JobPage page, jobs.ListJobs(query));
  v1::ListJobsResponse resp;
  int64_t bytes = 0;
  for (size_t i = 0; i < page.jobs.size(); ++i) {
    AB_ASSIGN_OR_RETURN(JobInfo info, jobs.Describe(page.jobs[i], with_spec));
    v1::Job job = ApiJob(std::move(info));
    // The job's bytes in the reply: the message and its field tag and length (at most 6 bytes).
    const int64_t b = static_cast<int64_t>(job.ByteSizeLong()) + 6;
    if (i > 0 && bytes + b > kMaxListJobsReplyBytes) {
      resp.set_next_page_token(page.tokens_after[i - 1]);  // a short page
      return resp;
    }
    bytes += b;
    *resp.add_jobs() = std::move(job);
  }
  resp.set_next_page_token(page.next_page_token);
  return resp;
}

absl::StatusOr<v1::Job> CancelJob(JobManager& jobs, const std::string& name) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(name, "name"));
  AB_ASSIGN_OR_RETURN(JobInfo job, jobs.CancelJob(id));
  return ApiJob(std::move(job));
}

absl::Status DeleteJob(JobManager& jobs, const std::string& name) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(name, "name"));
  return jobs.DeleteJob(id);
}

absl::StatusOr<v1::Job> ResumeJob(JobManager& jobs, const std::string& name) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(name, "name"));
  AB_ASSIGN_OR_RETURN(JobInfo job, jobs.ResumeJob(id));
  return ApiJob(std::move(job));
}

absl::StatusOr<v1::Job> WaitJob(JobManager& jobs, const std::string& name, absl::Duration timeout,
                                const std::function<bool()>& abandoned) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(name, "name"));
  if (timeout < absl::ZeroDuration()) {
    return WithField(
        WithReason(absl::InvalidArgumentError("timeout: negative"), kReasonInvalidRequest),
        "timeout");
  }
  AB_ASSIGN_OR_RETURN(JobInfo job, jobs.WaitJob(id, timeout, abandoned));
  return ApiJob(std::move(job));
}

absl::Status WatchJob(JobManager& jobs, const std::string& name, const std::string& peer,
                      WatchHub::Stream* stream) {
  AB_ASSIGN_OR_RETURN(const std::string id, JobIdFromName(name, "name"));
  return jobs.WatchJob(id, peer, stream);
}

}  // namespace job_api

}  // namespace alicebench
