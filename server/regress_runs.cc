#include "server/regress_runs.h"

#include <algorithm>
#include <utility>

#include "absl/strings/str_cat.h"
#include "server/fingerprint.h"
#include "worker/common/status_macros.h"

namespace alicebench {

JobState RunState(const std::vector<RunJobInfo>& jobs) {
  bool cancelled = false, started = false, all_succeeded = !jobs.empty();
  for (const RunJobInfo& j : jobs) {
    if (!j.job_id.empty() && !j.state) return JobState::kFailed;  // gone
    if (j.state == JobState::kFailed) return JobState::kFailed;
    cancelled = cancelled || j.state == JobState::kCancelled;
    started = started || (j.state && *j.state != JobState::kQueued);
    all_succeeded = all_succeeded && j.state == JobState::kSucceeded;
  }
  if (cancelled) return JobState::kCancelled;
  if (all_succeeded) return JobState::kSucceeded;
  return started ? JobState::kRunning : JobState::kQueued;
}

absl::StatusOr<RunInfo> RegressRuns::StartRun(const std::string& suite_name,
                                              const std::string& slot) {
  AB_ASSIGN_OR_RETURN(const SuiteRecord suite, store_->GetSuite(suite_name));
  AB_RETURN_IF_ERROR(jobs_->CheckAccepting());
  RunRecord row;
  row.id = NewRunId();
  row.suite = suite.name;
  row.slot = slot.empty() ? absl::StrCat("manual-", row.id) : slot;
  row.code_version = CodeVersion();
  row.platform = ThisPlatform().values;
  row.platform_digest = ThisPlatform().digest;
  AB_ASSIGN_OR_RETURN(const RunRecord run, store_->CreateRun(row));
  for (size_t i = 0; i < suite.specs.size(); ++i) {
    if (i < run.job_ids.size() && !run.job_ids[i].empty()) continue;
    JobSubmission sub;
    if (!sub.spec.ParseFromString(suite.specs[i].spec_bytes)) {
      return absl::DataLossError(absl::StrCat("suite ", suite.name, " spec ", suite.specs[i].name,
                                              ": stored spec does not parse"));
    }
    sub.field_prefix = absl::StrCat("suite.specs[", i, "].spec.");
    sub.request_id = absl::StrCat(run.id, ".", i);
    sub.labels = {absl::StrCat("run=", run.id), absl::StrCat("slot=", run.slot),
                  absl::StrCat("spec=", suite.specs[i].name), absl::StrCat("suite=", suite.name)};
    std::sort(sub.labels.begin(), sub.labels.end());
    AB_ASSIGN_OR_RETURN(const JobInfo job, jobs_->CreateJob(sub));
    AB_RETURN_IF_ERROR(store_->SetRunJob(run.id, static_cast<int>(i), job.record.id).status());
  }
  return GetRun(run.id);
}

absl::StatusOr<RunInfo> RegressRuns::GetRun(const std::string& id) {
  RunInfo info;
  AB_ASSIGN_OR_RETURN(info.record, store_->GetRun(id));
  AB_ASSIGN_OR_RETURN(const SuiteRecord suite, store_->GetSuite(info.record.suite));
  for (size_t i = 0; i < suite.specs.size(); ++i) {
    RunJobInfo j;
    j.spec = suite.specs[i].name;
    if (i < info.record.job_ids.size()) j.job_id = info.record.job_ids[i];
    if (!j.job_id.empty()) {
      absl::StatusOr<JobState> state = jobs_->StateOf(j.job_id);
      if (state.ok()) {
        j.state = *state;
      } else if (state.status().code() != absl::StatusCode::kNotFound) {
        return state.status();
      }
    }
    info.jobs.push_back(std::move(j));
  }
  info.state = RunState(info.jobs);
  AB_ASSIGN_OR_RETURN(info.blessings, store_->Blessings(id));
  return info;
}

}  // namespace alicebench
