// Exit codes of every `alicebench` command (docs/cli.md).
#ifndef ALICEBENCH_CLIENT_EXIT_CODES_H_
#define ALICEBENCH_CLIENT_EXIT_CODES_H_

namespace alicebench {

inline constexpr int kExitOk = 0;
// Bad input or a local failure (bad flags, a spec file, a file that cannot be written): the
// message names the file and field.
inline constexpr int kExitInput = 1;
// An RPC failed: its code and reason are printed.
inline constexpr int kExitRpc = 2;
// A watched job ended FAILED or CANCELLED; `admin check` found damage.
inline constexpr int kExitJobUnsuccessful = 3;
// `regress compare`, `regress report`, `regress run --fail-on` (client/regress_report.h): a
// cell that --fail-on flags is WORSE, SLOWER or NONDETERMINISM.
inline constexpr int kExitRegressFlagged = 4;
// The same commands: no cell gives 4, but one that --fail-on flags is UNKNOWN (not enough
// evidence; also a first run with no baseline yet, for `regress run --fail-on`) or
// ENVIRONMENT_CHANGED (the algorithm was not judged on the new platform).
inline constexpr int kExitRegressUnknown = 5;

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_EXIT_CODES_H_
