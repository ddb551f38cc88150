// The `alicebench` binary's service commands against a server on loopback with a real SQLite
// file: what goes to stdout, to stderr, and the documented exit codes (docs/cli.md). And
// `alicebench run` through the in-process server prints exactly what the engine alone prints.
#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "server/server.h"
#include "tests/e2e/e2e_util.h"

#ifndef ALICEBENCH_CLI_BIN
#error "ALICEBENCH_CLI_BIN must name the alicebench binary"
#endif

namespace alicebench {
namespace {

using testing::ReadFile;
using testing::SmallSpecToml;
using testing::TempDir;

struct Result {
  int code = -1;
  std::string out, err;
};

class CliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.db = dir_.File("cli.db");
    c.threads = 2;
    absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = std::move(*s);
    spec_ = dir_.File("spec.toml");
    std::ofstream(spec_) << SmallSpecToml(12, 60);
  }

  // Runs `alicebench ARGS` with --server appended unless `no_server`.
  Result Cli(const std::string& args, bool no_server = false) {
    const std::string out = dir_.File("stdout.txt"), err = dir_.File("stderr.txt");
    const std::string cmd =
        absl::StrCat("env -u ALICEBENCH_SERVER -u ALICEBENCH_DB ", ALICEBENCH_CLI_BIN, " ", args,
                     no_server ? "" : absl::StrCat(" --server ", server_->address()), " >", out,
                     " 2>", err);
    const int rc = std::system(cmd.c_str());
    Result r;
    r.code = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
    r.out = ReadFile(out);
    r.err = ReadFile(err);
    return r;
  }

  TempDir dir_;
  std::unique_ptr<ServiceServer> server_;
  std::string spec_;
};

// A grid's labels hold a comma; the trials CSV quotes them, so every row still has ten fields.
TEST_F(CliTest, TrialsCsvQuotesTheLabelsOfAGrid) {
  const std::string swept = dir_.File("swept.toml");
  std::ofstream(swept) << SmallSpecToml(3, 20) << R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
values = [1.2, 1.5]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.lambda"
values = [0.001, 0.01]
)";
  Result r = Cli(absl::StrCat("submit ", swept, " --watch"));
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string job(absl::StripAsciiWhitespace(r.out));
  r = Cli(absl::StrCat("trials ", job, " -o csv"));
  ASSERT_EQ(r.code, 0) << r.err;
  const std::vector<std::string> lines = absl::StrSplit(r.out, '\n', absl::SkipEmpty());
  ASSERT_EQ(lines.size(), 1u + 5 * 3) << r.out;  // 4 points + optimal, 3 trials each
  int quoted = 0;
  for (size_t i = 1; i < lines.size(); ++i) {
    std::string rest = lines[i];
    if (absl::StartsWith(rest, "\"alice[gamma=")) {
      ++quoted;
      const size_t close = rest.find("\",", 1);
      ASSERT_NE(close, std::string::npos) << rest;
      rest = rest.substr(close + 1);
    }
    EXPECT_EQ(std::count(rest.begin(), rest.end(), ','), 9) << lines[i];
  }
  EXPECT_EQ(quoted, 4 * 3) << r.out;
}

// `regress run --slot @daily` resolves to today's UTC date on the client: two triggers of the day
// get the same run, and an unknown @ form is refused naming --slot.
TEST_F(CliTest, RegressRunResolvesAnAtDailySlotToTheUtcDay) {
  const std::string suite = dir_.File("suite.toml");
  std::ofstream(suite) << R"(name = "slots"
[[specs]]
file = "spec.toml"
[[cells]]
spec = "spec"
algorithm = "alice"
metric = "regret_path"
)";
  Result r = Cli(absl::StrCat("regress suite add ", suite));
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string day_before = absl::FormatTime("%Y-%m-%d", absl::Now(), absl::UTCTimeZone());
  r = Cli("regress run --suite slots --slot @daily -q -o json");
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json first = nlohmann::json::parse(r.out);
  r = Cli("regress run --suite slots --slot @daily -q -o json");
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json second = nlohmann::json::parse(r.out);
  const std::string day_after = absl::FormatTime("%Y-%m-%d", absl::Now(), absl::UTCTimeZone());
  EXPECT_EQ(first["name"], second["name"]);
  const std::string slot = first["slot"].get<std::string>();
  EXPECT_TRUE(slot == day_before || slot == day_after) << slot;  // a run across midnight
  EXPECT_EQ(second["slot"], first["slot"]);

  r = Cli("regress run --suite slots --slot @yearly");
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "--slot")) << r.err;
}

// `regress compare`: exit 0 when every cell is SAME (the same suite run twice, against the blessed
// run by default), and 4 or 5 as the verdicts say when a candidate's alice has another lambda.
TEST_F(CliTest, RegressCompareExitCodesFollowTheVerdicts) {
  const std::string changed_spec = dir_.File("lambda.toml");
  std::string text = SmallSpecToml(12, 60);
  const std::string table = "[algorithms.alice]\n";
  ASSERT_NE(text.find(table), std::string::npos);
  text.replace(text.find(table), table.size(), table + "lambda = 0.0011\n");
  std::ofstream(changed_spec) << text;
  for (const auto& [name, file] :
       {std::pair{"cmp", "spec.toml"}, std::pair{"cmpl", "lambda.toml"}}) {
    const std::string suite = dir_.File(absl::StrCat(name, ".toml"));
    std::ofstream(suite) << "name = \"" << name << "\"\n[[specs]]\nname = \"spec\"\nfile = \""
                         << file << "\"\n[[cells]]\nspec = \"spec\"\nalgorithm = \"alice\"\n"
                         << "metric = \"regret_path\"\n[[cells]]\nspec = \"spec\"\n"
                         << "algorithm = \"optimal\"\nmetric = \"cum_cost\"\n";
    Result r = Cli(absl::StrCat("regress suite add ", suite));
    ASSERT_EQ(r.code, 0) << r.err;
  }
  auto run = [&](const std::string& suite, const std::string& slot) {
    Result r =
        Cli(absl::StrCat("regress run --suite ", suite, " --slot ", slot, " --watch -q -o json"));
    EXPECT_EQ(r.code, 0) << r.err;
    return r.code == 0 ? nlohmann::json::parse(r.out)["name"].get<std::string>() : std::string();
  };
  const std::string one = run("cmp", "one"), two = run("cmp", "two"), cand = run("cmpl", "one");
  ASSERT_FALSE(one.empty() || two.empty() || cand.empty());

  Result r = Cli(absl::StrCat("regress compare ", two));
  EXPECT_EQ(r.code, 2) << r.err;  // nothing blessed: FAILED_PRECONDITION naming baseline
  EXPECT_TRUE(absl::StrContains(r.err, "baseline")) << r.err;
  r = Cli(absl::StrCat("regress bless ", one, " --reason first --who cli-test"));
  ASSERT_EQ(r.code, 0) << r.err;
  r = Cli(absl::StrCat("regress compare ", two));
  EXPECT_EQ(r.code, 0) << r.out << r.err;
  EXPECT_TRUE(absl::StrContains(r.out, "SAME")) << r.out;

  r = Cli(absl::StrCat("regress compare ", cand, " --baseline ", one, " -o json"));
  const nlohmann::json cells = nlohmann::json::parse(r.out)["cells"];
  ASSERT_EQ(cells.size(), 2u) << r.out;
  int expected = 0;
  for (const nlohmann::json& c : cells) {
    const std::string v = c["verdict"].get<std::string>();
    if (v == "WORSE" || v == "NONDETERMINISM") expected = 4;
    if (expected == 0 && (v == "UNKNOWN" || v == "ENVIRONMENT_CHANGED")) expected = 5;
  }
  EXPECT_NE(cells[0]["verdict"], "SAME") << r.out;  // alice's lambda changed
  EXPECT_EQ(cells[1]["verdict"], "SAME") << r.out;  // the reference arm did not
  EXPECT_EQ(r.code, expected) << r.out;
  r = Cli(absl::StrCat("regress compare ", cand, " --baseline ", one));
  EXPECT_EQ(r.code, expected) << r.out;
  EXPECT_TRUE(absl::StrContains(r.out, "first difference: trial ")) << r.out;
}

TEST_F(CliTest, SubmitWatchAndQueryCommands) {
  Result r = Cli(absl::StrCat("submit ", spec_, " --watch --label team=cli"));
  ASSERT_EQ(r.code, 0) << r.err;
  // stdout: the job name only (scripts capture it); progress went to stderr.
  const std::string job(absl::StripAsciiWhitespace(r.out));
  EXPECT_TRUE(absl::StartsWith(job, "jobs/job-")) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1);
  EXPECT_TRUE(absl::StrContains(r.err, "SUCCEEDED")) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "trials")) << r.err;

  r = Cli("jobs list -o json");
  ASSERT_EQ(r.code, 0) << r.err;
  nlohmann::json list = nlohmann::json::parse(r.out);
  ASSERT_EQ(list["jobs"].size(), 1u);
  EXPECT_EQ(list["jobs"][0]["name"], job);
  EXPECT_EQ(list["jobs"][0]["state"], "SUCCEEDED");
  EXPECT_EQ(list["jobs"][0]["labels"]["team"], "cli");
  r = Cli("jobs list --label team=cli --state SUCCEEDED");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(absl::StrContains(r.out, job)) << r.out;
  r = Cli("jobs list --label team=other");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_FALSE(absl::StrContains(r.out, job)) << r.out;

  r = Cli(absl::StrCat("jobs get ", job));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(absl::StrContains(r.out, "state:         SUCCEEDED")) << r.out;
  EXPECT_TRUE(absl::StrContains(r.out, "24/24 trials")) << r.out;
  r = Cli(absl::StrCat("jobs get ", job, " --spec -o json"));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(nlohmann::json::parse(r.out)["spec"]["trials"], "12");  // int64 is a JSON string

  r = Cli(absl::StrCat("jobs watch ", job));  // already finished: one line, exit 0
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(absl::StrContains(r.out, "SUCCEEDED 24/24")) << r.out;
  r = Cli(absl::StrCat("jobs wait ", job, " --timeout 5"));
  EXPECT_EQ(r.code, 0) << r.err;

  // Curves: CSV has a header and one row per (algorithm, step); JSON parses; the table names
  // the convention and the contract.
  r = Cli(absl::StrCat("curves ", job, " -o csv --quantiles 0.1,0.5,0.9 --at 10,60"));
  ASSERT_EQ(r.code, 0) << r.err;
  std::vector<std::string> lines = absl::StrSplit(r.out, '\n', absl::SkipEmpty());
  ASSERT_EQ(lines.size(), 1u + 2 * 2) << r.out;
  EXPECT_TRUE(absl::StartsWith(lines[0], "algorithm,metric,step")) << lines[0];
  r = Cli(absl::StrCat("curves ", job, " -o json --metric state_norm2"));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(nlohmann::json::accept(r.out)) << r.out;
  r = Cli(absl::StrCat("curves ", job));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(absl::StrContains(r.out, "ALICE cost")) << r.out;
  EXPECT_TRUE(absl::StrContains(r.out, "ORACLE")) << r.out;

  r = Cli(absl::StrCat("compare ", job, " alice optimal -o json"));
  ASSERT_EQ(r.code, 0) << r.err;
  nlohmann::json cmp = nlohmann::json::parse(r.out);
  EXPECT_EQ(cmp["pairs"], "12");
  EXPECT_TRUE(cmp.contains("p_value"));

  r = Cli(absl::StrCat("trials ", job, " -o csv --page-size 5"));
  ASSERT_EQ(r.code, 0) << r.err;
  lines = absl::StrSplit(r.out, '\n', absl::SkipEmpty());
  EXPECT_EQ(lines.size(), 1u + 24) << "header + every trial, across pages";

  // Admin.
  r = Cli("admin backup copy.db");  // into the server's backup directory
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(std::filesystem::exists(dir_.File("backups/copy.db"))) << r.out;
  r = Cli(absl::StrCat("admin backup ", dir_.File("elsewhere.db")));  // a path is refused
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "destination")) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir_.File("elsewhere.db")));
  r = Cli("admin check");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(absl::StartsWith(r.out, "ok")) << r.out;

  // A figure (gnuplot from Debian).
  if (std::system("command -v gnuplot >/dev/null 2>&1") == 0) {
    r = Cli(absl::StrCat("plot ", job, " -o ", dir_.File("fig.svg"), " --logx --logy --band 0.1,0.9"));
    ASSERT_EQ(r.code, 0) << r.err;
    const std::string svg = ReadFile(dir_.File("fig.svg"));
    EXPECT_TRUE(absl::StrContains(svg, "<svg")) << "not an SVG";
    EXPECT_TRUE(absl::StrContains(svg, job)) << "the title names the job";
    // --logy acts per panel: ||x|| (all > 0) gets a log axis; the script is not patched
    // after the fact (one figure, no second gnuplot run and its log file).
    const std::string gp = ReadFile(dir_.File("fig.gp"));
    EXPECT_TRUE(absl::StrContains(gp, "set logscale y")) << gp;
    EXPECT_FALSE(std::filesystem::exists(dir_.File("fig.gnuplot.log")));
    // With ||x||_2 as the chosen metric it is drawn once, not in two identical panels.
    r = Cli(absl::StrCat("plot ", job, " -o ", dir_.File("xfig.svg"), " --metric state_norm2"));
    ASSERT_EQ(r.code, 0) << r.err;
    EXPECT_FALSE(absl::StrContains(ReadFile(dir_.File("xfig.gp")), "multiplot"));
  }
}

TEST_F(CliTest, JobsDeleteResumeAndHasLabel) {
  Result r = Cli(absl::StrCat("submit ", spec_, " --watch -q --label suite=a"));
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string job(absl::StripAsciiWhitespace(r.out));
  r = Cli(absl::StrCat("submit ", spec_, " --watch -q --label other=b"));
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string other(absl::StripAsciiWhitespace(r.out));
  r = Cli("jobs list --has-label suite -o json");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(absl::StrContains(r.out, job)) << r.out;
  EXPECT_FALSE(absl::StrContains(r.out, other)) << r.out;
  // A succeeded job does not resume; it is deleted, then gone.
  r = Cli(absl::StrCat("jobs resume ", job));
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "FAILED_PRECONDITION")) << r.err;
  r = Cli(absl::StrCat("jobs delete ", job));
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_EQ(r.out, absl::StrCat(job, " deleted\n"));
  r = Cli(absl::StrCat("jobs get ", job));
  EXPECT_EQ(r.code, 2) << r.out;
  EXPECT_TRUE(absl::StrContains(r.err, "NOT_FOUND")) << r.err;
  r = Cli(absl::StrCat("jobs delete ", job));
  EXPECT_EQ(r.code, 2) << r.err;
  r = Cli("jobs list -o json");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_FALSE(absl::StrContains(r.out, job)) << r.out;
  EXPECT_TRUE(absl::StrContains(r.out, other)) << r.out;
}

TEST_F(CliTest, ExitCodesAndErrors) {
  // 2: an RPC error, with the code and the reason on stderr.
  Result r = Cli("jobs get jobs/job-0000000000000000");
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(absl::StrContains(r.err, "NOT_FOUND")) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "JOB_NOT_FOUND")) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  r = Cli("curves jobs/job-0000000000000000");
  EXPECT_EQ(r.code, 2);
  // A server that is not there: UNAVAILABLE within the deadline.
  r = Cli("jobs list --server 127.0.0.1:1 --deadline 2", /*no_server=*/true);
  EXPECT_EQ(r.code, 2);
  EXPECT_TRUE(absl::StrContains(r.err, "UNAVAILABLE") ||
              absl::StrContains(r.err, "DEADLINE_EXCEEDED"))
      << r.err;
  // 1: a bad local file or flag.
  std::ofstream(dir_.File("bad.toml")) << "horizon = [\n";
  r = Cli(absl::StrCat("submit ", dir_.File("bad.toml")));
  EXPECT_EQ(r.code, 1);
  r = Cli("submit /nonexistent.toml");
  EXPECT_EQ(r.code, 1);
  r = Cli("curves jobs/x --metric nonsense");
  EXPECT_EQ(r.code, 1);
  r = Cli("jobs list", /*no_server=*/true);  // no --server and no ALICEBENCH_SERVER
  EXPECT_EQ(r.code, 1) << r.err;
  // 3: a watched job that ends CANCELLED.
  std::ofstream(dir_.File("long.toml")) << SmallSpecToml(20000, 300);
  r = Cli(absl::StrCat("submit ", dir_.File("long.toml")));
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string job(absl::StripAsciiWhitespace(r.out));
  Result cancel = Cli(absl::StrCat("jobs cancel ", job));
  EXPECT_EQ(cancel.code, 0) << cancel.err;
  r = Cli(absl::StrCat("jobs watch ", job));
  EXPECT_EQ(r.code, 3) << r.err;
  EXPECT_TRUE(absl::StrContains(r.out, "CANCELLED")) << r.out;
}

TEST_F(CliTest, RunThroughTheServiceEqualsTheEngineAlone) {
  const std::string db = dir_.File("run.db");
  Result local = Cli(absl::StrCat("run ", spec_, " --local --out ", dir_.File("local")), true);
  ASSERT_EQ(local.code, 0) << local.err;
  Result service = Cli(absl::StrCat("run ", spec_, " --db ", db, " --out ", dir_.File("svc")), true);
  ASSERT_EQ(service.code, 0) << service.err;
  EXPECT_EQ(local.out, service.out) << "the table differs";
  EXPECT_FALSE(local.out.empty());
  EXPECT_TRUE(absl::StrContains(service.err, "jobs/job-")) << service.err;
  for (const char* f : {"curves.csv", "curves.json"}) {
    EXPECT_EQ(ReadFile(dir_.File(absl::StrCat("local/", f))),
              ReadFile(dir_.File(absl::StrCat("svc/", f))))
        << f;
  }
  EXPECT_TRUE(std::filesystem::exists(db)) << "the in-process server kept its database";
  // And through the running server.
  Result remote = Cli(absl::StrCat("run ", spec_));
  ASSERT_EQ(remote.code, 0) << remote.err;
  EXPECT_EQ(local.out, remote.out);
  // Two places for one run are refused, not one of them silently ignored.
  for (const std::string& both : {absl::StrCat(" --local --db ", db), std::string(" --local"),
                                  absl::StrCat(" --db ", db)}) {
    Result r = Cli(absl::StrCat("run ", spec_, both));  // Cli appends --server
    EXPECT_NE(r.code, 0) << both;
    EXPECT_TRUE(absl::StrContains(r.err, "excludes")) << both << ": " << r.err;
  }
}

TEST_F(CliTest, DumpTrialWritesStepsAndTheDesignLog) {
  const std::string dean = std::string(ALICEBENCH_SOURCE_DIR) + "/experiments/dean2018.toml";
  const std::string out = dir_.File("dump");
  Result r = Cli(absl::StrCat("run ", dean, " --local -q --trials 2 --horizon 30 --dump-trial 1",
                              " --out ", out),
                 /*no_server=*/true);
  ASSERT_EQ(r.code, 0) << r.err;
  // One row per step after the header, for every algorithm.
  const std::string steps = ReadFile(out + "/trial_1_sls_fir.csv");
  EXPECT_TRUE(absl::StartsWith(steps, "t,x_1,x_2,x_3,u_1,u_2,u_3,")) << steps.substr(0, 80);
  EXPECT_EQ(std::count(steps.begin(), steps.end(), '\n'), 31);
  // The design log: the prime's design (step -1) and the epoch ends after steps 9 and 29
  // (epochs of 10 (i + 1) steps; the last one comes after the final step).
  const std::string designs = ReadFile(out + "/trial_1_sls_fir_designs.csv");
  EXPECT_TRUE(absl::StartsWith(designs, "step,epoch,eps_A,eps_B,status,")) << designs;
  EXPECT_EQ(std::count(designs.begin(), designs.end(), '\n'), 4) << designs;
  EXPECT_TRUE(absl::StrContains(designs, "\n-1,0,")) << designs;
  EXPECT_TRUE(absl::StrContains(designs, "\n9,1,")) << designs;
  EXPECT_TRUE(absl::StrContains(designs, "\n29,2,")) << designs;
  EXPECT_TRUE(std::filesystem::exists(out + "/trial_1_sls_cl_designs.csv"));
  EXPECT_FALSE(std::filesystem::exists(out + "/trial_1_optimal_designs.csv"));
  // An index past the trials is refused before anything runs.
  r = Cli(absl::StrCat("run ", dean, " --local -q --trials 2 --dump-trial 2 --out ", out),
          /*no_server=*/true);
  EXPECT_EQ(r.code, 1);
  EXPECT_TRUE(absl::StrContains(r.err, "--dump-trial: trial 2 out of range [0, 2)")) << r.err;
  EXPECT_TRUE(r.out.empty()) << "no table: nothing ran";
}

}  // namespace
}  // namespace alicebench
