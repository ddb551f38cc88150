// Start-up time of a large store (issue 13: "start-up stays fast as the database grows"). Fills
// a database to --gb gibibytes of result rows (synthetic trials of tests/server/trial_testing.h,
// --checkpoints each), closes it cleanly, then times Store::Open + close:
//   clean      the default after a clean shutdown: no quick_check;
//   unclean    the default with a WAL file left behind (what kill -9 leaves): quick_check runs;
//   always     StoreOptions::QuickCheck::kAlways, what every start-up did before.
// Medians of --reps opens each, with the page cache warm (the fill just wrote the file). With
// --cold 1, and permission to write /proc/sys/vm/drop_caches, each open of `unclean` and `always`
// starts with the cache dropped (what a server restarted after a reboot sees).
//
//   startup_bench [--gb 5] [--checkpoints 1000] [--reps 5] [--cold 0] [--dir /tmp] [--keep 0]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <future>
#include <string>
#include <vector>

#include "server/store.h"
#include "tests/server/trial_testing.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

void Die(const absl::Status& s, const char* what) {
  if (s.ok()) return;
  std::fprintf(stderr, "startup_bench: %s: %s\n", what, s.ToString().c_str());
  std::exit(1);
}

uint64_t FileSize(const std::string& p) {
  std::error_code ec;
  const auto n = fs::file_size(p, ec);
  return ec ? 0 : n;
}

bool DropCaches() {
  std::ofstream f("/proc/sys/vm/drop_caches");
  if (!f) return false;
  f << "3\n";
  return static_cast<bool>(f.flush());
}

}  // namespace

int main(int argc, char** argv) {
  using namespace alicebench;
  double gb = 5;
  int checkpoints = 1000, reps = 5;
  bool cold = false, keep = false;
  std::string dir = fs::temp_directory_path().string();
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--gb")
      gb = std::atof(argv[i + 1]);
    else if (flag == "--checkpoints")
      checkpoints = std::atoi(argv[i + 1]);
    else if (flag == "--reps")
      reps = std::atoi(argv[i + 1]);
    else if (flag == "--cold")
      cold = std::atoi(argv[i + 1]) != 0;
    else if (flag == "--dir")
      dir = argv[i + 1];
    else if (flag == "--keep")
      keep = std::atoi(argv[i + 1]) != 0;
    else {
      std::fprintf(stderr, "startup_bench: unknown flag %s\n", argv[i]);
      return 2;
    }
  }
  if (!(gb > 0) || checkpoints < 1 || reps < 1) {
    std::fprintf(stderr, "startup_bench: --gb must be > 0, --checkpoints and --reps >= 1\n");
    return 2;
  }
  if (cold && !DropCaches()) {
    std::fprintf(stderr,
                 "startup_bench: --cold 1 needs write access to /proc/sys/vm/drop_caches\n");
    return 2;
  }
  std::string tmpl = (fs::path(dir) / "startup_bench.XXXXXX").string();
  if (mkdtemp(tmpl.data()) == nullptr) {
    std::perror("mkdtemp");
    return 1;
  }
  const std::string path = (fs::path(tmpl) / "bench.db").string();
  const uint64_t target = static_cast<uint64_t>(gb * double(uint64_t{1} << 30));

  // Fill: a pool of distinct trials, stored again and again under new trial indices (their
  // digests stay right: a digest covers the series, not the index; PutResults does not
  // recompute them here, the fill is not what is measured).
  constexpr int kPool = 256;
  constexpr int kBatch = 64;  // trials per PutResults, as a block of the service
  std::vector<TrialResult> pool;
  for (int t = 0; t < kPool; ++t) pool.push_back(testing::MakeTrial(0, t, checkpoints));
  const auto fill_start = Clock::now();
  int64_t stored = 0;
  {
    StoreOptions fill;
    fill.verify_digests = false;
    absl::StatusOr<std::unique_ptr<Store>> opened = Store::Open(path, fill);
    Die(opened.status(), "open");
    Store& store = **opened;
    JobRecord job;
    job.name = "startup";
    job.spec_bytes = "spec";
    absl::StatusOr<JobRecord> created = store.CreateJob(job);
    Die(created.status(), "create");
    int64_t next = 0;
    while (FileSize(path) < target) {
      std::vector<std::future<absl::Status>> pending;
      for (int b = 0; b < 16; ++b) {
        std::vector<TrialResult> batch;
        for (int i = 0; i < kBatch; ++i, ++next) {
          batch.push_back(pool[next % kPool]);
          batch.back().trial = next;
        }
        pending.push_back(store.PutResults(created->id, std::move(batch)));
      }
      for (auto& f : pending) Die(f.get(), "put");
      stored = next;
    }
  }  // closed cleanly: the WAL is checkpointed into the file and removed
  const double fill_s = Ms(Clock::now() - fill_start) / 1000;
  const uint64_t bytes = FileSize(path);
  std::printf("startup_bench: %lld trials x %d checkpoints, %.2f GiB in %s (filled in %.0f s)\n",
              static_cast<long long>(stored), checkpoints, double(bytes) / double(1 << 30),
              path.c_str(), fill_s);

  struct Case {
    const char* name;
    bool leave_wal;
    StoreOptions::QuickCheck check;
    bool expect_checked;
  };
  const Case cases[] = {
      {"clean", false, StoreOptions::QuickCheck::kAfterUncleanShutdown, false},
      {"unclean", true, StoreOptions::QuickCheck::kAfterUncleanShutdown, true},
      {"always", false, StoreOptions::QuickCheck::kAlways, true},
  };
  double clean_ms = 0;
  for (const Case& c : cases) {
    std::vector<double> t;
    for (int r = 0; r < reps; ++r) {
      if (c.leave_wal) std::ofstream(path + "-wal", std::ios::binary).close();
      if (cold && c.expect_checked) DropCaches();
      StoreOptions opts;
      opts.quick_check = c.check;
      const auto start = Clock::now();
      {
        absl::StatusOr<std::unique_ptr<Store>> s = Store::Open(path, opts);
        Die(s.status(), c.name);
        if ((*s)->QuickCheckedAtOpen() != c.expect_checked) {
          std::fprintf(stderr, "startup_bench: %s: quick_check %s\n", c.name,
                       c.expect_checked ? "did not run" : "ran");
          return 1;
        }
      }
      t.push_back(Ms(Clock::now() - start));
    }
    std::sort(t.begin(), t.end());
    const double median = t[t.size() / 2];
    if (clean_ms == 0) clean_ms = median;
    std::printf("  open+close %-8s median %10.1f ms  (min %.1f, max %.1f)  %8.0fx clean\n", c.name,
                median, t.front(), t.back(), median / clean_ms);
  }
  if (!keep) fs::remove_all(tmpl);
  return 0;
}
