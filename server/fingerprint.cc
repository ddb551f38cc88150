#include "server/fingerprint.h"

#include <dlfcn.h>
#include <link.h>

#include <Eigen/Core>
#include <climits>
#include <cstdlib>
#include <fstream>
#include <set>
#include <string_view>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "oneapi/tbb/version.h"
#include "worker/common/fnv.h"

// Baked in by server/CMakeLists.txt for this file.
#ifndef ALICEBENCH_CXX_FLAGS
#error "ALICEBENCH_CXX_FLAGS must be defined by the build"
#endif
#ifndef ALICEBENCH_SDPA_LIBRARY
#error "ALICEBENCH_SDPA_LIBRARY must be defined by the build"
#endif

namespace alicebench {
namespace {

constexpr char kUnknown[] = "unknown";

std::string Compiler() {
#if defined(__clang__)
  return absl::StrCat("clang ", __clang_version__);
#elif defined(__GNUC__)
  return absl::StrCat("gcc ", __VERSION__);
#else
  return kUnknown;
#endif
}

// The first "KEY : value" line of /proc/cpuinfo with that key.
std::string CpuInfo(absl::string_view key) {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    if (absl::StripAsciiWhitespace(absl::string_view(line).substr(0, colon)) == key) {
      return std::string(absl::StripAsciiWhitespace(absl::string_view(line).substr(colon + 1)));
    }
  }
  return "";
}

// The real path of the first loaded object whose file name contains `needle`.
std::string LoadedLibrary(const std::string& needle) {
  struct Search {
    const std::string* needle;
    std::string found;
  } search{&needle, ""};
  dl_iterate_phdr(
      [](dl_phdr_info* info, size_t, void* data) -> int {
        auto* s = static_cast<Search*>(data);
        const std::string_view name = info->dlpi_name == nullptr ? "" : info->dlpi_name;
        const size_t slash = name.rfind('/');
        const std::string_view file =
            slash == std::string_view::npos ? name : name.substr(slash + 1);
        if (file.find(*s->needle) == std::string_view::npos) return 0;
        char real[PATH_MAX];
        s->found = realpath(std::string(name).c_str(), real) != nullptr ? real : std::string(name);
        return 1;
      },
      &search);
  return search.found;
}

std::string Blas() {
  std::string path = LoadedLibrary("libblas.so.3");
  if (path.empty()) {
    // Not loaded (yet): what the alternatives system points libblas.so.3 at.
    char real[PATH_MAX];
    if (realpath("/etc/alternatives/libblas.so.3-x86_64-linux-gnu", real) != nullptr) path = real;
  }
  if (path.empty()) return kUnknown;
  // OpenBLAS says its version and build (e.g. "OpenBLAS 0.3.21 DYNAMIC_ARCH ... Haswell").
  using GetConfig = const char* (*)();
  if (auto f = reinterpret_cast<GetConfig>(dlsym(RTLD_DEFAULT, "openblas_get_config"))) {
    absl::StrAppend(&path, " (", f(), ")");
  }
  return path;
}

// The ISA level as CPUID reports it (what glibc's hwcaps and the compiler's runtime select),
// where GCC can ask it; /proc/cpuinfo's flags otherwise. The two can differ under a hypervisor:
// a VM of this project's build machine lists no "abm" (LZCNT) in /proc/cpuinfo while CPUID has
// it and glibc selects x86-64-v4.
std::string IsaLevel() {
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 12
  __builtin_cpu_init();
  if (__builtin_cpu_supports("x86-64-v4")) return "x86-64-v4";
  if (__builtin_cpu_supports("x86-64-v3")) return "x86-64-v3";
  if (__builtin_cpu_supports("x86-64-v2")) return "x86-64-v2";
  if (__builtin_cpu_supports("x86-64")) return "x86-64-v1";
#endif
  return X86IsaLevel(CpuInfo("flags"));
}

PlatformFingerprint Compute() {
  PlatformFingerprint p;
  auto& v = p.values;
  v["compiler"] = Compiler();
  v["cxx_flags"] = ALICEBENCH_CXX_FLAGS;
  const std::string model = CpuInfo("model name");
  v["cpu.model"] = model.empty() ? kUnknown : model;
  v["cpu.isa_level"] = IsaLevel();
  v["eigen"] =
      absl::StrCat(EIGEN_WORLD_VERSION, ".", EIGEN_MAJOR_VERSION, ".", EIGEN_MINOR_VERSION);
  v["tbb"] = absl::StrCat(TBB_VERSION_STRING, " (runtime ", TBB_runtime_version(), ")");
  v["blas"] = Blas();
  const std::string csdp = LoadedLibrary("libsdp.so");
  v["sdp.csdp"] = csdp.empty() ? kUnknown : csdp;
  v["sdp.sdpa"] = absl::StrCat("static ", ALICEBENCH_SDPA_LIBRARY);
  p.digest = FingerprintDigest(v);
  return p;
}

}  // namespace

std::string X86IsaLevel(const std::string& flags) {
  const std::vector<std::string> parts = absl::StrSplit(flags, ' ', absl::SkipEmpty());
  const std::set<std::string> have(parts.begin(), parts.end());
  auto all = [&](std::initializer_list<const char*> need) {
    for (const char* f : need) {
      if (have.count(f) == 0) return false;
    }
    return true;
  };
  // The x86-64 psABI's levels, in /proc/cpuinfo's names (pni is SSE3; LZCNT is abm or lzcnt).
  if (!all({"lm", "cmov", "cx8", "fpu", "fxsr", "mmx", "syscall", "sse", "sse2"})) return kUnknown;
  if (!all({"cx16", "lahf_lm", "popcnt", "pni", "sse4_1", "sse4_2", "ssse3"})) return "x86-64-v1";
  if (!all({"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "movbe", "xsave"}) ||
      (have.count("abm") == 0 && have.count("lzcnt") == 0)) {
    return "x86-64-v2";
  }
  if (!all({"avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"})) return "x86-64-v3";
  return "x86-64-v4";
}

uint64_t FingerprintDigest(const std::map<std::string, std::string>& values) {
  uint64_t h = kFnvOffset;
  for (const auto& [k, val] : values) h = FnvBytes(absl::StrCat(k, "=", val, "\n"), h);
  return h;
}

const PlatformFingerprint& ThisPlatform() {
  static const PlatformFingerprint p = Compute();
  return p;
}

}  // namespace alicebench
