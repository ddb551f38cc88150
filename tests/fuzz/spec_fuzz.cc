// libFuzzer target: what CreateJob does with spec_text from the wire, i.e. the spec parser with
// file resolution off (TOML or JSON, worker/model/spec_io.h) and the validation plus the bounded
// derivation (Experiment::Create without Prepare). Any crash, sanitizer report, hang or
// unbounded allocation is a bug; a refused input is the expected outcome. Traps: a parsed spec
// that still names a file, a checkpoint grid past kMaxCheckpoints, a refusal of
// RESOURCE_EXHAUSTED or INVALID_ARGUMENT that is not valid UTF-8 or quotes unbounded input.
//
// The first byte picks the format (even: TOML, odd: JSON); the rest is the text.
//
// Built two ways (tests/CMakeLists.txt):
//  - with clang and -DALICEBENCH_FUZZ=ON: a libFuzzer binary (-fsanitize=fuzzer,address,undefined)
//    run for a bounded time by the `spec_fuzz_run` test over tests/fuzz/corpus;
//  - always: `spec_fuzz_corpus` (ctest), the same entry point driven by a tiny main over every
//    corpus file, so the corpus is a regression suite in every build.
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "worker/experiment/experiment.h"
#include "worker/model/quote.h"
#include "worker/model/spec_io.h"
#include "worker/model/validate.h"

namespace {

// Prepare() solves a DARE per step of a drifting A_t (bounded by kMaxDriftWork, but minutes):
// fuzz inputs with long horizons would measure that cost rather than find bugs. Specs beyond
// these are validated and derived without it, as the server does.
constexpr int64_t kMaxFuzzHorizon = 2000;
constexpr int kMaxFuzzDimension = 8;
// An error message is a field path, a sentence and a few quotes of at most kMaxQuotedChars
// characters (4 bytes each at most, escaped): far below this.
constexpr size_t kMaxFuzzMessageBytes = 4096;

void CheckRefusal(const absl::Status& s) {
  const std::string m(s.message());
  if (m.size() > kMaxFuzzMessageBytes || alicebench::SanitizeText(m, m.size()) != m) {
    __builtin_trap();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const alicebench::SpecFormat format =
      (data[0] & 1) != 0 ? alicebench::SpecFormat::kJson : alicebench::SpecFormat::kToml;
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  alicebench::ParseOptions no_files;
  no_files.resolve_files = false;
  absl::StatusOr<alicebench::v1::ExperimentSpec> spec =
      alicebench::ParseSpec(text, format, no_files);
  if (!spec.ok()) {
    CheckRefusal(spec.status());
    return 0;
  }
  // No spelling of a file reference gets past a parser that opens no file.
  if (!spec->disturbance().csv_path().empty()) __builtin_trap();
  if (absl::Status s = alicebench::ValidateSpec(*spec); !s.ok()) {
    CheckRefusal(s);
    return 0;
  }
  absl::StatusOr<std::shared_ptr<const alicebench::Experiment>> e =
      alicebench::Experiment::Create(*spec, /*prepare=*/false);
  if (!e.ok()) {
    CheckRefusal(e.status());
    return 0;
  }
  if (static_cast<int64_t>((*e)->checkpoints().size()) > alicebench::kMaxCheckpoints + 1) {
    __builtin_trap();  // the grid always ends at T, which may add one point
  }
  if (spec->horizon() <= kMaxFuzzHorizon && spec->system().a().rows() <= kMaxFuzzDimension) {
    (void)(*e)->Prepare();
  }
  {
    // The canonical bytes must parse back to the same spec (the server stores them).
    alicebench::v1::ExperimentSpec back;
    if (!back.ParseFromString(alicebench::CanonicalBytes(*spec)) ||
        alicebench::SpecHash(back) != alicebench::SpecHash(*spec)) {
      __builtin_trap();
    }
  }
  return 0;
}
