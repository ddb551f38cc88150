#include "client/regress_commands.h"

#include <cstdlib>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/time.h"
#include "alicebench/v1/job_state.h"
#include "alicebench/v1/regress.pb.h"
#include "client/command_common.h"
#include "client/exit_codes.h"
#include "client/regress_report.h"
#include "client/regress_slot.h"
#include "client/suite_file.h"
#include "google/protobuf/util/time_util.h"

namespace alicebench {
namespace {

// CreateSuite validates every spec of the suite on the server, as CreateJob validates one.
constexpr double kSuiteAddDeadlineSeconds = 120.0;

// The service commands' --server and --deadline (client/command_common.h), and -o.
struct RegressCommon : Common {
  std::string output = "table";
};

// --fail-on (client/regress_report.h's ParseFailOn).
constexpr char kFailOnHelp[] =
    "Comma list of worse, slower, unknown, environment, nondeterminism: the cells that make the "
    "exit code 4 (5 for unknown and environment)";

void AddRegressCommon(CLI::App* cmd, RegressCommon* c) {
  AddCommon(cmd, c);
  cmd->add_option("-o,--output", c->output, "table or json")
      ->check(CLI::IsMember({"table", "json"}));
}

std::string Time(const google::protobuf::Timestamp& t) {
  return google::protobuf::util::TimeUtil::ToString(t);
}

std::string Num(double v) { return absl::StrFormat("%.6g", v); }

const std::string& StateName(v1::Job::State s) { return v1::Job::State_Name(s); }

void PrintRun(const v1::Run& r) {
  std::cout << r.name() << "  " << StateName(r.state()) << "  suite " << r.suite() << "  slot "
            << r.slot() << "\n";
  std::cout << "code " << r.code_version() << "  platform " << r.platform_digest() << "  created "
            << Time(r.create_time()) << "\n";
  std::cout << absl::StrFormat("%-20s %-26s %s\n", "SPEC", "JOB", "STATE");
  for (const v1::RunJob& j : r.jobs()) {
    std::cout << absl::StrFormat("%-20s %-26s %s\n", j.spec(), j.job().empty() ? "-" : j.job(),
                                 j.job().empty() ? "NOT_CREATED" : StateName(j.state()));
  }
  for (const v1::Blessing& b : r.blessings()) {
    std::cout << "blessed " << Time(b.bless_time()) << " by " << b.who() << ": " << b.reason()
              << "\n";
  }
}

// ---- regress suite ---------------------------------------------------------------------------

struct SuiteFlags {
  RegressCommon common;
  std::string file;
  std::string name;
};

int SuiteAdd(const SuiteFlags& f, const SpecFileReader& read_spec) {
  absl::StatusOr<v1::Suite> suite = ParseSuiteFile(f.file, read_spec);
  if (!suite.ok()) return InputError("regress suite add", std::string(suite.status().message()));
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("regress suite add", std::string(client.status().message()));
  v1::CreateSuiteRequest req;
  *req.mutable_suite() = std::move(*suite);
  absl::StatusOr<v1::Suite> r = (*client)->CreateSuite(req);
  if (!r.ok()) return ReportRpcError("regress suite add", r.status());
  if (f.common.output == "json") {
    std::cout << Json(*r) << "\n";
  } else {
    std::cout << r->name() << "  digest " << r->digest() << "  " << r->specs_size() << " specs  "
              << r->cells_size() << " cells\n";
  }
  return kExitOk;
}

int SuiteList(const SuiteFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("regress suite list", std::string(client.status().message()));
  v1::ListSuitesRequest req;
  v1::ListSuitesResponse all;
  for (;;) {
    absl::StatusOr<v1::ListSuitesResponse> page = (*client)->ListSuites(req);
    if (!page.ok()) return ReportRpcError("regress suite list", page.status());
    for (const v1::Suite& s : page->suites()) *all.add_suites() = s;
    if (page->next_page_token().empty()) break;
    req.set_page_token(page->next_page_token());
  }
  if (f.common.output == "json") {
    std::cout << Json(all) << "\n";
    return kExitOk;
  }
  std::cout << absl::StrFormat("%-24s %5s %5s  %-16s  %-24s %s\n", "NAME", "SPECS", "CELLS",
                               "DIGEST", "CREATED", "BASELINE");
  for (const v1::Suite& s : all.suites()) {
    std::cout << absl::StrFormat("%-24s %5d %5d  %-16s  %-24s %s\n", s.name(), s.specs_size(),
                                 s.cells_size(), s.digest(), Time(s.create_time()),
                                 s.baseline().empty() ? "-" : s.baseline());
  }
  return kExitOk;
}

int SuiteShow(const SuiteFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("regress suite show", std::string(client.status().message()));
  absl::StatusOr<v1::Suite> s = (*client)->GetSuite(f.name);
  if (!s.ok()) return ReportRpcError("regress suite show", s.status());
  if (f.common.output == "json") {
    std::cout << Json(*s) << "\n";
    return kExitOk;
  }
  std::cout << s->name() << "  digest " << s->digest() << "  created " << Time(s->create_time())
            << "\n";
  if (!s->description().empty()) std::cout << s->description() << "\n";
  std::cout << "baseline " << (s->baseline().empty() ? "none" : s->baseline())
            << "  reference arms " << absl::StrJoin(s->reference_arms(), ",") << "\n\n";
  std::cout << absl::StrFormat("%-20s %-16s %8s %8s\n", "SPEC", "SPEC_HASH", "TRIALS", "HORIZON");
  for (const v1::SuiteSpec& spec : s->specs()) {
    std::cout << absl::StrFormat("%-20s %-16s %8d %8d\n", spec.name(), spec.spec_hash(),
                                 spec.spec().trials(), spec.spec().horizon());
  }
  std::cout << "\n" << absl::StrFormat("%-48s %8s %8s\n", "CELL", "DELTA", "ALPHA");
  for (const v1::Cell& c : s->cells()) {
    std::cout << absl::StrFormat("%-48s %8s %8s\n", c.key(), Num(c.delta()), Num(c.alpha()));
  }
  return kExitOk;
}

// ---- regress compare / report ------------------------------------------------------------------

// What `regress compare`, `regress report` and `regress run --fail-on` share: the baseline, the
// bootstrap, the gate and where the report goes.
struct ReportFlags {
  std::string baseline;
  std::string baseline_version;
  std::string fail_on = kDefaultFailOn;
  std::string out;
  int resamples = 0;
  uint64_t seed = 0;
};

void AddReportFlags(CLI::App* cmd, ReportFlags* f) {
  CLI::Option* baseline = cmd->add_option("--baseline", f->baseline,
                                          "runs/ID or ID (default: the suite's latest "
                                          "blessed run)");
  cmd->add_option("--baseline-version", f->baseline_version,
                  "A pinned code version as the baseline: its latest blessed run, else its "
                  "latest succeeded one")
      ->excludes(baseline);
  cmd->add_option("--resamples", f->resamples, "Bootstrap resamples per cell (default 2000)")
      ->check(CLI::Range(1, 100000));
  cmd->add_option("--seed", f->seed, "Bootstrap seed (default 1)");
  cmd->add_option("--out", f->out, "Write the report to FILE instead of stdout");
}

// The report in `output`'s format to stdout or to f.out; the exit code of the gate, or
// kExitInput when the file cannot be written.
int EmitReport(const std::string& cmd, const ReportFlags& f, ReportFormat format,
               const FailOn& gate, const v1::CompareRunsResponse& r, const v1::Run& run) {
  const std::string text = RenderReport(r, run, format);
  if (f.out.empty()) {
    std::cout << text;
    std::cout.flush();
  } else {
    std::ofstream file(f.out, std::ios::binary | std::ios::trunc);
    file << text;
    file.close();
    if (!file) return InputError(cmd, absl::StrCat("--out: ", f.out, ": cannot be written"));
  }
  return ReportExitCode(r, gate);
}

// CompareRuns of `run` with f's baseline, then GetRun for the report's header.
int CompareAndReport(const std::string& cmd, ServiceClient& client, const std::string& run,
                     const ReportFlags& f, ReportFormat format, const FailOn& gate) {
  v1::CompareRunsRequest req;
  req.set_run(run);
  req.set_baseline(f.baseline);
  req.set_baseline_code_version(f.baseline_version);
  req.set_resamples(f.resamples);
  req.set_bootstrap_seed(f.seed);
  absl::StatusOr<v1::CompareRunsResponse> r = client.CompareRuns(req);
  if (!r.ok()) return ReportRpcError(cmd, r.status());
  absl::StatusOr<v1::Run> candidate = client.GetRun(r->run());
  if (!candidate.ok()) return ReportRpcError(cmd, candidate.status());
  return EmitReport(cmd, f, format, gate, *r, *candidate);
}

struct CompareFlags {
  RegressCommon common;
  ReportFlags report;
  std::string run;
};

int Compare(const std::string& cmd, const CompareFlags& f) {
  absl::StatusOr<FailOn> gate = ParseFailOn(f.report.fail_on);
  if (!gate.ok()) return InputError(cmd, std::string(gate.status().message()));
  absl::StatusOr<ReportFormat> format = ParseReportFormat(f.common.output);
  if (!format.ok()) return InputError(cmd, std::string(format.status().message()));
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError(cmd, std::string(client.status().message()));
  return CompareAndReport(cmd, **client, f.run, f.report, *format, *gate);
}

// ---- regress run / runs / get ------------------------------------------------------------------

struct RunFlags {
  RegressCommon common;
  ReportFlags report;    // used with --fail-on
  bool fail_on = false;  // --fail-on was given
  std::string suite;
  std::string slot;
  std::string run;
  bool watch = false;
  bool quiet = false;
  int page_size = 0;
  std::string page_token;
  bool all = false;
};

// Each job of the run watched to its end in turn (progress on stderr unless `quiet`), then the
// run as it ended.
absl::StatusOr<v1::Run> WaitForRun(ServiceClient& client, const v1::Run& run, bool quiet) {
  for (const v1::RunJob& j : run.jobs()) {
    if (!quiet) std::cerr << j.spec() << " (" << j.job() << ")\n";
    absl::StatusOr<v1::JobProgress> last = WatchWithProgress(client, j.job(), quiet);
    if (!last.ok()) return last.status();
  }
  return client.GetRun(run.name());
}

// `--fail-on`: the ended run against its baseline. With no baseline given and none blessed yet
// (a suite's first run) nothing can be judged: every cell counts as UNKNOWN, so the exit code is
// kExitRegressUnknown when the list flags unknown, else kExitOk.
int GateRun(ServiceClient& client, const v1::Run& run, const RunFlags& f, ReportFormat format,
            const FailOn& gate) {
  if (f.report.baseline.empty() && f.report.baseline_version.empty()) {
    absl::StatusOr<v1::Suite> suite = client.GetSuite(run.suite());
    if (!suite.ok()) return ReportRpcError("regress run", suite.status());
    if (suite->baseline().empty()) {
      std::cerr << "alicebench regress run: " << run.suite()
                << " has no blessed run yet: nothing to compare " << run.name()
                << " with (bless one: regress bless " << run.name() << " --reason ...)\n";
      return gate.unknown ? kExitRegressUnknown : kExitOk;
    }
  }
  return CompareAndReport("regress run", client, run.name(), f.report, format, gate);
}

int RunStart(const RunFlags& f) {
  FailOn gate;
  if (f.fail_on) {
    absl::StatusOr<FailOn> parsed = ParseFailOn(f.report.fail_on);
    if (!parsed.ok()) return InputError("regress run", std::string(parsed.status().message()));
    gate = *parsed;
  }
  absl::StatusOr<ReportFormat> format = ParseReportFormat(f.common.output);
  if (!format.ok()) return InputError("regress run", std::string(format.status().message()));
  if (!f.fail_on && (*format == ReportFormat::kMarkdown || *format == ReportFormat::kJunit)) {
    return InputError("regress run", absl::StrCat("-o ", f.common.output,
                                                  ": a report format, only with --fail-on"));
  }
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("regress run", std::string(client.status().message()));
  v1::StartRunRequest req;
  req.set_suite(f.suite);
  if (!f.slot.empty()) {
    absl::StatusOr<std::string> slot = ResolveSlot(f.slot, absl::Now());  // @daily etc.
    if (!slot.ok()) return InputError("regress run", std::string(slot.status().message()));
    req.set_slot(*slot);
  }
  absl::StatusOr<v1::Run> run = (*client)->StartRun(req);
  if (!run.ok()) return ReportRpcError("regress run", run.status());
  if (f.watch || f.fail_on) {
    // --fail-on waits too, quietly unless --watch is given.
    run = WaitForRun(**client, *run, f.quiet || !f.watch);
    if (!run.ok()) return ReportRpcError("regress run", run.status());
  }
  if (f.fail_on) {
    // stdout is the report; the run's name and state go to stderr.
    std::cerr << run->name() << ": " << StateName(run->state()) << "\n";
    if (run->state() != v1::Job::SUCCEEDED) return kExitJobUnsuccessful;
    return GateRun(**client, *run, f, *format, gate);
  }
  if (f.common.output == "json") {
    std::cout << Json(*run) << "\n";
  } else {
    PrintRun(*run);
  }
  if (f.watch && run->state() != v1::Job::SUCCEEDED) return kExitJobUnsuccessful;
  return kExitOk;
}

int RunGet(const RunFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("regress get", std::string(client.status().message()));
  absl::StatusOr<v1::Run> run = (*client)->GetRun(f.run);
  if (!run.ok()) return ReportRpcError("regress get", run.status());
  if (f.common.output == "json") {
    std::cout << Json(*run) << "\n";
  } else {
    PrintRun(*run);
  }
  return kExitOk;
}

int RunList(const RunFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("regress runs", std::string(client.status().message()));
  v1::ListRunsRequest req;
  req.set_suite(f.suite);
  req.set_page_size(f.page_size);
  req.set_page_token(f.page_token);
  v1::ListRunsResponse all;
  for (;;) {
    absl::StatusOr<v1::ListRunsResponse> page = (*client)->ListRuns(req);
    if (!page.ok()) return ReportRpcError("regress runs", page.status());
    for (const v1::Run& r : page->runs()) *all.add_runs() = r;
    all.set_next_page_token(page->next_page_token());
    if (!f.all || page->next_page_token().empty()) break;
    req.set_page_token(page->next_page_token());
  }
  if (f.common.output == "json") {
    std::cout << Json(all) << "\n";
  } else {
    std::cout << absl::StrFormat("%-26s %-10s %-16s %-28s %-24s %s\n", "NAME", "STATE", "SUITE",
                                 "SLOT", "CREATED", "BLESSED");
    for (const v1::Run& r : all.runs()) {
      std::cout << absl::StrFormat("%-26s %-10s %-16s %-28s %-24s %s\n", r.name(),
                                   StateName(r.state()), r.suite(), r.slot(), Time(r.create_time()),
                                   r.blessings().empty() ? "" : "yes");
    }
  }
  if (!all.next_page_token().empty()) {
    std::cerr << "more runs: --page-token " << all.next_page_token() << "\n";
  }
  return kExitOk;
}

// ---- regress bless / history ---------------------------------------------------------------

struct BlessFlags {
  RegressCommon common;
  std::string run;
  std::string reason;
  std::string who;
};

int Bless(const BlessFlags& f) {
  std::string who = f.who;
  if (who.empty()) {
    const char* user = std::getenv("USER");
    if (user != nullptr) who = user;
  }
  if (who.empty()) return InputError("regress bless", "--who: required when $USER is not set");
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("regress bless", std::string(client.status().message()));
  v1::BlessRunRequest req;
  req.set_name(f.run);
  req.set_reason(f.reason);
  req.set_who(who);
  absl::StatusOr<v1::Blessing> b = (*client)->BlessRun(req);
  if (!b.ok()) return ReportRpcError("regress bless", b.status());
  if (f.common.output == "json") {
    std::cout << Json(*b) << "\n";
  } else {
    std::cout << b->run() << " blessed by " << b->who() << " at " << Time(b->bless_time()) << "\n";
  }
  return kExitOk;
}

struct HistoryFlags {
  RegressCommon common;
  std::string suite;
  std::string cell;
  int max_runs = 0;
};

int History(const HistoryFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("regress history", std::string(client.status().message()));
  v1::GetCellHistoryRequest req;
  req.set_suite(f.suite);
  req.set_cell(f.cell);
  req.set_max_runs(f.max_runs);
  absl::StatusOr<v1::GetCellHistoryResponse> h = (*client)->GetCellHistory(req);
  if (!h.ok()) return ReportRpcError("regress history", h.status());
  if (f.common.output == "json") {
    std::cout << Json(*h) << "\n";
    return kExitOk;
  }
  std::cout << h->suite() << "  " << h->cell().key() << "\n";
  // LEVEL: "^" on the first run of a new level (worker/regress/changepoint.h) of the median
  // ("m") or of the speed ratio ("s").
  std::cout << absl::StrFormat("%-26s %-28s %-24s %6s %12s %25s %8s %-5s %-7s %s\n", "RUN", "SLOT",
                               "CREATED", "TRIALS", "MEDIAN", "MEDIAN_CI", "SPEED", "LEVEL",
                               "BLESSED", "CODE_VERSION");
  for (const v1::CellHistoryPoint& p : h->points()) {
    const std::string level =
        absl::StrCat(p.median_level_change() ? "^m" : "", p.speed_level_change() ? "^s" : "");
    std::cout << absl::StrFormat(
        "%-26s %-28s %-24s %6d %12s %25s %8s %-5s %-7s %s\n", p.run(), p.slot(),
        Time(p.create_time()), p.trials(), Num(p.median()),
        absl::StrCat("[", Num(p.median_lo()), ", ", Num(p.median_hi()), "]"),
        p.speed_ratio() > 0 ? absl::StrFormat("%.3f", p.speed_ratio()) : "-", level,
        p.blessed() ? "yes" : "", p.code_version());
  }
  return kExitOk;
}

}  // namespace

void RegisterRegressCommands(CLI::App& app, int* exit_code, SpecFileReader read_spec) {
  CLI::App* regress =
      app.add_subcommand("regress", "Regression suites: register, run on a slot, bless, history");
  regress->require_subcommand(1);
  {
    CLI::App* suite = regress->add_subcommand("suite", "Register, list or show suites");
    suite->require_subcommand(1);
    {
      auto f = std::make_shared<SuiteFlags>();
      f->common.deadline = kSuiteAddDeadlineSeconds;
      CLI::App* cmd = suite->add_subcommand("add", "Register a suite file (docs/regress.md)");
      cmd->add_option("file", f->file, "Suite file (.toml)")->required();
      AddRegressCommon(cmd, &f->common);
      cmd->callback([f, exit_code, read_spec] { *exit_code = SuiteAdd(*f, read_spec); });
    }
    {
      auto f = std::make_shared<SuiteFlags>();
      CLI::App* cmd = suite->add_subcommand("list", "Registered suites");
      AddRegressCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = SuiteList(*f); });
    }
    {
      auto f = std::make_shared<SuiteFlags>();
      CLI::App* cmd = suite->add_subcommand("show", "A suite's specs, cells and baseline");
      cmd->add_option("name", f->name, "suites/NAME or NAME")->required();
      AddRegressCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = SuiteShow(*f); });
    }
  }
  for (const char* name : {"compare", "report"}) {
    auto f = std::make_shared<CompareFlags>();
    CLI::App* cmd = regress->add_subcommand(
        name,
        "Every cell of a run against a baseline (default: the suite's latest blessed run), as a "
        "table, Markdown, JSON or JUnit XML; exit 4 when --fail-on flags a WORSE, SLOWER or "
        "NONDETERMINISM cell, else 5 when it flags an UNKNOWN or ENVIRONMENT_CHANGED one");
    cmd->add_option("run", f->run, "runs/ID or ID")->required();
    AddReportFlags(cmd, &f->report);
    cmd->add_option("--fail-on", f->report.fail_on,
                    absl::StrCat(kFailOnHelp, " (default ", kDefaultFailOn, ")"));
    AddCommon(cmd, &f->common);
    cmd->add_option("-o,--output", f->common.output, "table, md, json or junit")
        ->check(CLI::IsMember({"table", "md", "json", "junit"}));
    cmd->callback(
        [f, exit_code, name] { *exit_code = Compare(absl::StrCat("regress ", name), *f); });
  }
  {
    auto f = std::make_shared<RunFlags>();
    CLI::App* cmd = regress->add_subcommand(
        "run", "Start a run of a suite (one job per spec); the same slot returns the same run");
    cmd->add_option("--suite", f->suite, "suites/NAME or NAME")->required();
    cmd->add_option("--slot", f->slot,
                    "Schedule slot, the run's idempotency key: an ID, or @hourly, @daily, @weekly, "
                    "@monthly for the UTC slot that contains now (default: a new one)");
    cmd->add_flag("--watch", f->watch, "Watch every job to its end; exit 3 unless all succeed");
    cmd->add_flag("-q,--quiet", f->quiet, "No progress on stderr");
    CLI::Option* fail_on = cmd->add_option(
        "--fail-on", f->report.fail_on,
        absl::StrCat("Wait for the run, compare it with its baseline and exit as `regress "
                     "compare` (stdout is the report). ",
                     kFailOnHelp));
    AddReportFlags(cmd, &f->report);
    for (const char* name :
         {"--baseline", "--baseline-version", "--resamples", "--seed", "--out"}) {
      cmd->get_option(name)->needs(fail_on);  // they only shape the comparison
    }
    AddCommon(cmd, &f->common);
    cmd->add_option("-o,--output", f->common.output,
                    "table or json; md and junit too with --fail-on (the report's format)")
        ->check(CLI::IsMember({"table", "md", "json", "junit"}));
    cmd->callback([f, exit_code, fail_on] {
      f->fail_on = fail_on->count() > 0;
      *exit_code = RunStart(*f);
    });
  }
  {
    auto f = std::make_shared<RunFlags>();
    CLI::App* cmd = regress->add_subcommand("runs", "Runs, newest first");
    cmd->add_option("--suite", f->suite, "Only this suite's runs");
    cmd->add_option("--page-size", f->page_size, "Runs per page")->check(CLI::NonNegativeNumber);
    cmd->add_option("--page-token", f->page_token, "From a previous page");
    cmd->add_flag("--all", f->all, "Follow every page");
    AddRegressCommon(cmd, &f->common);
    cmd->callback([f, exit_code] { *exit_code = RunList(*f); });
  }
  {
    auto f = std::make_shared<RunFlags>();
    CLI::App* cmd = regress->add_subcommand("get", "One run with its jobs and blessings");
    cmd->add_option("run", f->run, "runs/ID or ID")->required();
    AddRegressCommon(cmd, &f->common);
    cmd->callback([f, exit_code] { *exit_code = RunGet(*f); });
  }
  {
    auto f = std::make_shared<BlessFlags>();
    CLI::App* cmd = regress->add_subcommand(
        "bless", "Make a succeeded run its suite's baseline (logged with who, when and why)");
    cmd->add_option("run", f->run, "runs/ID or ID")->required();
    cmd->add_option("--reason", f->reason, "Why this run is the new baseline")->required();
    cmd->add_option("--who", f->who, "Who blesses it (default $USER)");
    AddRegressCommon(cmd, &f->common);
    cmd->callback([f, exit_code] { *exit_code = Bless(*f); });
  }
  {
    auto f = std::make_shared<HistoryFlags>();
    CLI::App* cmd = regress->add_subcommand("history", "A cell's median over the suite's runs");
    cmd->add_option("--suite", f->suite, "suites/NAME or NAME")->required();
    cmd->add_option("--cell", f->cell, "SPEC/ALGORITHM/METRIC@STEP (regress suite show lists them)")
        ->required();
    cmd->add_option("--max-runs", f->max_runs, "The newest this many runs (default 100)")
        ->check(CLI::NonNegativeNumber);
    AddRegressCommon(cmd, &f->common);
    cmd->callback([f, exit_code] { *exit_code = History(*f); });
  }
}

}  // namespace alicebench
