// A CompareRuns answer rendered for people and for CI (`regress compare`, `regress report`,
// `regress run --fail-on`; docs/regress.md, "Reports and exit codes"), and the gate on it:
// which verdicts `--fail-on` flags and the exit code they give.
#ifndef ALICEBENCH_CLIENT_REGRESS_REPORT_H_
#define ALICEBENCH_CLIENT_REGRESS_REPORT_H_

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "alicebench/v1/regress.pb.h"

namespace alicebench {

enum class ReportFormat {
  kTable,     // aligned columns for a terminal
  kMarkdown,  // a summary line and a GitHub-flavoured Markdown table
  kJson,      // the CompareRunsResponse in the proto's JSON mapping (as every `-o json`)
  kJunit,     // JUnit XML: one <testsuite> for the run, one <testcase> per cell
};

// "table", "md", "json" or "junit"; InvalidArgument naming `-o` otherwise.
absl::StatusOr<ReportFormat> ParseReportFormat(absl::string_view name);

// What `--fail-on` flags. WORSE and NONDETERMINISM are CellVerdict verdicts, SLOWER the cell's
// SpeedVerdict, ENVIRONMENT the verdict ENVIRONMENT_CHANGED, UNKNOWN the verdict UNKNOWN.
struct FailOn {
  bool worse = false;
  bool slower = false;
  bool unknown = false;
  bool environment = false;
  bool nondeterminism = false;
};

// The default of `regress compare`, `regress report` and `regress run --fail-on`'s list.
// Everything: a nondeterministic reference arm is a defect to find, and a changed platform
// leaves the algorithm unjudged until a run of the new platform is blessed; both are what a CI
// gate must not pass silently (a list without them opts out).
inline constexpr char kDefaultFailOn[] = "worse,slower,unknown,environment,nondeterminism";

// A comma list of worse, slower, unknown, environment and nondeterminism (repeats are harmless).
// InvalidArgument naming `--fail-on` and the item for anything else, an empty item included.
absl::StatusOr<FailOn> ParseFailOn(absl::string_view list);

// kExitRegressFlagged (4) when a cell is flagged as WORSE, SLOWER or NONDETERMINISM; else
// kExitRegressUnknown (5) when one is flagged as UNKNOWN or ENVIRONMENT_CHANGED (no verdict on
// the algorithm: more trials, or a baseline of the new platform, would give one); else kExitOk.
int ReportExitCode(const v1::CompareRunsResponse& r, const FailOn& fail_on);

// The whole report, ending in a newline. `run` is the candidate (GetRun of r.run()): its suite,
// slot and creation time head the table and Markdown forms and name JUnit's test cases' class.
// In JUnit a cell is a <failure> when it is WORSE, SLOWER or NONDETERMINISM, else <skipped> when
// it is UNKNOWN or ENVIRONMENT_CHANGED (the platform changed: the algorithm was not judged), else
// it passes; this mapping does not depend on --fail-on (the exit code is the gate).
std::string RenderReport(const v1::CompareRunsResponse& r, const v1::Run& run, ReportFormat f);

// The text with &, <, >, " and ' as entities and the characters XML 1.0 cannot hold (controls
// other than tab, newline and carriage return) as U+FFFD.
std::string XmlEscape(absl::string_view text);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_REGRESS_REPORT_H_
