// The CPU the store spends on a job's results, per stored MB and per trial, split by phase, on
// the real series of a preset (the engine runs it once; the store phases are then repeated on
// those results). Each repetition, on the calling thread (ThreadCpuNs, worker/common/clock.h):
//   encode  EncodeTrialSeries of every result, its comparator apart (what PutResults does on
//           its caller's thread);
//   digest  ComputeDigest of every result (PutResults' verify_digests check);
// and on a fresh store file, the job's results put as JobManager::RunTask puts them (one
// PutResultsAsync per task: 16 trials of one algorithm; at most --in-flight (4) calls waiting
// for their commit, as a few trial threads keep it; 0: every call at once, as the first version
// of this bench did), then Flush, twice per repetition in
// alternating order: with DigestCheck::kVerify (results from elsewhere) and kTrusted (what
// RunTask passes, its RunBlock having computed the digests):
//   caller  the calling thread's CPU inside those calls (encode, digest, validation, and the
//           page faults of the fresh memory the queued blobs take);
//   writer  the rest of the process's CPU over the same window: the writer thread's SQLite
//           inserts and commits, the checkpointer and the completion thread.
// Medians over the repetitions; every figure of a line comes from the same repetitions, so
// compare within a run (the build machine is shared: other builds change its speed by 1.5x).
//
//   storage_cost_bench [--spec FILE] [--algorithms LABEL,LABEL] [--trials N] [--reps R]
//                      [--threads N] [--in-flight BLOCKS] [--dir DIR]
#include <time.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <future>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "bench/bench_util.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "server/store.h"
#include "server/trial_codec.h"
#include "worker/common/clock.h"
#include "worker/common/status_macros.h"
#include "worker/experiment/experiment.h"
#include "worker/model/spec_io.h"
#include "worker/runner/runner.h"
#include "worker/solvers/sdp.h"

namespace {

namespace fs = std::filesystem;

int64_t ProcessCpuNs() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

using alicebench::bench::Median;

int Fail(const std::string& what) {
  std::fprintf(stderr, "storage_cost_bench: %s\n", what.c_str());
  return 1;
}

// The block size of the server's tasks (RunOptions::block_size, JobManager's default).
constexpr int64_t kTaskTrials = 16;

}  // namespace

int main(int argc, char** argv) {
  alicebench::LimitBlasToOneThread();
  using namespace alicebench;
  std::string spec_path = std::string(ALICEBENCH_SOURCE_DIR) + "/experiments/alice_exp1.toml";
  std::string keep = "alice,optimal";
  std::string dir = fs::temp_directory_path().string();
  int64_t trials = 0;
  int reps = 7, threads = 0, in_flight = 4;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--spec")
      spec_path = argv[i + 1];
    else if (a == "--algorithms")
      keep = argv[i + 1];
    else if (a == "--trials")
      trials = std::atoll(argv[i + 1]);
    else if (a == "--reps")
      reps = std::atoi(argv[i + 1]);
    else if (a == "--threads")
      threads = std::atoi(argv[i + 1]);
    else if (a == "--in-flight")
      in_flight = std::max(0, std::atoi(argv[i + 1]));
    else if (a == "--dir")
      dir = argv[i + 1];
    else
      return Fail("unknown flag " + a);
  }
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecFile(spec_path);
  if (!spec.ok()) return Fail(std::string(spec.status().message()));
  if (trials > 0) spec->set_trials(trials);
  if (!keep.empty() && keep != "all") {
    const std::vector<std::string> labels = absl::StrSplit(keep, ',');
    google::protobuf::RepeatedPtrField<v1::AlgorithmSpec> kept;
    for (const auto& a : spec->algorithms()) {
      if (std::find(labels.begin(), labels.end(), a.label()) != labels.end()) *kept.Add() = a;
    }
    *spec->mutable_algorithms() = kept;
  }
  absl::StatusOr<std::shared_ptr<const Experiment>> exp = Experiment::Create(*spec);
  if (!exp.ok()) return Fail(std::string(exp.status().message()));
  const Experiment& e = **exp;
  RunOptions run;
  run.threads = threads;
  const std::vector<TrialResult> results = RunExperiment(e, run);
  const int algorithms = static_cast<int>(e.algorithms().size());
  std::printf("%s (%s): %lld trials x %d algorithms x %zu checkpoints, %d reps, %d in flight\n",
              spec_path.c_str(), keep.c_str(), static_cast<long long>(e.trials()), algorithms,
              e.checkpoints().size(), reps, in_flight);

  std::string tmpl = (fs::path(dir) / "storage_cost_bench.XXXXXX").string();
  if (mkdtemp(tmpl.data()) == nullptr) return Fail("mkdtemp");
  // Task order: block b of every algorithm side by side, as the job manager queues them. The
  // blocks are sliced once, outside the windows (RunTask hands over its own vector).
  std::vector<std::vector<TrialResult>> blocks;
  for (int64_t first = 0; first < e.trials(); first += kTaskTrials) {
    for (int a = 0; a < algorithms; ++a) {
      const auto begin = results.begin() + a * e.trials() + first;
      blocks.emplace_back(begin, begin + std::min(kTaskTrials, e.trials() - first));
    }
  }
  struct Window {
    std::vector<double> caller_ms, writer_ms;
  };
  int64_t stored_bytes = 0;
  // One store phase on a fresh file: every block put, then Flush.
  auto store_phase = [&](DigestCheck check, const std::string& path, Window* w) -> absl::Status {
    AB_ASSIGN_OR_RETURN(std::unique_ptr<Store> store, Store::Open(path));
    JobRecord job;
    job.name = "storage_cost_bench";
    AB_ASSIGN_OR_RETURN(const JobRecord created, store->CreateJob(job));
    std::vector<std::future<absl::Status>> pending;
    const int64_t p0 = ProcessCpuNs();
    const int64_t c0 = ThreadCpuNs();
    for (size_t i = 0; i < blocks.size(); ++i) {
      // At most `in_flight` blocks queued, as trial threads that each wait for nothing but
      // produce a block every few milliseconds keep it (a burst of every block at once would
      // be a job computed in no time, all of its blobs in fresh memory).
      if (in_flight > 0 && i >= static_cast<size_t>(in_flight)) {
        AB_RETURN_IF_ERROR(pending[i - in_flight].get());
      }
      auto done = std::make_shared<std::promise<absl::Status>>();
      pending.push_back(done->get_future());
      store->PutResultsAsync(
          created.id, blocks[i], [done](absl::Status s) { done->set_value(std::move(s)); }, check);
    }
    const size_t waited = in_flight > 0 && pending.size() >= static_cast<size_t>(in_flight)
                              ? pending.size() - in_flight
                              : 0;
    for (size_t i = waited; i < pending.size(); ++i) {
      AB_RETURN_IF_ERROR(pending[i].get());
    }
    const int64_t caller_ns = ThreadCpuNs() - c0;
    AB_RETURN_IF_ERROR(store->Flush());
    const int64_t process_ns = ProcessCpuNs() - p0;
    w->caller_ms.push_back(1e-6 * static_cast<double>(caller_ns));
    w->writer_ms.push_back(1e-6 * static_cast<double>(process_ns - (ThreadCpuNs() - c0)));
    AB_ASSIGN_OR_RETURN(stored_bytes, store->JobBytes(created.id));
    store.reset();
    fs::remove(path);
    return absl::OkStatus();
  };
  std::vector<double> encode_ms, digest_ms;
  Window verified, trusted;
  for (int rep = 0; rep < reps; ++rep) {
    int64_t t0 = ThreadCpuNs();
    size_t blob_bytes = 0;
    std::string comparator;
    for (const TrialResult& r : results) {
      absl::StatusOr<std::string> blob = EncodeTrialSeries(r, &comparator);
      if (!blob.ok()) return Fail(std::string(blob.status().message()));
      blob_bytes += blob->size();
    }
    encode_ms.push_back(1e-6 * static_cast<double>(ThreadCpuNs() - t0));
    t0 = ThreadCpuNs();
    uint64_t mismatches = 0;
    for (const TrialResult& r : results) mismatches += ComputeDigest(r) != r.digest ? 1 : 0;
    digest_ms.push_back(1e-6 * static_cast<double>(ThreadCpuNs() - t0));
    if (mismatches != 0 || blob_bytes == 0) return Fail("engine results do not verify");
    // The two store phases alternate which goes first.
    for (int k = 0; k < 2; ++k) {
      const bool verify = (k + rep) % 2 == 0;
      const std::string path =
          (fs::path(tmpl) / absl::StrCat("rep", rep, verify ? "v" : "t", ".db")).string();
      absl::Status s = store_phase(verify ? DigestCheck::kVerify : DigestCheck::kTrusted, path,
                                   verify ? &verified : &trusted);
      if (!s.ok()) return Fail(std::string(s.message()));
    }
  }
  fs::remove_all(tmpl);

  const double mb = 1e-6 * static_cast<double>(stored_bytes);
  const double n_results = static_cast<double>(results.size());
  const double n_trials = static_cast<double>(e.trials());
  std::printf("stored: %.2f MB for %zu results (JobBytes: blobs and rows)\n", mb, results.size());
  auto line = [&](const char* what, const std::vector<double>& ms) {
    const double m = Median(ms);
    std::printf("  %-40s %7.1f ms CPU  %5.2f ms/MB  %6.1f us/result  %6.1f us/trial\n", what, m,
                m / mb, 1e3 * m / n_results, 1e3 * m / n_trials);
  };
  line("encode (codec alone)", encode_ms);
  line("digest verify (ComputeDigest)", digest_ms);
  for (const auto& [name, w] :
       {std::pair<const char*, const Window*>{"verified", &verified}, {"trusted", &trusted}}) {
    std::vector<double> total(w->caller_ms.size());
    for (size_t i = 0; i < total.size(); ++i) total[i] = w->caller_ms[i] + w->writer_ms[i];
    line(absl::StrCat(name, ": PutResults, caller thread").c_str(), w->caller_ms);
    line(absl::StrCat(name, ": SQLite insert + commit, writer").c_str(), w->writer_ms);
    line(absl::StrCat(name, ": storage total").c_str(), total);
  }
  return 0;
}
