// client/regress_report.h on CompareRuns answers built here, one cell per verdict and a SLOWER
// speed tier (which no server fills yet): the --fail-on list and its exit codes for every
// verdict, the JUnit mapping (failure, skipped, pass) and XML escaping, and a Markdown row per
// cell with its separators escaped. The CLI over a real server is tests/client/regress_cli_test.cc.
#include "client/regress_report.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "client/exit_codes.h"

namespace alicebench {
namespace {

using ::testing::HasSubstr;

v1::CellVerdict Cell(const std::string& key, v1::CellVerdict::Verdict v) {
  v1::CellVerdict c;
  c.mutable_cell()->set_key(key);
  c.set_verdict(v);
  c.set_reason(absl::StrCat("because of ", key));
  return c;
}

v1::CompareRunsResponse Response(const std::vector<v1::CellVerdict>& cells) {
  v1::CompareRunsResponse r;
  r.set_run("runs/run-00000000000000aa");
  r.set_baseline("runs/run-00000000000000bb");
  r.set_run_code_version("1.1");
  r.set_baseline_code_version("1.0");
  for (const v1::CellVerdict& c : cells) *r.add_cells() = c;
  return r;
}

v1::Run CandidateRun() {
  v1::Run run;
  run.set_name("runs/run-00000000000000aa");
  run.set_suite("suites/unit");
  run.set_slot("2026-12-18");
  return run;
}

int Exit(const v1::CompareRunsResponse& r, const std::string& list) {
  absl::StatusOr<FailOn> f = ParseFailOn(list);
  EXPECT_TRUE(f.ok()) << f.status();
  return f.ok() ? ReportExitCode(r, *f) : -1;
}

TEST(RegressReportTest, FailOnParsesEveryItemAndNamesABadOne) {
  absl::StatusOr<FailOn> all = ParseFailOn("worse,slower,unknown,environment,nondeterminism");
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_TRUE(all->worse && all->slower && all->unknown && all->environment && all->nondeterminism);
  absl::StatusOr<FailOn> def = ParseFailOn(kDefaultFailOn);
  ASSERT_TRUE(def.ok());
  EXPECT_TRUE(def->worse && def->slower && def->unknown && def->environment && def->nondeterminism);
  for (const std::string bad : {"worse,bogus", "WORSE", "worse,", "", "worse, slower"}) {
    absl::StatusOr<FailOn> f = ParseFailOn(bad);
    ASSERT_FALSE(f.ok()) << bad;
    EXPECT_THAT(f.status().message(), HasSubstr("--fail-on")) << bad;
  }
  EXPECT_THAT(ParseFailOn("worse,bogus").status().message(), HasSubstr("\"bogus\""));
}

// Each flagged kind alone, against a response holding one cell of it: 4 for worse, slower and
// nondeterminism, 5 for unknown and environment; unflagged, the cell gives 0.
TEST(RegressReportTest, ExitCodesFollowTheFailOnList) {
  v1::CellVerdict slower = Cell("s", v1::CellVerdict::SAME);
  slower.mutable_speed()->set_verdict(v1::SpeedVerdict::SLOWER);
  struct Case {
    v1::CellVerdict cell;
    std::string item;
    int flagged;
  };
  const std::vector<Case> cases = {
      {Cell("w", v1::CellVerdict::WORSE), "worse", kExitRegressFlagged},
      {slower, "slower", kExitRegressFlagged},
      {Cell("e", v1::CellVerdict::ENVIRONMENT_CHANGED), "environment", kExitRegressUnknown},
      {Cell("n", v1::CellVerdict::NONDETERMINISM), "nondeterminism", kExitRegressFlagged},
      {Cell("u", v1::CellVerdict::UNKNOWN), "unknown", kExitRegressUnknown},
  };
  for (const Case& c : cases) {
    const v1::CompareRunsResponse r = Response({Cell("same", v1::CellVerdict::SAME), c.cell});
    EXPECT_EQ(Exit(r, c.item), c.flagged) << c.item;
    for (const Case& other : cases) {
      if (other.item == c.item) continue;
      EXPECT_EQ(Exit(r, other.item), kExitOk) << c.item << " by " << other.item;
    }
  }
  // 4 wins over 5 in either order of the cells; BETTER, EQUIVALENT, SAME are never flagged.
  const v1::CompareRunsResponse both =
      Response({Cell("u", v1::CellVerdict::UNKNOWN), Cell("w", v1::CellVerdict::WORSE)});
  EXPECT_EQ(Exit(both, "unknown,worse"), kExitRegressFlagged);
  EXPECT_EQ(Exit(both, "unknown"), kExitRegressUnknown);
  const v1::CompareRunsResponse fine =
      Response({Cell("b", v1::CellVerdict::BETTER), Cell("q", v1::CellVerdict::EQUIVALENT),
                Cell("s", v1::CellVerdict::SAME)});
  EXPECT_EQ(Exit(fine, "worse,slower,unknown,environment,nondeterminism"), kExitOk);
  // The default flags a SLOWER cell whose results are SAME, nondeterminism, and a changed
  // environment (5: the algorithm was not judged), which a WORSE cell outranks.
  EXPECT_EQ(Exit(Response({slower}), kDefaultFailOn), kExitRegressFlagged);
  EXPECT_EQ(Exit(Response({Cell("n", v1::CellVerdict::NONDETERMINISM)}), kDefaultFailOn),
            kExitRegressFlagged);
  const v1::CellVerdict environment = Cell("e", v1::CellVerdict::ENVIRONMENT_CHANGED);
  EXPECT_EQ(Exit(Response({environment}), kDefaultFailOn), kExitRegressUnknown);
  EXPECT_EQ(Exit(Response({environment, Cell("w", v1::CellVerdict::WORSE)}), kDefaultFailOn),
            kExitRegressFlagged);
}

TEST(RegressReportTest, XmlEscapeLeavesNoMarkupAndNoIllegalCharacter) {
  EXPECT_EQ(XmlEscape("a<b>&\"c'"), "a&lt;b&gt;&amp;&quot;c&apos;");
  EXPECT_EQ(XmlEscape("tab\tnl\ncr\r"), "tab\tnl\ncr\r");
  EXPECT_EQ(XmlEscape(std::string("x\x01y\0z", 5)), "x\xEF\xBF\xBDy\xEF\xBF\xBDz");
  EXPECT_EQ(XmlEscape("\xC3\xA9"), "\xC3\xA9");  // UTF-8 passes through
}

// One testcase per cell: WORSE, NONDETERMINISM and SLOWER fail, UNKNOWN and ENVIRONMENT_CHANGED
// are skipped, the others pass; a hostile reason is escaped.
TEST(RegressReportTest, JunitMapsVerdictsToFailuresAndSkips) {
  v1::CellVerdict slower = Cell("s", v1::CellVerdict::EQUIVALENT);
  slower.mutable_speed()->set_verdict(v1::SpeedVerdict::SLOWER);
  slower.mutable_speed()->set_factor(1.5);
  v1::CellVerdict hostile = Cell("h", v1::CellVerdict::WORSE);
  hostile.set_reason("</failure><testcase name=\"x\"> & more");
  const v1::CompareRunsResponse r = Response(
      {Cell("a", v1::CellVerdict::SAME), Cell("b", v1::CellVerdict::BETTER), hostile, slower,
       Cell("n", v1::CellVerdict::NONDETERMINISM), Cell("u", v1::CellVerdict::UNKNOWN),
       Cell("e", v1::CellVerdict::ENVIRONMENT_CHANGED)});
  const std::string xml = RenderReport(r, CandidateRun(), ReportFormat::kJunit);
  auto count = [&](const std::string& what) {
    int n = 0;
    for (size_t at = xml.find(what); at != std::string::npos; at = xml.find(what, at + 1)) ++n;
    return n;
  };
  EXPECT_EQ(count("<testcase "), 7) << xml;
  EXPECT_EQ(count("<failure "), 3) << xml;
  EXPECT_EQ(count("<skipped "), 2) << xml;
  EXPECT_EQ(count("</failure>"), 3) << xml;  // the hostile reason added none
  EXPECT_THAT(xml, HasSubstr("tests=\"7\" failures=\"3\" errors=\"0\" skipped=\"2\""));
  EXPECT_THAT(xml, HasSubstr("&lt;/failure&gt;&lt;testcase name=&quot;x&quot;&gt; &amp; more"));
  EXPECT_THAT(xml, HasSubstr("type=\"SLOWER\""));
  EXPECT_THAT(xml, HasSubstr("classname=\"suites/unit\" name=\"u\""));
}

// A header row, a separator and one row per cell, each with the same ten columns, a `|` in a
// reason escaped; the summary counts the verdicts.
TEST(RegressReportTest, MarkdownIsOneTableRowPerCell) {
  v1::CellVerdict piped = Cell("p", v1::CellVerdict::UNKNOWN);
  piped.set_reason("a | b\nc");
  const v1::CompareRunsResponse r =
      Response({Cell("a", v1::CellVerdict::SAME), piped, Cell("w", v1::CellVerdict::WORSE)});
  const std::string md = RenderReport(r, CandidateRun(), ReportFormat::kMarkdown);
  std::vector<std::string> rows;
  for (const absl::string_view line : absl::StrSplit(md, '\n')) {
    if (absl::StartsWith(line, "|")) rows.emplace_back(line);
  }
  ASSERT_EQ(rows.size(), 2u + 3u) << md;
  for (const std::string& row : rows) {
    int separators = 0;
    for (size_t i = 0; i < row.size(); ++i) {
      if (row[i] == '|' && (i == 0 || row[i - 1] != '\\')) ++separators;
    }
    EXPECT_EQ(separators, 11) << row;
  }
  EXPECT_THAT(rows[3], HasSubstr("a \\| b c"));
  EXPECT_THAT(md, HasSubstr("3 cells: 1 SAME, 1 WORSE, 1 UNKNOWN"));
}

// The speed column: "-" while the server fills none, "unmeasured", else the factor.
TEST(RegressReportTest, TheTableShowsTheSpeedTier) {
  v1::CellVerdict measured = Cell("m", v1::CellVerdict::SAME);
  measured.mutable_speed()->set_verdict(v1::SpeedVerdict::FASTER);
  measured.mutable_speed()->set_factor(0.5);
  measured.mutable_speed()->set_factor_lo(0.4);
  measured.mutable_speed()->set_factor_hi(0.6);
  v1::CellVerdict unmeasured = Cell("x", v1::CellVerdict::SAME);
  unmeasured.mutable_speed()->set_verdict(v1::SpeedVerdict::UNMEASURED);
  const std::string table =
      RenderReport(Response({Cell("a", v1::CellVerdict::SAME), measured, unmeasured}),
                   CandidateRun(), ReportFormat::kTable);
  const std::vector<std::string> lines = absl::StrSplit(table, '\n');
  ASSERT_GE(lines.size(), 6u) << table;
  EXPECT_THAT(lines[0], HasSubstr("suites/unit"));
  EXPECT_THAT(lines[3], HasSubstr(" - "));
  EXPECT_THAT(lines[4], HasSubstr("FASTER x0.5 [0.4, 0.6]"));
  EXPECT_THAT(lines[5], HasSubstr("unmeasured"));
}

}  // namespace
}  // namespace alicebench
