// libFuzzer target: what CreateJob does with spec_text from the wire, i.e. the file-reference
// guard (server/spec_guard.h), the spec parser (TOML or JSON, worker/spec_io.h) and the
// validation plus derivation (Experiment::Create). Any crash, sanitizer report, hang or
// unbounded allocation is a bug; a refused input is the expected outcome.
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

#include "server/spec_guard.h"
#include "worker/experiment.h"
#include "worker/spec_io.h"

namespace {

// Experiment::Create solves a DARE per distinct A_t (every step for a drifting A): fuzz inputs
// with long horizons would measure that cost rather than find bugs. Specs beyond these run
// through parsing and validation only.
constexpr int64_t kMaxFuzzHorizon = 2000;
constexpr int kMaxFuzzDimension = 8;

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size == 0) return 0;
  const alicebench::SpecFormat format =
      (data[0] & 1) != 0 ? alicebench::SpecFormat::kJson : alicebench::SpecFormat::kToml;
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  // The server refuses file references before parsing; the parser would open the file.
  if (!alicebench::RefuseFileReferences(text, format).ok()) return 0;
  absl::StatusOr<alicebench::v1::ExperimentSpec> spec =
      alicebench::ParseSpec(text, format, "/nonexistent");
  if (!spec.ok()) return 0;
  if (!alicebench::ValidateSpec(*spec).ok()) return 0;
  if (spec->horizon() > kMaxFuzzHorizon || spec->system().a().rows() > kMaxFuzzDimension) return 0;
  absl::StatusOr<std::shared_ptr<const alicebench::Experiment>> e =
      alicebench::Experiment::Create(*spec);
  if (e.ok()) {
    // The canonical bytes must parse back to the same spec (the server stores them).
    alicebench::v1::ExperimentSpec back;
    if (!back.ParseFromString(alicebench::CanonicalBytes(*spec)) ||
        alicebench::SpecHash(back) != alicebench::SpecHash(*spec)) {
      __builtin_trap();
    }
  }
  return 0;
}
