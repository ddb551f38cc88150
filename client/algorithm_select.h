// Which algorithms of a job a command shows: `--algorithms` of curves and plot, a
// comma-separated list of labels and glob patterns resolved against the job's labels
// (its ReportInfo) on the client, so the server only ever sees exact labels.
#ifndef ALICEBENCH_CLIENT_ALGORITHM_SELECT_H_
#define ALICEBENCH_CLIENT_ALGORITHM_SELECT_H_

#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "alicebench/v1/service.pb.h"

namespace alicebench {

// A glob: `*` matches any run of characters (also none), `?` any one character, and every other
// character only itself. In particular `[` and `]` are literal (no character classes), so
// "alice[gamma=*]" matches the labels of a sweep of alice's gamma.
bool GlobMatch(std::string_view pattern, std::string_view text);

// Splits `list` at the commas outside brackets: "alice[gamma=1,t_w=2],optimal" is two items
// (a sweep point's label holds commas between its brackets). Empty items are dropped.
std::vector<std::string> SplitAlgorithmList(std::string_view list);

// The labels of `info` that the items of `list` match, in the job's order, each once. An item
// that matches no label is InvalidArgument naming it ("--algorithms: \"x*\" matches no
// algorithm of the job; its algorithms: ..."). An empty list selects nothing (the caller's
// default: every algorithm).
absl::StatusOr<std::vector<std::string>> SelectAlgorithms(const v1::ReportInfo& info,
                                                          std::string_view list);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_ALGORITHM_SELECT_H_
