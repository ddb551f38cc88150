// Store throughput: write and read back 500 trials x 1000 checkpoints x 2 algorithms (a paper
// preset's size), the size GetCurves must answer in < 100 ms. Prints bytes per
// trial-checkpoint, the database size, and medians of the load paths next to references
// measured in the same run (decoding the same blobs from memory, and copying their bytes), so a
// slow machine shows as a slow reference rather than a slow store.
//
//   store_bench [--trials 500] [--checkpoints 1000] [--algorithms 2] [--reps 5] [--dir /tmp]
//               [--keep 1]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <future>
#include <string>
#include <vector>

#include "server/store.h"
#include "server/trial_codec.h"
#include "tests/server/trial_testing.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

template <typename F>
double MedianMs(int reps, F&& f) {
  std::vector<double> t;
  for (int i = 0; i < reps; ++i) {
    const auto start = Clock::now();
    f();
    t.push_back(Ms(Clock::now() - start));
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

void Die(const absl::Status& s, const char* what) {
  if (s.ok()) return;
  std::fprintf(stderr, "store_bench: %s: %s\n", what, s.ToString().c_str());
  std::exit(1);
}

uint64_t FileSize(const std::string& p) {
  std::error_code ec;
  const auto n = fs::file_size(p, ec);
  return ec ? 0 : n;
}

}  // namespace

int main(int argc, char** argv) {
  using namespace alicebench;
  int trials = 500, checkpoints = 1000, algorithms = 2, reps = 5;
  bool keep = false;  // --keep 1: leave the database for inspection
  std::string dir = fs::temp_directory_path().string();
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--trials") trials = std::atoi(argv[i + 1]);
    else if (flag == "--checkpoints") checkpoints = std::atoi(argv[i + 1]);
    else if (flag == "--algorithms") algorithms = std::atoi(argv[i + 1]);
    else if (flag == "--reps") reps = std::atoi(argv[i + 1]);
    else if (flag == "--dir") dir = argv[i + 1];
    else if (flag == "--keep") keep = std::atoi(argv[i + 1]) != 0;
    else {
      std::fprintf(stderr, "store_bench: unknown flag %s\n", argv[i]);
      return 2;
    }
  }
  std::string tmpl = (fs::path(dir) / "store_bench.XXXXXX").string();
  if (mkdtemp(tmpl.data()) == nullptr) {
    std::perror("mkdtemp");
    return 1;
  }
  const std::string path = (fs::path(tmpl) / "bench.db").string();
  const int64_t total = int64_t{trials} * algorithms;
  std::printf("store_bench: %d trials x %d checkpoints x %d algorithms (%lld trials) in %s\n",
              trials, checkpoints, algorithms, static_cast<long long>(total), path.c_str());

  std::vector<TrialResult> results;
  results.reserve(total);
  for (int a = 0; a < algorithms; ++a)
    for (int t = 0; t < trials; ++t) {
      // One trial in 50 diverges half-way, as failed trials do in real jobs.
      results.push_back(t % 50 == 49 ? testing::MakeDivergedTrial(a, t, checkpoints, checkpoints / 2)
                                     : testing::MakeTrial(a, t, checkpoints));
    }

  // Codec alone.
  std::vector<std::string> blobs(results.size());
  const double encode_ms = MedianMs(reps, [&] {
    for (size_t i = 0; i < results.size(); ++i) blobs[i] = *EncodeTrialSeries(results[i]);
  });
  uint64_t blob_bytes = 0;
  for (const std::string& b : blobs) blob_bytes += b.size();
  const double trial_checkpoints = static_cast<double>(total) * checkpoints;
  std::vector<TrialResult> decoded(results.size());
  const double decode_ms = MedianMs(reps, [&] {
    for (size_t i = 0; i < blobs.size(); ++i) Die(DecodeTrialSeries(blobs[i], &decoded[i]), "decode");
  });
  std::string sink(blob_bytes, '\0');
  const double memcpy_ms = MedianMs(reps, [&] {
    size_t at = 0;
    for (const std::string& b : blobs) {
      std::memcpy(sink.data() + at, b.data(), b.size());
      at += b.size();
    }
  });

  absl::StatusOr<std::unique_ptr<Store>> opened = Store::Open(path);
  Die(opened.status(), "open");
  Store& store = **opened;
  JobRecord job;
  job.name = "bench";
  job.spec_bytes = "spec";
  job.trials_total = total;
  absl::StatusOr<JobRecord> created = store.CreateJob(job);
  Die(created.status(), "create");
  const std::string id = created->id;

  // Write as the service does: one PutResults per finished block of 50 trials, many in flight.
  constexpr int kBlock = 50;
  const auto write_start = Clock::now();
  std::vector<std::future<absl::Status>> pending;
  for (size_t i = 0; i < results.size(); i += kBlock) {
    const size_t end = std::min(results.size(), i + kBlock);
    pending.push_back(store.PutResults(
        id, std::vector<TrialResult>(results.begin() + static_cast<std::ptrdiff_t>(i),
                                     results.begin() + static_cast<std::ptrdiff_t>(end))));
  }
  for (auto& f : pending) Die(f.get(), "put");
  const double write_ms = Ms(Clock::now() - write_start);
  const uint64_t db_bytes = FileSize(path) + FileSize(path + "-wal");

  // Reads. The first full load also checks the round trip.
  absl::StatusOr<std::vector<TrialResult>> all = store.LoadResults(id);
  Die(all.status(), "load");
  if (all->size() != results.size()) {
    std::fprintf(stderr, "store_bench: loaded %zu of %zu\n", all->size(), results.size());
    return 1;
  }
  for (size_t i = 0; i < results.size(); ++i) {
    const std::string diff = testing::BitDiff((*all)[i], results[i]);
    if (!diff.empty()) {
      std::fprintf(stderr, "store_bench: trial %zu differs: %s\n", i, diff.c_str());
      return 1;
    }
  }
  all->clear();
  const double load_ms = MedianMs(reps, [&] { Die(store.LoadResults(id).status(), "load"); });
  const double load_alg_ms = MedianMs(reps, [&] { Die(store.LoadResults(id, 0).status(), "load"); });
  // What a regret curve needs: the two cumulative costs of every trial.
  const double load_costs_ms = MedianMs(reps, [&] {
    Die(store.LoadResults(id, -1, kFieldCumCost | kFieldCumComparatorCost).status(), "load");
  });
  const double decode_costs_ms = MedianMs(reps, [&] {
    for (size_t i = 0; i < blobs.size(); ++i)
      Die(DecodeTrialSeries(blobs[i], &decoded[i], kFieldCumCost | kFieldCumComparatorCost),
          "decode");
  });
  const double list_ms =
      MedianMs(reps, [&] { Die(store.ListTrials(id, -1, 1000, "").status(), "list"); });
  const double done_ms = MedianMs(reps, [&] { Die(store.DoneTrials(id, 0).status(), "done"); });
  // A second store without mmap on the same file: what memory-mapping buys.
  double load_nommap_ms = 0.0;
  {
    StoreOptions opts;
    opts.mmap_size = 0;
    opts.read_connections = 1;
    absl::StatusOr<std::unique_ptr<Store>> plain = Store::Open(path, opts);
    Die(plain.status(), "open without mmap");
    load_nommap_ms = MedianMs(reps, [&] { Die((*plain)->LoadResults(id).status(), "load"); });
  }
  const double backup_ms = MedianMs(1, [&] { Die(store.Backup(path + ".backup"), "backup"); });
  const double check_ms = MedianMs(1, [&] { Die(store.Check().status(), "check"); });

  std::printf("blob bytes per trial-checkpoint     %8.2f  (%llu bytes; raw doubles alone: 40)\n",
              blob_bytes / trial_checkpoints, static_cast<unsigned long long>(blob_bytes));
  std::printf("database bytes per trial-checkpoint %8.2f  (%.1f MB file + WAL, open)\n",
              db_bytes / trial_checkpoints, db_bytes / 1e6);
  std::printf("encode, codec only          %9.1f ms  (%.1f us per trial)\n", encode_ms,
              1e3 * encode_ms / total);
  std::printf("write, PutResults blocks of %d %8.1f ms  (%.0f trials/s, %.0f MB/s)\n", kBlock,
              write_ms, total / (write_ms / 1e3), blob_bytes / 1e3 / write_ms);
  std::printf("reference: memcpy of the blobs  %9.1f ms\n", memcpy_ms);
  std::printf("reference: decode from memory   %9.1f ms\n", decode_ms);
  std::printf("LoadResults(job), all trials    %9.1f ms  median of %d; %.2fx decode-only, "
              "%.2fx memcpy\n",
              load_ms, reps, load_ms / decode_ms, load_ms / memcpy_ms);
  std::printf("LoadResults(job) without mmap   %9.1f ms  (%.2fx with mmap)\n", load_nommap_ms,
              load_nommap_ms / load_ms);
  std::printf("LoadResults(job, algorithm)     %9.1f ms\n", load_alg_ms);
  std::printf("reference: decode 2 cost series %9.1f ms\n", decode_costs_ms);
  std::printf("LoadResults(job, -1, 2 costs)   %9.1f ms  (%.2fx its decode-only)\n", load_costs_ms,
              load_costs_ms / decode_costs_ms);
  std::printf("ListTrials(page of 1000)        %9.1f ms\n", list_ms);
  std::printf("DoneTrials(job, algorithm)      %9.1f ms\n", done_ms);
  std::printf("Backup                          %9.1f ms\n", backup_ms);
  std::printf("Check (integrity_check)         %9.1f ms\n", check_ms);

  opened->reset();  // checkpoints the WAL into the file and removes it
  const uint64_t closed_bytes = FileSize(path);
  std::printf("database file after close           %8.2f bytes per trial-checkpoint (%.1f MB; "
              "%.1f%% over the blobs)\n",
              closed_bytes / trial_checkpoints, closed_bytes / 1e6,
              100.0 * (static_cast<double>(closed_bytes) / blob_bytes - 1.0));
  if (keep) {
    std::printf("kept %s\n", path.c_str());
  } else {
    std::error_code ec;
    fs::remove_all(tmpl, ec);
  }
  return 0;
}
