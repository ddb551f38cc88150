// A regression suite file (docs/regress.md): its specs (spec files with trials/horizon
// overrides), its cells and reference arms, read into the CreateSuite request's Suite. The
// spec files are read with the injected reader (the engine's parser, as `submit` reads
// them), relative to the suite file's directory. Errors name the file and the field
// ("cells[2].metric: ...").
#ifndef ALICEBENCH_CLIENT_SUITE_FILE_H_
#define ALICEBENCH_CLIENT_SUITE_FILE_H_

#include <string>
#include <string_view>

#include "absl/status/statusor.h"
#include "alicebench/v1/regress.pb.h"
#include "client/service_commands.h"

namespace alicebench {

// `text` is the suite file's content and `dir` the directory its spec paths are relative to.
absl::StatusOr<v1::Suite> ParseSuite(std::string_view text, const std::string& dir,
                                     const SpecFileReader& read_spec);
// Reads `path` (a regular file) and parses it as above; errors start with the path.
absl::StatusOr<v1::Suite> ParseSuiteFile(const std::string& path, const SpecFileReader& read_spec);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_SUITE_FILE_H_
