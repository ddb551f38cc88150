// `alicebench regress ...` (docs/regress.md, docs/cli.md): suites (add FILE, list, show),
// runs (run --suite S [--slot ID] [--watch] [--fail-on LIST], runs, get), blessings (bless RUN
// --reason), a cell's history and a run's comparison with its baseline (compare and report, both
// rendered by client/regress_report.h), over the Regress service. Data to stdout, progress and logs
// to stderr; exit codes are client/exit_codes.h's.
#ifndef ALICEBENCH_CLIENT_REGRESS_COMMANDS_H_
#define ALICEBENCH_CLIENT_REGRESS_COMMANDS_H_

#include <CLI/CLI.hpp>

#include "client/service_commands.h"

namespace alicebench {

// Adds `regress` and its subcommands to `app`; each callback stores its exit code in
// *exit_code. `read_spec` reads the spec files a suite file names.
void RegisterRegressCommands(CLI::App& app, int* exit_code, SpecFileReader read_spec);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_REGRESS_COMMANDS_H_
