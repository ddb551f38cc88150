#include "server/spec_guard.h"

#include <string>
#include <string_view>

#include "nlohmann/json.hpp"
#include "toml++/toml.h"

namespace alicebench {
namespace {

constexpr char kFileKey[] = "csv_path";
// Spec documents are a few levels deep (algorithms[i].alice.x); a walk this deep has seen every
// key any valid spec can hold, and a hostile deeply nested document cannot exhaust the stack.
constexpr int kMaxDepth = 64;

absl::Status Refusal() {
  return absl::InvalidArgumentError(
      "disturbance.csv_path: the server does not open files named in a request; parse the spec "
      "on the client (alicebench submit does) and send `spec`");
}

bool JsonHasKey(const nlohmann::json& j, int depth) {
  if (depth > kMaxDepth) return false;
  if (j.is_object()) {
    for (auto it = j.begin(); it != j.end(); ++it) {
      if (it.key() == kFileKey || JsonHasKey(it.value(), depth + 1)) return true;
    }
  } else if (j.is_array()) {
    for (const auto& v : j) {
      if (JsonHasKey(v, depth + 1)) return true;
    }
  }
  return false;
}

bool TomlHasKey(const toml::node& n, int depth) {
  if (depth > kMaxDepth) return false;
  if (const toml::table* t = n.as_table()) {
    for (const auto& [k, v] : *t) {
      if (k.str() == kFileKey || TomlHasKey(v, depth + 1)) return true;
    }
  } else if (const toml::array* a = n.as_array()) {
    for (const toml::node& v : *a) {
      if (TomlHasKey(v, depth + 1)) return true;
    }
  }
  return false;
}

}  // namespace

absl::Status RefuseFileReferences(absl::string_view text, SpecFormat format) {
  const std::string_view sv(text.data(), text.size());
  if (format == SpecFormat::kJson) {
    const nlohmann::json j = nlohmann::json::parse(sv, nullptr, /*allow_exceptions=*/false);
    if (j.is_discarded()) return absl::OkStatus();
    return JsonHasKey(j, 0) ? Refusal() : absl::OkStatus();
  }
  try {
    const toml::table root = toml::parse(sv, std::string_view("spec.toml"));
    return TomlHasKey(root, 0) ? Refusal() : absl::OkStatus();
  } catch (const toml::parse_error&) {
    return absl::OkStatus();
  }
}

}  // namespace alicebench
