#include "client/run_command.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <mutex>
#include <string>

#include "client/exit_codes.h"
#include "client/figure.h"
#include "client/local_report.h"
#include "client/progress.h"
#include "client/report.h"
#include "client/service_commands.h"
#include "client/service_run.h"
#include "server/report_info.h"
#include "worker/experiment/experiment.h"
#include "worker/model/spec_io.h"
#include "worker/model/sweep.h"
#include "worker/runner/runner.h"

namespace alicebench {
namespace {

struct RunFlags {
  std::string spec;
  int64_t trials = 0;   // 0: the spec's
  int64_t horizon = 0;  // 0: the spec's
  int threads = 0;      // 0: every core
  std::string out;      // empty: no files
  int64_t dump_trial = -1;
  bool log_x = false;
  bool quiet = false;
  // Through the service (client/service_run.h): a running server, or one started in this
  // process on a loopback port with `db`. --local runs the engine directly instead.
  std::string server;
  std::string db;
  bool local = false;
};

int Fail(const std::string& what) {
  std::cerr << "alicebench run: " << what << "\n";
  return kExitInput;
}

int Run(const RunFlags& f) {
  const auto t0 = std::chrono::steady_clock::now();
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpecFile(f.spec);
  if (!spec.ok()) return Fail(std::string(spec.status().message()));  // names the file
  if (f.trials > 0) spec->set_trials(f.trials);
  if (f.horizon > 0) spec->set_horizon(f.horizon);
  // Sweeps become labelled entries here, as on the server: both paths run the expanded spec.
  absl::StatusOr<SweepExpansion> swept = ExpandSweeps(*spec);
  if (!swept.ok()) return Fail(f.spec + ": " + std::string(swept.status().message()));
  *spec = std::move(swept->spec);
  absl::StatusOr<std::shared_ptr<const Experiment>> exp =
      swept->Attribute(Experiment::Create(*spec));
  if (!exp.ok()) return Fail(f.spec + ": " + std::string(exp.status().message()));
  const Experiment& e = **exp;
  // Checked before the run, not after minutes of it.
  if (f.dump_trial >= e.trials())
    return Fail("--dump-trial: trial " + std::to_string(f.dump_trial) + " out of range [0, " +
                std::to_string(e.trials()) + ")");

  std::vector<TrialResult> results;
  std::unique_ptr<ServiceRun> service;
  if (f.local) {
    ProgressPrinter printer("trials");
    std::mutex mu;
    RunOptions opts;
    opts.threads = f.threads;
    if (!f.quiet) {
      opts.progress = [&](const Progress& p) {
        std::lock_guard<std::mutex> lock(mu);
        printer.Update(p.done, p.total);
      };
    }
    results = RunExperiment(e, opts);
    const int64_t n = static_cast<int64_t>(results.size());
    if (!f.quiet) printer.Finish(n, n);
  } else {
    ServiceRunOptions so;
    so.server = f.server;
    so.db = f.db;
    so.threads = f.threads;
    so.quiet = f.quiet;
    absl::StatusOr<std::unique_ptr<ServiceRun>> r = ServiceRun::Start(*spec, so);
    if (!r.ok()) return ReportRpcError("run", r.status());
    service = std::move(*r);
  }
  // The same report either way: the server fills ReportInfo from the job's experiment and its
  // GetCurves runs ComputeCurves on the stored trials, as FillReportInfo and
  // ComputeReportCurves do here on the trials just run.
  v1::ReportInfo info;
  if (service) {
    absl::StatusOr<v1::ReportInfo> r = service->Report();
    if (!r.ok()) return ReportRpcError("run", r.status());
    info = *std::move(r);
  } else {
    FillReportInfo(e, &info);
  }
  auto report_curves =
      [&](const std::vector<v1::Metric>& ms,
          const std::vector<int64_t>& at) -> absl::StatusOr<std::vector<v1::GetCurvesResponse>> {
    if (service) return service->Curves(ms, at);
    return ComputeReportCurves(e, results, ms, at);
  };
  const size_t trials_run = service ? static_cast<size_t>(service->trials_done()) : results.size();

  const std::vector<v1::Metric> metrics = ReportMetrics(info);
  absl::StatusOr<std::vector<v1::GetCurvesResponse>> table =
      report_curves(metrics, SummarySteps(info));
  if (!table.ok()) return Fail(std::string(table.status().message()));
  PrintSummaryTable(std::cout, info, *table);
  std::cout.flush();

  if (!f.out.empty() || f.dump_trial >= 0) {
    const std::filesystem::path dir = f.out.empty() ? "." : f.out;
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    if (ec) return Fail("--out " + dir.string() + ": " + ec.message());
    if (!f.out.empty()) {
      absl::StatusOr<std::vector<v1::GetCurvesResponse>> curves = report_curves(metrics, {});
      if (!curves.ok()) return Fail(std::string(curves.status().message()));
      std::ofstream csv(dir / "curves.csv");
      if (absl::Status st = WriteCurvesCsv(csv, info, *curves); !st.ok() || !csv)
        return Fail((dir / "curves.csv").string() + ": could not write");
      std::ofstream json(dir / "curves.json");
      if (absl::Status st = WriteCurvesJson(json, info, *curves); !st.ok() || !json)
        return Fail((dir / "curves.json").string() + ": could not write");
      FigureOptions fig;
      fig.output = (dir / "figure.png").string();
      fig.log_x = f.log_x;
      if (absl::Status st = RenderFigure(info, *curves, fig); !st.ok())
        return Fail("figure: " + std::string(st.message()));
      std::cerr << "wrote " << (dir / "curves.csv").string() << ", "
                << (dir / "curves.json").string() << ", " << fig.output << "\n";
    }
    if (f.dump_trial >= 0) {
      for (int a = 0; a < static_cast<int>(e.algorithms().size()); ++a) {
        std::vector<StepRecord> steps;
        Controller::DesignLog designs;
        RunTrial(e, a, f.dump_trial, &steps, &designs);
        const std::string stem =
            "trial_" + std::to_string(f.dump_trial) + "_" + e.algorithms()[a].label;
        const std::filesystem::path p = dir / (stem + ".csv");
        std::ofstream os(p);
        WriteTrialCsv(os, steps);
        if (!os) return Fail(p.string() + ": could not write");
        std::cerr << "wrote " << p.string() << "\n";
        if (!designs.columns.empty()) {
          // Every design of the trial with its solver status (sls_fir, sls_cl).
          const std::filesystem::path dp = dir / (stem + "_designs.csv");
          std::ofstream ds(dp);
          WriteDesignLogCsv(ds, designs);
          if (!ds) return Fail(dp.string() + ": could not write");
          std::cerr << "wrote " << dp.string() << "\n";
        }
      }
    }
  }
  const double secs =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!f.quiet)
    std::fprintf(stderr, "%zu trials x %lld steps in %.3f s\n", trials_run,
                 static_cast<long long>(e.horizon()), secs);
  return kExitOk;
}

}  // namespace

void RegisterRunCommand(CLI::App& app, int* exit_code) {
  auto flags = std::make_shared<RunFlags>();
  CLI::App* run = app.add_subcommand("run", "Run an experiment on this machine and report it");
  run->add_option("spec", flags->spec, "Experiment spec (.toml or .json)")->required();
  run->add_option("--trials", flags->trials, "Override the number of trials")
      ->check(CLI::PositiveNumber);
  run->add_option("--horizon", flags->horizon, "Override the horizon T")
      ->check(CLI::PositiveNumber);
  run->add_option("--threads", flags->threads, "Worker threads (default: every core)")
      ->check(CLI::NonNegativeNumber);
  run->add_option("--out", flags->out,
                  "Write curves.csv, curves.json and figure.png (median, quartile band) here");
  run->add_option("--dump-trial", flags->dump_trial,
                  "Write trial I's per-step record (t, x, u, w, cost, comparator cost) as CSV")
      ->check(CLI::NonNegativeNumber);
  run->add_flag("--logx", flags->log_x, "Logarithmic time axis in the figure");
  run->add_flag("-q,--quiet", flags->quiet, "No progress on stderr");
  CLI::Option* server =
      run->add_option("--server", flags->server,
                      "Run on this server (HOST:PORT); default: one started in this process");
  CLI::Option* db = run->add_option("--db", flags->db,
                                    "Database of the in-process server (default $ALICEBENCH_DB "
                                    "or ~/.local/share/alicebench/alicebench.db)");
  CLI::Option* local =
      run->add_flag("--local", flags->local, "Run the engine directly, without the service");
  // Each names a different place for the run: two at once would silently ignore one.
  server->excludes(db);
  local->excludes(server);
  local->excludes(db);
  run->callback([flags, exit_code] { *exit_code = Run(*flags); });
}

}  // namespace alicebench
