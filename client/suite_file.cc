#include "client/suite_file.h"

#include <toml++/toml.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/report.h"
#include "worker/common/field_error.h"

namespace alicebench {
namespace {

// The cell thresholds a suite file may leave out: a 5% change of the median matters, at the
// 5% level.
constexpr double kDefaultDelta = 0.05;
constexpr double kDefaultAlpha = 0.05;

absl::Status Bad(const std::string& field, const std::string& what) {
  return FieldError(absl::StatusCode::kInvalidArgument, field, what);
}

const char* TypeName(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::string:
      return "a string";
    case toml::node_type::integer:
      return "an integer";
    case toml::node_type::floating_point:
      return "a number";
    case toml::node_type::boolean:
      return "a boolean";
    case toml::node_type::array:
      return "an array";
    case toml::node_type::table:
      return "a table";
    default:
      return "a date or time";
  }
}

// Every key of `t` must be one of `known`.
absl::Status OnlyKeys(const toml::table& t, const std::string& prefix,
                      const std::set<std::string>& known) {
  for (const auto& [k, v] : t) {
    const std::string key(k.str());
    if (known.count(key) == 0) {
      return Bad(absl::StrCat(prefix, key),
                 absl::StrCat("unknown key (expected one of ", absl::StrJoin(known, ", "), ")"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> GetString(const toml::table& t, const std::string& key,
                                      const std::string& field, bool required) {
  const toml::node* n = t.get(key);
  if (n == nullptr) {
    if (required) return Bad(field, "required");
    return std::string();
  }
  if (!n->is_string()) return Bad(field, absl::StrCat("expected a string, got ", TypeName(*n)));
  return std::string(n->as_string()->get());
}

absl::StatusOr<int64_t> GetInt(const toml::table& t, const std::string& key,
                               const std::string& field, int64_t dflt) {
  const toml::node* n = t.get(key);
  if (n == nullptr) return dflt;
  if (!n->is_integer()) return Bad(field, absl::StrCat("expected an integer, got ", TypeName(*n)));
  return n->as_integer()->get();
}

absl::StatusOr<double> GetDouble(const toml::table& t, const std::string& key,
                                 const std::string& field, double dflt) {
  const toml::node* n = t.get(key);
  if (n == nullptr) return dflt;
  if (n->is_integer()) return static_cast<double>(n->as_integer()->get());
  if (!n->is_floating_point()) {
    return Bad(field, absl::StrCat("expected a number, got ", TypeName(*n)));
  }
  return n->as_floating_point()->get();
}

// The array of tables `key` (required, non-empty).
absl::StatusOr<const toml::array*> GetTables(const toml::table& root, const std::string& key) {
  const toml::node* n = root.get(key);
  if (n == nullptr) return Bad(key, absl::StrCat("required: at least one [[", key, "]]"));
  const toml::array* a = n->as_array();
  if (a == nullptr || a->empty()) {
    return Bad(key, absl::StrCat("expected an array of tables ([[", key, "]])"));
  }
  for (size_t i = 0; i < a->size(); ++i) {
    if (!(*a)[i].is_table()) {
      return Bad(absl::StrCat(key, "[", i, "]"),
                 absl::StrCat("expected a table, got ", TypeName((*a)[i])));
    }
  }
  return a;
}

}  // namespace

absl::StatusOr<v1::Suite> ParseSuite(std::string_view text, const std::string& dir,
                                     const SpecFileReader& read_spec) {
  toml::table root;
  try {
    root = toml::parse(text, std::string_view("suite.toml"));
  } catch (const toml::parse_error& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("TOML syntax error at line ", e.source().begin.line, ", column ",
                     e.source().begin.column, ": ", std::string(e.description())));
  }
  if (absl::Status s =
          OnlyKeys(root, "", {"name", "description", "reference_arms", "specs", "cells"});
      !s.ok()) {
    return s;
  }
  v1::Suite suite;
  absl::StatusOr<std::string> name = GetString(root, "name", "name", true);
  if (!name.ok()) return name.status();
  suite.set_name(*name);
  absl::StatusOr<std::string> description = GetString(root, "description", "description", false);
  if (!description.ok()) return description.status();
  suite.set_description(*description);
  if (const toml::node* arms = root.get("reference_arms")) {
    const toml::array* a = arms->as_array();
    if (a == nullptr) return Bad("reference_arms", "expected an array of algorithm labels");
    for (size_t i = 0; i < a->size(); ++i) {
      if (!(*a)[i].is_string()) {
        return Bad(absl::StrCat("reference_arms[", i, "]"),
                   absl::StrCat("expected a string, got ", TypeName((*a)[i])));
      }
      suite.add_reference_arms(std::string((*a)[i].as_string()->get()));
    }
  }

  absl::StatusOr<const toml::array*> specs = GetTables(root, "specs");
  if (!specs.ok()) return specs.status();
  for (size_t i = 0; i < (*specs)->size(); ++i) {
    const toml::table& t = *(**specs)[i].as_table();
    const std::string field = absl::StrCat("specs[", i, "]");
    if (absl::Status s = OnlyKeys(t, field + ".", {"name", "file", "trials", "horizon"}); !s.ok()) {
      return s;
    }
    absl::StatusOr<std::string> file = GetString(t, "file", field + ".file", true);
    if (!file.ok()) return file.status();
    absl::StatusOr<std::string> spec_name = GetString(t, "name", field + ".name", false);
    if (!spec_name.ok()) return spec_name.status();
    absl::StatusOr<int64_t> trials = GetInt(t, "trials", field + ".trials", 0);
    if (!trials.ok()) return trials.status();
    absl::StatusOr<int64_t> horizon = GetInt(t, "horizon", field + ".horizon", 0);
    if (!horizon.ok()) return horizon.status();
    if (*trials < 0) return Bad(field + ".trials", "negative");
    if (*horizon < 0) return Bad(field + ".horizon", "negative");
    const std::filesystem::path path = std::filesystem::path(dir) / *file;
    absl::StatusOr<v1::ExperimentSpec> spec = read_spec(path.string());
    if (!spec.ok()) {
      return Bad(field + ".file", absl::StrCat(path.string(), ": ", spec.status().message()));
    }
    if (*trials > 0) spec->set_trials(*trials);
    if (*horizon > 0) spec->set_horizon(*horizon);
    v1::SuiteSpec* out = suite.add_specs();
    out->set_name(spec_name->empty() ? std::filesystem::path(*file).stem().string() : *spec_name);
    *out->mutable_spec() = std::move(*spec);
  }

  absl::StatusOr<const toml::array*> cells = GetTables(root, "cells");
  if (!cells.ok()) return cells.status();
  for (size_t i = 0; i < (*cells)->size(); ++i) {
    const toml::table& t = *(**cells)[i].as_table();
    const std::string field = absl::StrCat("cells[", i, "]");
    if (absl::Status s = OnlyKeys(t, field + ".",
                                  {"spec", "algorithm", "metric", "checkpoint", "delta", "alpha"});
        !s.ok()) {
      return s;
    }
    v1::Cell* c = suite.add_cells();
    absl::StatusOr<std::string> spec = GetString(t, "spec", field + ".spec", true);
    if (!spec.ok()) return spec.status();
    c->set_spec(*spec);
    absl::StatusOr<std::string> algorithm = GetString(t, "algorithm", field + ".algorithm", true);
    if (!algorithm.ok()) return algorithm.status();
    c->set_algorithm(*algorithm);
    absl::StatusOr<std::string> metric = GetString(t, "metric", field + ".metric", false);
    if (!metric.ok()) return metric.status();
    v1::Metric m = v1::REGRET_PATH;
    if (!metric->empty() && !ParseMetric(*metric, &m)) {
      return Bad(field + ".metric", absl::StrCat("\"", *metric,
                                                 "\": expected regret_path, regret_avg, cum_cost, "
                                                 "state_norm2, state_norminf or input_norm2"));
    }
    c->set_metric(m);
    absl::StatusOr<int64_t> checkpoint = GetInt(t, "checkpoint", field + ".checkpoint", 0);
    if (!checkpoint.ok()) return checkpoint.status();
    if (*checkpoint < 0) return Bad(field + ".checkpoint", "negative");
    c->set_checkpoint(*checkpoint);
    absl::StatusOr<double> delta = GetDouble(t, "delta", field + ".delta", kDefaultDelta);
    if (!delta.ok()) return delta.status();
    c->set_delta(*delta);
    absl::StatusOr<double> alpha = GetDouble(t, "alpha", field + ".alpha", kDefaultAlpha);
    if (!alpha.ok()) return alpha.status();
    c->set_alpha(*alpha);
  }
  return suite;
}

absl::StatusOr<v1::Suite> ParseSuiteFile(const std::string& path, const SpecFileReader& read_spec) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": not a regular file"));
  }
  std::ifstream in(path, std::ios::binary);
  std::stringstream buf;
  buf << in.rdbuf();
  if (!in) return absl::InvalidArgumentError(absl::StrCat(path, ": cannot read"));
  const std::string dir = std::filesystem::path(path).parent_path().string();
  absl::StatusOr<v1::Suite> suite = ParseSuite(buf.str(), dir.empty() ? "." : dir, read_spec);
  if (!suite.ok()) {
    absl::Status s(suite.status().code(), absl::StrCat(path, ": ", suite.status().message()));
    if (std::optional<FieldErrorInfo> f = GetFieldError(suite.status())) {
      s.SetPayload(kFieldErrorTypeUrl, *suite.status().GetPayload(kFieldErrorTypeUrl));
    }
    return s;
  }
  return suite;
}

}  // namespace alicebench
