// The platform a run's numbers come from (issue 13): what can change a trial's bits without a
// change of the code. Compiler and flags (baked in by CMake), the CPU model and its x86-64 ISA
// level (from CPUID, else /proc/cpuinfo), the versions of Eigen and TBB, the BLAS behind
// libblas.so.3 and the SDP libraries as this process loaded them. A regression verdict reads it to
// tell an environment change (a new BLAS moved the reference arm too) from a regression of an
// algorithm.
#ifndef ALICEBENCH_SERVER_FINGERPRINT_H_
#define ALICEBENCH_SERVER_FINGERPRINT_H_

#include <cstdint>
#include <map>
#include <string>

namespace alicebench {

struct PlatformFingerprint {
  // Sorted by key: "blas", "compiler", "cpu.isa_level", "cpu.model", "cxx_flags", "eigen",
  // "sdp.csdp", "sdp.sdpa", "tbb" (a value that cannot be found is "unknown").
  std::map<std::string, std::string> values;
  uint64_t digest = 0;  // FNV-1a 64 over "key=value\n" of every entry, in key order
};

// Computed once per process (the first call reads /proc/cpuinfo and the loaded libraries).
const PlatformFingerprint& ThisPlatform();

// "x86-64-v1" .. "x86-64-v4": the highest level of the x86-64 psABI whose every feature is in
// `flags` (the "flags" line of /proc/cpuinfo, space separated); "unknown" when not even v1's.
// cpu.isa_level uses it where the compiler cannot ask CPUID (fingerprint.cc).
std::string X86IsaLevel(const std::string& flags);

// FNV-1a 64 over "key=value\n" of every entry, in key order.
uint64_t FingerprintDigest(const std::map<std::string, std::string>& values);

}  // namespace alicebench

#endif  // ALICEBENCH_SERVER_FINGERPRINT_H_
