// `alicebench run SPEC`: run an experiment on this machine and report it. The one command that
// embeds the engine (--local) and the server (client/service_run.h); its own target,
// alicebench_run, so the rest of the CLI (alicebench_cli) needs protos and gRPC only.
#ifndef ALICEBENCH_CLIENT_RUN_COMMAND_H_
#define ALICEBENCH_CLIENT_RUN_COMMAND_H_

#include <CLI/CLI.hpp>

namespace alicebench {

// Adds the `run` subcommand; its callback stores the command's exit code in *exit_code.
void RegisterRunCommand(CLI::App& app, int* exit_code);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_RUN_COMMAND_H_
