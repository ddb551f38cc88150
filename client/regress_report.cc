#include "client/regress_report.h"

#include <map>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "client/command_common.h"
#include "client/exit_codes.h"
#include "google/protobuf/util/time_util.h"

namespace alicebench {
namespace {

using Verdict = v1::CellVerdict::Verdict;
using Speed = v1::SpeedVerdict::Verdict;

std::string Num(double v) { return absl::StrFormat("%.6g", v); }

std::string Time(const google::protobuf::Timestamp& t) {
  return google::protobuf::util::TimeUtil::ToString(t);
}

std::string VerdictName(Verdict v) { return v1::CellVerdict::Verdict_Name(v); }

bool Slower(const v1::CellVerdict& c) { return c.speed().verdict() == v1::SpeedVerdict::SLOWER; }

// ---- the cells' columns, shared by every text form --------------------------------------------

std::string Changed(const v1::CellVerdict& c) {
  return absl::StrCat(c.changed_trials(), "/", c.common_trials());
}

std::string FirstDifference(const v1::CellVerdict& c) {
  if (!c.localised()) return "-";
  return absl::StrCat("trial ", c.first_difference_trial(), ", step ", c.first_difference_step(),
                      ", ", c.first_difference_series());
}

std::string Difference(const v1::CellVerdict& c) {
  return absl::StrCat(Num(c.median_difference()), " [", Num(c.ci_lo()), ", ", Num(c.ci_hi()), "]");
}

std::string PQ(const v1::CellVerdict& c) {
  return absl::StrCat(Num(c.wilcoxon_p()), "/", Num(c.q_value()));
}

// "-" while the server fills no speed tier (VERDICT_UNSPECIFIED), "unmeasured" without times,
// else the verdict with the time factor and its interval.
std::string SpeedText(const v1::SpeedVerdict& s) {
  switch (s.verdict()) {
    case v1::SpeedVerdict::VERDICT_UNSPECIFIED:
      return "-";
    case v1::SpeedVerdict::UNMEASURED:
      return "unmeasured";
    default:
      return absl::StrCat(v1::SpeedVerdict::Verdict_Name(s.verdict()), " x", Num(s.factor()), " [",
                          Num(s.factor_lo()), ", ", Num(s.factor_hi()), "]");
  }
}

// "3 cells: 1 SAME, 2 WORSE; speed: 1 SLOWER" (verdicts in the enum's order).
std::string Summary(const v1::CompareRunsResponse& r) {
  std::map<int, int> verdicts, speeds;
  for (const v1::CellVerdict& c : r.cells()) {
    ++verdicts[c.verdict()];
    if (c.speed().verdict() != v1::SpeedVerdict::VERDICT_UNSPECIFIED) ++speeds[c.speed().verdict()];
  }
  std::vector<std::string> parts, speed_parts;
  for (const auto& [v, n] : verdicts) {
    parts.push_back(absl::StrCat(n, " ", VerdictName(static_cast<Verdict>(v))));
  }
  for (const auto& [v, n] : speeds) {
    speed_parts.push_back(
        absl::StrCat(n, " ", v1::SpeedVerdict::Verdict_Name(static_cast<Speed>(v))));
  }
  std::string out = absl::StrCat(r.cells_size(), r.cells_size() == 1 ? " cell" : " cells");
  if (!parts.empty()) absl::StrAppend(&out, ": ", absl::StrJoin(parts, ", "));
  if (!speed_parts.empty()) absl::StrAppend(&out, "; speed: ", absl::StrJoin(speed_parts, ", "));
  return out;
}

std::string Header(const v1::CompareRunsResponse& r, const v1::Run& run) {
  return absl::StrCat(r.run(), " (", r.run_code_version(), ") against ", r.baseline(), " (",
                      r.baseline_code_version(), "), ",
                      r.same_platform() ? "same platform" : "different platform", "; suite ",
                      run.suite(), ", slot ", run.slot(), ", created ", Time(run.create_time()));
}

// ---- table -------------------------------------------------------------------------------------

std::string Table(const v1::CompareRunsResponse& r, const v1::Run& run) {
  constexpr char kRow[] = "%-44s %-19s %9s %12s %12s %27s %19s %-30s %s\n";
  std::string out = absl::StrCat(Header(r, run), "\n", Summary(r), "\n");
  absl::StrAppend(&out, absl::StrFormat(kRow, "CELL", "VERDICT", "CHANGED", "BASELINE", "CANDIDATE",
                                        "DIFFERENCE [CI]", "P/Q", "SPEED", "REASON"));
  for (const v1::CellVerdict& c : r.cells()) {
    absl::StrAppend(
        &out, absl::StrFormat(kRow, c.cell().key(), VerdictName(c.verdict()), Changed(c),
                              Num(c.baseline_median()), Num(c.candidate_median()), Difference(c),
                              PQ(c), SpeedText(c.speed()), c.reason()));
    if (c.localised()) {
      absl::StrAppend(&out,
                      absl::StrFormat("%-44s first difference: %s\n", "", FirstDifference(c)));
    }
    if (!c.speed().reason().empty()) {
      absl::StrAppend(&out, absl::StrFormat("%-44s speed: %s\n", "", c.speed().reason()));
    }
  }
  return out;
}

// ---- Markdown ----------------------------------------------------------------------------------

// A table cell's text: a `|` would end the cell, a newline the row, and < > & are HTML to GitHub.
std::string MdEscape(absl::string_view text) {
  std::string out;
  for (const char ch : text) {
    switch (ch) {
      case '|':
        out += "\\|";
        break;
      case '\n':
      case '\r':
        out += ' ';
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '&':
        out += "&amp;";
        break;
      default:
        out += ch;
    }
  }
  return out;
}

std::string Markdown(const v1::CompareRunsResponse& r, const v1::Run& run) {
  std::string out = absl::StrCat("### Regression report: ", MdEscape(r.run()), " against ",
                                 MdEscape(r.baseline()), "\n\n", MdEscape(Header(r, run)), "\n\n**",
                                 MdEscape(Summary(r)), "**\n\n");
  absl::StrAppend(&out,
                  "| cell | verdict | changed/common | first difference | baseline median | "
                  "candidate median | difference [CI] | p/q | speed | reason |\n",
                  "|---|---|---:|---|---:|---:|---:|---:|---|---|\n");
  for (const v1::CellVerdict& c : r.cells()) {
    const std::vector<std::string> cols = {c.cell().key(),
                                           VerdictName(c.verdict()),
                                           Changed(c),
                                           FirstDifference(c),
                                           Num(c.baseline_median()),
                                           Num(c.candidate_median()),
                                           Difference(c),
                                           PQ(c),
                                           SpeedText(c.speed()),
                                           c.reason()};
    absl::StrAppend(&out, "|");
    for (const std::string& col : cols) absl::StrAppend(&out, " ", MdEscape(col), " |");
    absl::StrAppend(&out, "\n");
  }
  return out;
}

// ---- JUnit XML ---------------------------------------------------------------------------------

// Every figure of the cell, one per line: a CI's log shows them under the test case.
std::string Figures(const v1::CellVerdict& c) {
  std::string out = absl::StrCat("verdict ", VerdictName(c.verdict()), ": ", c.reason(), "\n");
  absl::StrAppend(&out, "changed ", Changed(c), " trials (identical ", c.identical_trials(),
                  ", only in the baseline ", c.only_baseline(), ", only in the candidate ",
                  c.only_candidate(), ")\n");
  absl::StrAppend(&out, "first difference: ", FirstDifference(c), "\n");
  absl::StrAppend(&out, "baseline median ", Num(c.baseline_median()), ", candidate median ",
                  Num(c.candidate_median()), ", difference ", Difference(c), ", margin ",
                  Num(c.margin()), "\n");
  absl::StrAppend(&out, "Wilcoxon p ", Num(c.wilcoxon_p()), ", q ", Num(c.q_value()), ", TOST p ",
                  Num(c.tost_p()), "\n");
  absl::StrAppend(&out, "failed trials: baseline ", c.baseline_failed(), ", candidate ",
                  c.candidate_failed(), " (Fisher p ", Num(c.fisher_p()), ", q ", Num(c.fisher_q()),
                  ")\n");
  if (c.verdict() == v1::CellVerdict::UNKNOWN) {
    absl::StrAppend(&out, "trials to resolve: ",
                    c.trials_to_resolve() < 0 ? "none would" : absl::StrCat(c.trials_to_resolve()),
                    "\n");
  }
  const v1::SpeedVerdict& s = c.speed();
  absl::StrAppend(&out, "speed: ", SpeedText(s));
  if (s.verdict() != v1::SpeedVerdict::VERDICT_UNSPECIFIED &&
      s.verdict() != v1::SpeedVerdict::UNMEASURED) {
    absl::StrAppend(&out, ", p ", Num(s.p_value()), ", threshold ", Num(s.threshold()), ", blocks ",
                    s.baseline_blocks(), "/", s.candidate_blocks(), ", reference arm ",
                    s.reference_arm());
  }
  if (!s.reason().empty()) absl::StrAppend(&out, ": ", s.reason());
  absl::StrAppend(&out, "\n");
  return out;
}

bool JunitFailure(const v1::CellVerdict& c) {
  return c.verdict() == v1::CellVerdict::WORSE || c.verdict() == v1::CellVerdict::NONDETERMINISM ||
         Slower(c);
}

bool JunitSkipped(const v1::CellVerdict& c) {
  return !JunitFailure(c) && (c.verdict() == v1::CellVerdict::UNKNOWN ||
                              c.verdict() == v1::CellVerdict::ENVIRONMENT_CHANGED);
}

std::string Attr(absl::string_view name, absl::string_view value) {
  return absl::StrCat(" ", name, "=\"", XmlEscape(value), "\"");
}

std::string Junit(const v1::CompareRunsResponse& r, const v1::Run& run) {
  int failures = 0, skipped = 0;
  for (const v1::CellVerdict& c : r.cells()) {
    failures += JunitFailure(c) ? 1 : 0;
    skipped += JunitSkipped(c) ? 1 : 0;
  }
  const std::string counts = absl::StrCat(
      Attr("tests", absl::StrCat(r.cells_size())), Attr("failures", absl::StrCat(failures)),
      Attr("errors", "0"), Attr("skipped", absl::StrCat(skipped)));
  std::string out = "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n";
  absl::StrAppend(&out, "<testsuites", Attr("name", "alicebench regress"), counts, ">\n");
  absl::StrAppend(&out, "  <testsuite", Attr("name", r.run()), counts,
                  Attr("timestamp", Time(run.create_time())), ">\n");
  absl::StrAppend(&out, "    <properties>\n");
  const std::vector<std::pair<std::string, std::string>> properties = {
      {"suite", run.suite()},
      {"slot", run.slot()},
      {"baseline", r.baseline()},
      {"run_code_version", r.run_code_version()},
      {"baseline_code_version", r.baseline_code_version()},
      {"same_platform", r.same_platform() ? "true" : "false"},
      {"resamples", absl::StrCat(r.resamples())},
      {"bootstrap_seed", absl::StrCat(r.bootstrap_seed())},
  };
  for (const auto& [name, value] : properties) {
    absl::StrAppend(&out, "      <property", Attr("name", name), Attr("value", value), "/>\n");
  }
  absl::StrAppend(&out, "    </properties>\n");
  for (const v1::CellVerdict& c : r.cells()) {
    absl::StrAppend(&out, "    <testcase", Attr("classname", run.suite()),
                    Attr("name", c.cell().key()), ">\n");
    if (JunitFailure(c)) {
      std::vector<std::string> types, messages;
      if (c.verdict() == v1::CellVerdict::WORSE || c.verdict() == v1::CellVerdict::NONDETERMINISM) {
        types.push_back(VerdictName(c.verdict()));
        messages.push_back(absl::StrCat(VerdictName(c.verdict()), ": ", c.reason()));
      }
      if (Slower(c)) {
        types.push_back("SLOWER");
        messages.push_back(absl::StrCat("SLOWER ", SpeedText(c.speed()), ": ", c.speed().reason()));
      }
      absl::StrAppend(&out, "      <failure", Attr("type", absl::StrJoin(types, ",")),
                      Attr("message", absl::StrJoin(messages, "; ")), ">", XmlEscape(Figures(c)),
                      "</failure>\n");
    } else if (JunitSkipped(c)) {
      absl::StrAppend(&out, "      <skipped",
                      Attr("message", absl::StrCat(VerdictName(c.verdict()), ": ", c.reason())),
                      "/>\n");
    }
    if (!JunitFailure(c)) {
      absl::StrAppend(&out, "      <system-out>", XmlEscape(Figures(c)), "</system-out>\n");
    }
    absl::StrAppend(&out, "    </testcase>\n");
  }
  absl::StrAppend(&out, "  </testsuite>\n</testsuites>\n");
  return out;
}

}  // namespace

absl::StatusOr<ReportFormat> ParseReportFormat(absl::string_view name) {
  if (name == "table") return ReportFormat::kTable;
  if (name == "md") return ReportFormat::kMarkdown;
  if (name == "json") return ReportFormat::kJson;
  if (name == "junit") return ReportFormat::kJunit;
  return absl::InvalidArgumentError(
      absl::StrCat("-o: \"", name, "\": expected table, md, json or junit"));
}

absl::StatusOr<FailOn> ParseFailOn(absl::string_view list) {
  FailOn f;
  for (const absl::string_view item : absl::StrSplit(list, ',')) {
    if (item == "worse") {
      f.worse = true;
    } else if (item == "slower") {
      f.slower = true;
    } else if (item == "unknown") {
      f.unknown = true;
    } else if (item == "environment") {
      f.environment = true;
    } else if (item == "nondeterminism") {
      f.nondeterminism = true;
    } else {
      return absl::InvalidArgumentError(absl::StrCat(
          "--fail-on: \"", item,
          "\": expected a comma list of worse, slower, unknown, environment, nondeterminism"));
    }
  }
  return f;
}

int ReportExitCode(const v1::CompareRunsResponse& r, const FailOn& fail_on) {
  bool unknown = false;
  for (const v1::CellVerdict& c : r.cells()) {
    const Verdict v = c.verdict();
    if ((fail_on.worse && v == v1::CellVerdict::WORSE) || (fail_on.slower && Slower(c)) ||
        (fail_on.nondeterminism && v == v1::CellVerdict::NONDETERMINISM)) {
      return kExitRegressFlagged;
    }
    unknown = unknown || (fail_on.unknown && v == v1::CellVerdict::UNKNOWN) ||
              (fail_on.environment && v == v1::CellVerdict::ENVIRONMENT_CHANGED);
  }
  return unknown ? kExitRegressUnknown : kExitOk;
}

std::string RenderReport(const v1::CompareRunsResponse& r, const v1::Run& run, ReportFormat f) {
  switch (f) {
    case ReportFormat::kTable:
      return Table(r, run);
    case ReportFormat::kMarkdown:
      return Markdown(r, run);
    case ReportFormat::kJson:
      return absl::StrCat(Json(r), "\n");
    case ReportFormat::kJunit:
      return Junit(r, run);
  }
  return "";
}

std::string XmlEscape(absl::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (const char ch : text) {
    const unsigned char u = static_cast<unsigned char>(ch);
    switch (ch) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&apos;";
        break;
      default:
        if (u < 0x20 && ch != '\t' && ch != '\n' && ch != '\r') {
          out += "\xEF\xBF\xBD";  // U+FFFD: XML 1.0 has no form for these, not even &#x..;
        } else {
          out += ch;
        }
    }
  }
  return out;
}

}  // namespace alicebench
