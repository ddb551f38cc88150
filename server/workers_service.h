// The Workers service (proto/alicebench/v1/workers.proto, docs/scale-out.md): the RPC front of
// JobManager's leases for remote workers (alicebench-worker, server/workers_agent.h). It checks
// requests and, above all, the results a worker sends: every trial is decoded from the store's
// exact encoding and its digest recomputed, so a damaged or forged series is refused (and its
// task run elsewhere) whatever digest the worker claims.
#ifndef ALICEBENCH_SERVER_WORKERS_SERVICE_H_
#define ALICEBENCH_SERVER_WORKERS_SERVICE_H_

#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "alicebench/v1/workers.pb.h"
#include "grpcpp/grpcpp.h"
#include "server/job_manager.h"
#include "server/task_queue.h"
#include "worker/experiment/experiment.h"
#include "worker/model/trial.h"

namespace alicebench {

// The most tasks one Lease hands out (a worker asks for as many as it has threads).
inline constexpr int kMaxLeaseCapacity = 1024;

// The results of `task` from a CompleteRequest: exactly its trials, in order, each decoded
// (DataLoss in the blob is InvalidArgument here) with its digest recomputed and its checkpoint
// count the experiment's. InvalidArgument naming the field (results[i].series, ...) otherwise.
absl::StatusOr<std::vector<TrialResult>> VerifyRemoteResults(const v1::CompleteRequest& req,
                                                             const Task& task,
                                                             const Experiment& exp);

std::unique_ptr<grpc::Service> MakeWorkersService(JobManager* jobs);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_WORKERS_SERVICE_H_
