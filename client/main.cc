// alicebench: the command-line client (docs/cli.md).
#include <CLI/CLI.hpp>

#include "client/exit_codes.h"
#include "client/regress_commands.h"
#include "client/run_command.h"
#include "client/service_commands.h"
#include "worker/model/spec_io.h"
#include "worker/solvers/sdp.h"

int main(int argc, char** argv) {
  alicebench::LimitBlasToOneThread();  // before any thread starts (worker/solvers/sdp.h)
  CLI::App app{"alicebench: Monte-Carlo benchmarks for online control of unknown linear systems"};
  app.require_subcommand(1);
  int exit_code = alicebench::kExitOk;
  alicebench::RegisterRunCommand(app, &exit_code);
  // `submit` reads spec files with the engine's parser, the same one `run` uses.
  alicebench::RegisterServiceCommands(app, &exit_code, alicebench::ParseSpecFile);
  alicebench::RegisterRegressCommands(app, &exit_code, alicebench::ParseSpecFile);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : alicebench::kExitInput;
  }
  return exit_code;
}
