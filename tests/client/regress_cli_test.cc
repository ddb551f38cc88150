// `alicebench regress compare|report|run` against a server on loopback with a real SQLite file:
// each report format parsed by an independent reader (nlohmann and protobuf's JSON parser, a
// Markdown table, JUnit XML through /usr/bin/python3's xml.etree), the --fail-on exit codes
// on verdicts known by construction, with a bad item, `regress run --watch`, and `regress run
// --fail-on` on a first run (no baseline yet), against a blessed run, and with a cancelled job.
#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/service_client.h"
#include "google/protobuf/util/field_comparator.h"
#include "google/protobuf/util/json_util.h"
#include "google/protobuf/util/message_differencer.h"
#include "gtest/gtest.h"
#include "nlohmann/json.hpp"
#include "server/server.h"
#include "tests/e2e/e2e_util.h"

#ifndef ALICEBENCH_CLI_BIN
#error "ALICEBENCH_CLI_BIN must name the alicebench binary"
#endif
#ifndef ALICEBENCH_PYTHON
#error "ALICEBENCH_PYTHON must name the python3 that has xml.etree"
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

// The counts of a JUnit file as an independent XML parser sees them: testsuite elements,
// testcases, failures, skipped, the testsuites element's failures and skipped attributes, then
// the testcase names one per line.
constexpr char kJunitReader[] = R"(import sys, xml.etree.ElementTree as ET
root = ET.parse(sys.argv[1]).getroot()
assert root.tag == "testsuites", root.tag
cases = root.findall("./testsuite/testcase")
print(len(root.findall("testsuite")), len(cases), len(root.findall("./testsuite/testcase/failure")),
      len(root.findall("./testsuite/testcase/skipped")), root.get("failures"), root.get("skipped"))
for c in cases:
    print(c.get("name"))
)";

class RegressCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ServerConfig c;
    c.listen = "127.0.0.1:0";
    c.db = dir_.File("cli.db");
    c.threads = 2;
    absl::StatusOr<std::unique_ptr<ServiceServer>> s = ServiceServer::Start(c);
    ASSERT_TRUE(s.ok()) << s.status();
    server_ = std::move(*s);
    std::ofstream(dir_.File("spec.toml")) << SmallSpecToml(12, 60);
    std::string text = SmallSpecToml(12, 60);
    const std::string table = "[algorithms.alice]\n";
    ASSERT_NE(text.find(table), std::string::npos);
    text.replace(text.find(table), table.size(), table + "lambda = 0.0011\n");
    std::ofstream(dir_.File("lambda.toml")) << text;
    // "alice" played by the optimal gain: its regret is 0 in every trial, so the real alice,
    // compared with it, is WORSE (regret > 0 in all 12 trials: Wilcoxon's smallest p, 2^-11).
    text = SmallSpecToml(12, 60);
    const std::string alice = "label = \"alice\"\n[algorithms.alice]\n";
    ASSERT_NE(text.find(alice), std::string::npos);
    text.replace(text.find(alice), alice.size(), "label = \"alice\"\noptimal = {}\n");
    std::ofstream(dir_.File("oracle_spec.toml")) << text;
    std::ofstream(dir_.File("junit.py")) << kJunitReader;
  }

  // Runs `alicebench ARGS --server ADDRESS`.
  Result Cli(const std::string& args) {
    const std::string out = dir_.File("stdout.txt"), err = dir_.File("stderr.txt");
    const std::string cmd =
        absl::StrCat("env -u ALICEBENCH_SERVER -u ALICEBENCH_DB ", ALICEBENCH_CLI_BIN, " ", args,
                     " --server ", server_->address(), " >", out, " 2>", err);
    const int rc = std::system(cmd.c_str());
    Result r;
    r.code = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
    r.out = ReadFile(out);
    r.err = ReadFile(err);
    return r;
  }

  // Registers suite `name` over `file` with alice's and the reference arm's cells; `trials` and
  // `horizon` > 0 override the spec's.
  void AddSuite(const std::string& name, const std::string& file, int trials = 0, int horizon = 0) {
    const std::string suite = dir_.File(absl::StrCat(name, ".toml"));
    std::ofstream(suite) << "name = \"" << name << "\"\n[[specs]]\nname = \"spec\"\nfile = \""
                         << file << "\"\n"
                         << (trials > 0 ? absl::StrCat("trials = ", trials, "\n") : "")
                         << (horizon > 0 ? absl::StrCat("horizon = ", horizon, "\n") : "")
                         << "[[cells]]\nspec = \"spec\"\nalgorithm = \"alice\"\n"
                         << "metric = \"regret_path\"\n[[cells]]\nspec = \"spec\"\n"
                         << "algorithm = \"optimal\"\nmetric = \"cum_cost\"\n";
    Result r = Cli(absl::StrCat("regress suite add ", suite));
    ASSERT_EQ(r.code, 0) << r.err;
  }

  // The run of (suite, slot), waited for; its name, or "" (a test failure) when it failed.
  std::string RunAndWait(const std::string& suite, const std::string& slot) {
    Result r =
        Cli(absl::StrCat("regress run --suite ", suite, " --slot ", slot, " --watch -q -o json"));
    EXPECT_EQ(r.code, 0) << r.err;
    return r.code == 0 ? nlohmann::json::parse(r.out)["name"].get<std::string>() : std::string();
  }

  // Testsuites, testcases, failures, skipped and the two attributes, as kJunitReader prints them.
  std::vector<std::string> ReadJunit(const std::string& file) {
    const std::string out = dir_.File("junit.txt");
    const std::string cmd =
        absl::StrCat(ALICEBENCH_PYTHON, " ", dir_.File("junit.py"), " ", file, " >", out, " 2>&1");
    const int rc = std::system(cmd.c_str());
    EXPECT_TRUE(WIFEXITED(rc) && WEXITSTATUS(rc) == 0) << ReadFile(out) << ReadFile(file);
    return absl::StrSplit(ReadFile(out), '\n', absl::SkipEmpty());
  }

  TempDir dir_;
  std::unique_ptr<ServiceServer> server_;
};

// Every format of one comparison whose answer is known (the real alice against "alice" played
// by the optimal gain: WORSE; the reference arm: SAME), each read back by a parser not ours.
TEST_F(RegressCliTest, ReportFormatsParseAsWhatTheyClaim) {
  AddSuite("real", "spec.toml");
  AddSuite("oracle", "oracle_spec.toml");
  const std::string cand = RunAndWait("real", "one"), base = RunAndWait("oracle", "one");
  ASSERT_FALSE(cand.empty() || base.empty());
  const std::string args =
      absl::StrCat("regress report ", cand, " --baseline ", base, " --fail-on worse");

  // json: the proto's JSON mapping of exactly what CompareRuns answers.
  Result r = Cli(absl::StrCat(args, " -o json"));
  EXPECT_EQ(r.code, 4) << r.err;
  v1::CompareRunsResponse parsed;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(r.out, &parsed).ok()) << r.out;
  ASSERT_EQ(nlohmann::json::parse(r.out)["cells"].size(), 2u) << r.out;
  ASSERT_EQ(parsed.cells_size(), 2) << r.out;
  EXPECT_EQ(parsed.cells(0).verdict(), v1::CellVerdict::WORSE) << parsed.cells(0).reason();
  EXPECT_EQ(parsed.cells(1).verdict(), v1::CellVerdict::SAME) << parsed.cells(1).reason();
  std::unique_ptr<ServiceClient> client =
      ServiceClient::Connect(server_->address(), absl::Seconds(30));
  v1::CompareRunsRequest req;
  req.set_run(cand);
  req.set_baseline(base);
  absl::StatusOr<v1::CompareRunsResponse> direct = client->CompareRuns(req);
  ASSERT_TRUE(direct.ok()) << direct.status();
  // A statistic with no value is NaN on both sides ("NaN" in JSON), equal here as it is meant.
  google::protobuf::util::DefaultFieldComparator nan_equal;
  nan_equal.set_treat_nan_as_equal(true);
  google::protobuf::util::MessageDifferencer differ;
  differ.set_field_comparator(&nan_equal);
  std::string diff;
  differ.ReportDifferencesToString(&diff);
  EXPECT_TRUE(differ.Compare(parsed, *direct)) << diff;

  // md: a table with a header, a separator and one row per cell, in the suite's order.
  r = Cli(absl::StrCat(args, " -o md"));
  EXPECT_EQ(r.code, 4) << r.err;
  std::vector<std::string> rows;
  for (const absl::string_view line : absl::StrSplit(r.out, '\n')) {
    if (absl::StartsWith(line, "|")) rows.emplace_back(line);
  }
  ASSERT_EQ(rows.size(), 2u + 2u) << r.out;
  EXPECT_TRUE(absl::StartsWith(rows[1], "|---|")) << rows[1];
  EXPECT_TRUE(absl::StartsWith(rows[2], absl::StrCat("| ", parsed.cells(0).cell().key(),
                                                     " | WORSE | 12/12 | trial 0, step ")))
      << rows[2];
  EXPECT_TRUE(absl::StartsWith(
      rows[3], absl::StrCat("| ", parsed.cells(1).cell().key(), " | SAME | 0/12 | - |")))
      << rows[3];
  // The speed tier's counts follow (the reference arm's own cell is always UNMEASURED).
  EXPECT_TRUE(absl::StrContains(r.out, "**2 cells: 1 SAME, 1 WORSE; speed: ")) << r.out;
  EXPECT_TRUE(absl::StrContains(r.out, " 1 UNMEASURED**")) << r.out;

  // junit, to a file: one testsuite, a testcase per cell named by its key, WORSE a failure.
  const std::string xml = dir_.File("report.xml");
  r = Cli(absl::StrCat(args, " -o junit --out ", xml));
  EXPECT_EQ(r.code, 4) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  const std::vector<std::string> junit = ReadJunit(xml);
  ASSERT_EQ(junit.size(), 3u) << ReadFile(xml);
  EXPECT_EQ(junit[0], "1 2 1 0 1 0");
  EXPECT_EQ(junit[1], parsed.cells(0).cell().key());
  EXPECT_EQ(junit[2], parsed.cells(1).cell().key());

  // table (compare's default): the columns, and the first difference of the changed cell.
  r = Cli(absl::StrCat("regress compare ", cand, " --baseline ", base));
  EXPECT_EQ(r.code, 4) << r.err;
  EXPECT_TRUE(absl::StrContains(r.out, "SPEED")) << r.out;
  EXPECT_TRUE(absl::StrContains(r.out, "first difference: trial 0, step ")) << r.out;
  EXPECT_TRUE(absl::StrContains(r.out, "2 cells: 1 SAME, 1 WORSE")) << r.out;
}

// --fail-on over comparisons whose verdicts are known by construction: SAME (one build run
// twice), WORSE (as above) and UNKNOWN (4 trials with alice's lambda changed: no test on 4 pairs
// reaches p < 0.05, Wilcoxon's smallest two-sided p being 2^-3 and TOST's one-sided 2^-4). A
// bad item is a usage error naming --fail-on and the item; a baseline run and a pinned version
// exclude each other.
TEST_F(RegressCliTest, FailOnListsGiveTheDocumentedExitCodes) {
  AddSuite("gate", "spec.toml");
  AddSuite("oracle", "oracle_spec.toml");
  AddSuite("four", "spec.toml", /*trials=*/4);
  AddSuite("fourl", "lambda.toml", /*trials=*/4);
  const std::string one = RunAndWait("gate", "one"), two = RunAndWait("gate", "two"),
                    oracle = RunAndWait("oracle", "one"), four = RunAndWait("four", "one"),
                    fourl = RunAndWait("fourl", "one");
  ASSERT_FALSE(one.empty() || two.empty() || oracle.empty() || four.empty() || fourl.empty());
  const std::string all = "worse,slower,unknown,environment,nondeterminism";

  Result r = Cli(absl::StrCat("regress compare ", two, " --baseline ", one, " --fail-on ", all));
  EXPECT_EQ(r.code, 0) << r.out << r.err;  // SAME everywhere: nothing to flag
  r = Cli(absl::StrCat("regress compare ", fourl, " --baseline ", four, " -o json"));
  EXPECT_TRUE(absl::StrContains(r.out, "\"UNKNOWN\"")) << r.out;

  struct Case {
    std::string run, baseline, fail_on;
    int code;
  };
  const std::vector<Case> cases = {
      {one, oracle, "worse", 4},   {one, oracle, "worse,slower,unknown", 4},
      {one, oracle, all, 4},       {one, oracle, "unknown", 0},
      {one, oracle, "slower", 0},  {one, oracle, "environment,nondeterminism", 0},
      {fourl, four, "unknown", 5}, {fourl, four, "worse,slower,unknown", 5},
      {fourl, four, "worse", 0},   {fourl, four, "slower,environment,nondeterminism", 0},
  };
  for (const Case& c : cases) {
    r = Cli(absl::StrCat("regress report ", c.run, " --baseline ", c.baseline, " --fail-on ",
                         c.fail_on));
    EXPECT_EQ(r.code, c.code) << c.fail_on << "\n" << r.out << r.err;
  }
  // Without --fail-on: the default, all five.
  EXPECT_EQ(Cli(absl::StrCat("regress compare ", one, " --baseline ", oracle)).code, 4);
  EXPECT_EQ(Cli(absl::StrCat("regress compare ", fourl, " --baseline ", four)).code, 5);

  r = Cli(absl::StrCat("regress compare ", one, " --baseline ", oracle, " --fail-on worse,bogus"));
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "--fail-on") && absl::StrContains(r.err, "bogus")) << r.err;
  r = Cli(absl::StrCat("regress report ", one, " --baseline ", oracle, " --baseline-version x"));
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "--baseline")) << r.err;
  r = Cli(absl::StrCat("regress report ", one, " --baseline-version 0.0.0-never-built"));
  EXPECT_EQ(r.code, 2) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "baseline_code_version")) << r.err;
}

// `regress run --watch` follows every job to its end with progress on stderr; `--fail-on`
// waits too and then gates: a first run has no baseline (0, or 5 when unknown is flagged), a
// run against the blessed one is SAME (0, the report on stdout), and md or junit or a baseline
// without --fail-on is a usage error, as a bad item in its list.
TEST_F(RegressCliTest, RunWatchesAndGates) {
  AddSuite("tiny", "spec.toml");
  Result r = Cli("regress run --suite tiny --slot w --watch");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "spec (jobs/job-")) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "trials")) << r.err;
  EXPECT_TRUE(absl::StrContains(r.out, "SUCCEEDED  suite suites/tiny")) << r.out;
  EXPECT_FALSE(absl::StrContains(r.out, "NOT_CREATED")) << r.out;

  r = Cli("regress run --suite tiny --slot first --fail-on worse");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "no blessed run")) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  r = Cli("regress run --suite tiny --slot first --fail-on worse,unknown");
  EXPECT_EQ(r.code, 5) << r.err;

  const std::string first = r.err.substr(0, r.err.find(':'));  // "runs/run-...: SUCCEEDED"
  ASSERT_TRUE(absl::StartsWith(first, "runs/run-")) << r.err;
  r = Cli(absl::StrCat("regress bless ", first, " --reason first --who cli-test"));
  ASSERT_EQ(r.code, 0) << r.err;
  const std::string xml = dir_.File("gate.xml");
  r =
      Cli(absl::StrCat("regress run --suite tiny --slot second --fail-on worse,slower,unknown "
                       "-o junit --out ",
                       xml));
  EXPECT_EQ(r.code, 0) << r.err;
  const std::vector<std::string> junit = ReadJunit(xml);
  ASSERT_FALSE(junit.empty());
  EXPECT_EQ(junit[0], "1 2 0 0 0 0") << ReadFile(xml);  // the same build: SAME, SAME
  r = Cli("regress run --suite tiny --slot second --fail-on worse,slower,unknown -o md");
  EXPECT_EQ(r.code, 0) << r.err;
  EXPECT_TRUE(absl::StrContains(r.out, "2 cells: 2 SAME")) << r.out;

  r = Cli("regress run --suite tiny --slot third -o junit");
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "--fail-on")) << r.err;
  r = Cli("regress run --suite tiny --slot third --baseline runs/run-0000000000000000");
  EXPECT_EQ(r.code, 1) << r.err;  // a baseline only means something with --fail-on
  EXPECT_TRUE(absl::StrContains(r.err, "--fail-on")) << r.err;
  r = Cli("regress run --suite tiny --slot third --fail-on worse,later");
  EXPECT_EQ(r.code, 1) << r.err;
  EXPECT_TRUE(absl::StrContains(r.err, "later")) << r.err;
}

// A run whose job is cancelled ends CANCELLED: `regress run --fail-on` exits 3 (as --watch
// does), not with a verdict. The job is large so that the cancel lands while it runs; if it
// finished first anyway, the run is SUCCEEDED and the gate's answer (no baseline: 0) is checked.
TEST_F(RegressCliTest, RunFailOnWithACancelledJobExitsAsAFailedJob) {
  AddSuite("big", "spec.toml", /*trials=*/2000, /*horizon=*/2000);
  Result r = Cli("regress run --suite big --slot s -o json");
  ASSERT_EQ(r.code, 0) << r.err;
  const nlohmann::json run = nlohmann::json::parse(r.out);
  const std::string job = run["jobs"][0]["job"].get<std::string>();
  r = Cli(absl::StrCat("jobs cancel ", job));
  ASSERT_EQ(r.code, 0) << r.err;
  r = Cli("regress run --suite big --slot s --fail-on worse");
  const bool cancelled = absl::StrContains(r.err, ": CANCELLED");
  EXPECT_EQ(r.code, cancelled ? 3 : 0) << r.err;
  EXPECT_TRUE(cancelled || absl::StrContains(r.err, ": SUCCEEDED")) << r.err;
}

}  // namespace
}  // namespace alicebench
