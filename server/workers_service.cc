#include "server/workers_service.h"

#include <cinttypes>
#include <cstdio>
#include <string>
#include <utility>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "alicebench/v1/workers.grpc.pb.h"
#include "server/errors.h"
#include "server/job_info.h"
#include "server/trial_codec.h"

namespace alicebench {
namespace {

// worker_id and code_version are logged and compared: bounded so a hostile one is neither.
constexpr size_t kMaxWorkerIdBytes = 256;
// Lease ids repeated in one Heartbeat or Release: a worker holds at most kMaxLeaseCapacity.
constexpr int kMaxLeaseIds = kMaxLeaseCapacity;

absl::Status CheckWorkerId(const std::string& id) {
  if (id.empty() || id.size() > kMaxWorkerIdBytes) {
    return InvalidRequestField("worker_id",
                               absl::StrCat("must be 1 to ", kMaxWorkerIdBytes, " bytes"));
  }
  return absl::OkStatus();
}

absl::Status CheckLeaseIds(const google::protobuf::RepeatedPtrField<std::string>& ids) {
  if (ids.size() > kMaxLeaseIds) {
    return InvalidRequestField("lease_ids",
                               absl::StrCat(ids.size(), " ids; at most ", kMaxLeaseIds));
  }
  return absl::OkStatus();
}

class WorkersImpl final : public v1::Workers::Service {
 public:
  explicit WorkersImpl(JobManager* jobs) : jobs_(jobs) {}

  grpc::Status Lease(grpc::ServerContext*, const v1::LeaseRequest* req,
                     v1::LeaseResponse* resp) override {
    if (absl::Status s = CheckWorkerId(req->worker_id()); !s.ok()) return ToGrpcStatus(s);
    if (req->code_version().empty() || req->code_version().size() > kMaxWorkerIdBytes) {
      return ToGrpcStatus(InvalidRequestField(
          "code_version", absl::StrCat("must be 1 to ", kMaxWorkerIdBytes, " bytes")));
    }
    if (req->capacity() < 1 || req->capacity() > kMaxLeaseCapacity) {
      return ToGrpcStatus(InvalidRequestField(
          "capacity", absl::StrCat(req->capacity(), " is outside [1, ", kMaxLeaseCapacity, "]")));
    }
    absl::StatusOr<std::vector<LeasedTaskInfo>> tasks =
        jobs_->LeaseTasks(req->worker_id(), req->capacity(), req->code_version());
    if (!tasks.ok()) return ToGrpcStatus(tasks.status());
    for (const LeasedTaskInfo& t : *tasks) {
      v1::LeasedTask* out = resp->add_tasks();
      out->set_lease_id(t.lease_id);
      out->set_job(JobName(t.task.job_id));
      out->set_algorithm(t.task.algorithm);
      out->set_first_trial(t.task.first);
      out->set_trial_count(t.task.count);
      out->set_spec_hash(absl::StrFormat("%016x", t.spec_hash));
      out->set_lease_deadline_ms(t.deadline_ms);
    }
    resp->set_heartbeat_interval_ms(jobs_->heartbeat_interval_ms());
    return grpc::Status::OK;
  }

  grpc::Status Heartbeat(grpc::ServerContext*, const v1::HeartbeatRequest* req,
                         v1::HeartbeatResponse* resp) override {
    if (absl::Status s = CheckWorkerId(req->worker_id()); !s.ok()) return ToGrpcStatus(s);
    if (absl::Status s = CheckLeaseIds(req->lease_ids()); !s.ok()) return ToGrpcStatus(s);
    std::vector<std::string> lost;
    const int64_t deadline = jobs_->RenewLeases(
        req->worker_id(), {req->lease_ids().begin(), req->lease_ids().end()}, &lost);
    for (std::string& id : lost) resp->add_lost_lease_ids(std::move(id));
    resp->set_lease_deadline_ms(deadline);
    return grpc::Status::OK;
  }

  grpc::Status Complete(grpc::ServerContext*, const v1::CompleteRequest* req,
                        v1::CompleteResponse* resp) override {
    if (absl::Status s = CheckWorkerId(req->worker_id()); !s.ok()) return ToGrpcStatus(s);
    if (req->cpu_ns() < 0 || req->wall_ns() < 0) {
      return ToGrpcStatus(
          InvalidRequestField(req->cpu_ns() < 0 ? "cpu_ns" : "wall_ns", "negative"));
    }
    absl::StatusOr<bool> counted = jobs_->CompleteLease(
        req->worker_id(), req->lease_id(),
        [req](const Task& task, const Experiment& exp) {
          return VerifyRemoteResults(*req, task, exp);
        },
        req->cpu_ns(), req->wall_ns());
    if (!counted.ok()) {
      if (counted.status().code() == absl::StatusCode::kInvalidArgument) {
        std::fprintf(stderr, "alicebench-server: worker %s: results of lease %s refused: %s\n",
                     req->worker_id().c_str(), req->lease_id().c_str(),
                     std::string(counted.status().message()).c_str());
      }
      return ToGrpcStatus(counted.status());
    }
    resp->set_counted(*counted);
    return grpc::Status::OK;
  }

  grpc::Status Release(grpc::ServerContext*, const v1::ReleaseRequest* req,
                       v1::ReleaseResponse*) override {
    if (absl::Status s = CheckWorkerId(req->worker_id()); !s.ok()) return ToGrpcStatus(s);
    if (absl::Status s = CheckLeaseIds(req->lease_ids()); !s.ok()) return ToGrpcStatus(s);
    jobs_->ReleaseLeases(req->worker_id(), {req->lease_ids().begin(), req->lease_ids().end()});
    return grpc::Status::OK;
  }

  grpc::Status GetSpec(grpc::ServerContext*, const v1::GetSpecRequest* req,
                       v1::GetSpecResponse* resp) override {
    uint64_t hash = 0;
    if (req->spec_hash().size() != 16 || !absl::SimpleHexAtoi(req->spec_hash(), &hash)) {
      return ToGrpcStatus(InvalidRequestField("spec_hash", "must be 16 hex digits"));
    }
    absl::StatusOr<std::string> bytes = jobs_->SpecBytesByHash(hash);
    if (!bytes.ok()) return ToGrpcStatus(bytes.status());
    resp->set_spec(std::move(*bytes));
    return grpc::Status::OK;
  }

 private:
  JobManager* const jobs_;
};

}  // namespace

absl::StatusOr<std::vector<TrialResult>> VerifyRemoteResults(const v1::CompleteRequest& req,
                                                             const Task& task,
                                                             const Experiment& exp) {
  if (req.results_size() != task.count) {
    return InvalidRequestField(
        "results", absl::StrCat(req.results_size(), " trials; the task has ", task.count));
  }
  const size_t checkpoints = exp.checkpoints().size();
  std::vector<TrialResult> out(req.results_size());
  for (int i = 0; i < req.results_size(); ++i) {
    const v1::RemoteTrial& in = req.results(i);
    const std::string field = absl::StrCat("results[", i, "]");
    if (in.trial() != task.first + i) {
      return InvalidRequestField(
          absl::StrCat(field, ".trial"),
          absl::StrCat(in.trial(), "; the task's trial here is ", task.first + i));
    }
    TrialResult& r = out[i];
    if (absl::Status s = DecodeTrialSeries(in.series(), &r); !s.ok()) {
      return InvalidRequestField(absl::StrCat(field, ".series"), s.message());
    }
    r.algorithm = task.algorithm;
    r.trial = in.trial();
    if (r.cum_cost.size() != checkpoints) {
      return InvalidRequestField(
          absl::StrCat(field, ".series"),
          absl::StrCat(r.cum_cost.size(), " checkpoints; the job has ", checkpoints));
    }
    // Never the worker's word alone: the digest it sent must be the series' own.
    if (const uint64_t digest = ComputeDigest(r); digest != r.digest) {
      return InvalidRequestField(
          absl::StrCat(field, ".series"),
          absl::StrFormat("digest %016x does not match its series (%016x): damaged", r.digest,
                          digest));
    }
  }
  return out;
}

std::unique_ptr<grpc::Service> MakeWorkersService(JobManager* jobs) {
  return std::make_unique<WorkersImpl>(jobs);
}

}  // namespace alicebench
