// The server parses spec text from requests (CreateJob.spec_text) but must never open a file
// because a request names it: a spec may name a CSV disturbance file (disturbance.csv_path),
// which the CLI resolves on the client. This check finds such a key wherever it is and however
// it is spelt (TOML quoted keys, JSON \u escapes), using the same parsers as worker/spec_io.cc,
// so that what ParseSpec would read as csv_path is always seen here first.
#ifndef ALICEBENCH_SERVER_SPEC_GUARD_H_
#define ALICEBENCH_SERVER_SPEC_GUARD_H_

#include "absl/status/status.h"
#include "absl/strings/string_view.h"
#include "worker/spec_io.h"

namespace alicebench {

// InvalidArgument "disturbance.csv_path: ..." when the document has a key csv_path at any
// depth. OK otherwise, including when the text does not parse (ParseSpec reports that).
absl::Status RefuseFileReferences(absl::string_view text, SpecFormat format);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_SPEC_GUARD_H_
