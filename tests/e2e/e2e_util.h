// Helpers of the end-to-end tests: temporary directories, small specs, a server on an
// ephemeral loopback port with a real SQLite file, and the standard health check called with
// raw bytes (Debian ships no grpc.health.v1 stubs).
#ifndef ALICEBENCH_TESTS_E2E_E2E_UTIL_H_
#define ALICEBENCH_TESTS_E2E_E2E_UTIL_H_

#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "alicebench/v1/service.pb.h"
#include "grpcpp/generic/generic_stub.h"
#include "grpcpp/grpcpp.h"
#include "gtest/gtest.h"
#include "worker/model/spec_io.h"

namespace alicebench::testing {

class TempDir {
 public:
  TempDir() {
    std::random_device rd;
    path_ = std::filesystem::temp_directory_path() /
            absl::StrCat("alicebench-e2e-", getpid(), "-", rd());
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    if (std::getenv("ALICEBENCH_KEEP_TMP") == nullptr) std::filesystem::remove_all(path_, ec);
  }
  std::string File(const std::string& name) const { return (path_ / name).string(); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// Dean et al.'s marginally unstable system (SPEC section 4) with Alice and the optimal gain:
// small enough to run in a fraction of a second.
inline std::string SmallSpecToml(int64_t trials, int64_t horizon, uint64_t seed = 7,
                                 const std::string& extra_algorithm = "") {
  return absl::StrCat(R"(name = "e2e"
horizon = )", horizon, R"(
trials = )", trials, R"(
seed = )", seed, R"(
[system]
A = [[1.01, 0.01, 0.0], [0.01, 1.01, 0.01], [0.0, 0.01, 1.01]]
B = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
[disturbance]
sigma = [1.0, 1.0, 1.0]
[cost]
convention = "ALICE"
eta = 10.0
beta = 1.0
[[algorithms]]
label = "alice"
[algorithms.alice]
[[algorithms]]
label = "optimal"
optimal = {}
)",
                      extra_algorithm);
}

inline v1::ExperimentSpec SmallSpec(int64_t trials, int64_t horizon, uint64_t seed = 7) {
  absl::StatusOr<v1::ExperimentSpec> s =
      ParseSpec(SmallSpecToml(trials, horizon, seed), SpecFormat::kToml);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *s : v1::ExperimentSpec();
}

inline std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// One line of a spec corpus's MANIFEST (tests/data/bad_specs, tests/data/hostile_specs): the
// file, the code CreateJob must answer, and the prefix of the field its BadRequest must name.
struct ManifestEntry {
  std::string file;
  absl::StatusCode code;
  std::string field;
};

// "file CODE field [# what it tries]" per line; '#' starts a comment. CODE is
// INVALID_ARGUMENT or RESOURCE_EXHAUSTED (a bad line is a test failure).
inline std::vector<ManifestEntry> ReadManifest(const std::string& dir) {
  std::vector<ManifestEntry> out;
  std::ifstream in(dir + "/MANIFEST");
  std::string line;
  while (std::getline(in, line)) {
    line = line.substr(0, line.find('#'));
    std::vector<std::string> f = absl::StrSplit(line, ' ', absl::SkipEmpty());
    if (f.empty()) continue;
    if (f.size() != 3) {
      ADD_FAILURE() << "bad MANIFEST line: " << line;
      continue;
    }
    absl::StatusCode code = absl::StatusCode::kUnknown;
    if (f[1] == "INVALID_ARGUMENT") code = absl::StatusCode::kInvalidArgument;
    if (f[1] == "RESOURCE_EXHAUSTED") code = absl::StatusCode::kResourceExhausted;
    EXPECT_NE(code, absl::StatusCode::kUnknown) << line;
    out.push_back({f[0], code, f[2]});
  }
  return out;
}

// grpc.health.v1.Health/Check for the whole server (service ""): the ServingStatus number
// (1 SERVING, 2 NOT_SERVING), or -1 when the call failed. The request is the empty message;
// the response is field 1 (varint).
inline int HealthStatus(const std::string& address, std::string* error = nullptr) {
  auto channel = grpc::CreateChannel(address, grpc::InsecureChannelCredentials());
  grpc::GenericStub stub(channel);
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
  // HealthCheckRequest{service: ""} serialises to zero bytes; a default ByteBuffer is not a
  // message at all, so build one from an empty slice.
  grpc::Slice empty;
  grpc::ByteBuffer request(&empty, 1), response;
  // The call runs on this thread's completion queue: the callback API would hand the caller's
  // state to a gRPC thread inside the uninstrumented libgrpc, which ThreadSanitizer reports as
  // a race (tests/sanitizers/README.md).
  grpc::CompletionQueue cq;
  std::unique_ptr<grpc::GenericClientAsyncResponseReader> call =
      stub.PrepareUnaryCall(&ctx, "/grpc.health.v1.Health/Check", request, &cq);
  call->StartCall();
  grpc::Status s;
  call->Finish(&response, &s, call.get());
  void* tag = nullptr;
  bool ok = false;
  cq.Next(&tag, &ok);  // Finish's tag: the call has ended, by its deadline at the latest
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  if (!s.ok()) {
    if (error != nullptr) *error = s.error_message();
    return -1;
  }
  std::vector<grpc::Slice> slices;
  (void)response.Dump(&slices);
  std::string bytes;
  for (const grpc::Slice& sl : slices) {
    bytes.append(reinterpret_cast<const char*>(sl.begin()), sl.size());
  }
  if (bytes.empty()) return 0;  // UNKNOWN (proto3 default)
  if (bytes.size() == 2 && bytes[0] == 0x08) return bytes[1];
  return -1;
}

}  // namespace alicebench::testing

#endif  // ALICEBENCH_TESTS_E2E_E2E_UTIL_H_
