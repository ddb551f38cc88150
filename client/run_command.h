// `alicebench run SPEC`: run an experiment on this machine and report it.
#ifndef ALICEBENCH_CLIENT_RUN_COMMAND_H_
#define ALICEBENCH_CLIENT_RUN_COMMAND_H_

#include <CLI/CLI.hpp>

namespace alicebench {

// Exit codes of every command (docs/cli.md): 0 ok; 1 bad input or a local failure (the message
// names the file and field); 2 an RPC error (code and reason printed).
inline constexpr int kExitOk = 0;
inline constexpr int kExitInput = 1;
inline constexpr int kExitRpc = 2;

// Adds the `run` subcommand; its callback stores the command's exit code in *exit_code.
void RegisterRunCommand(CLI::App& app, int* exit_code);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_RUN_COMMAND_H_
