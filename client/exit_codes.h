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
// `regress compare`: a cell is WORSE (a regression).
inline constexpr int kExitRegressWorse = 4;
// `regress compare`: nothing is WORSE, but a cell is UNKNOWN (not enough evidence), or a
// reference arm changed (ENVIRONMENT_CHANGED, NONDETERMINISM): a person must look.
inline constexpr int kExitRegressUnresolved = 5;

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_EXIT_CODES_H_
