// Spec files -> ExperimentSpec (worker/model/spec_io.h). Validation lives in worker/model/validate.cc.
//
// The pipeline: TOML (toml++) or JSON (nlohmann) -> an ordered JSON tree -> a walk against the
// protobuf descriptors of v1::ExperimentSpec that reports unknown fields, wrong types and
// non-finite numbers with their field path and turns nested arrays into Matrix messages ->
// protobuf's JsonStringToMessage on the normalised tree -> the EXPLICIT disturbance CSV, if any,
// loaded into disturbance.sequence. The third-party parsers throw; every exception is caught in
// this file, so ParseSpec itself never throws.
#include "worker/model/spec_io.h"

#include <fcntl.h>
#include <google/protobuf/descriptor.h>
#include <google/protobuf/descriptor.pb.h>
#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <google/protobuf/util/json_util.h>
#include <sys/stat.h>
#include <toml++/toml.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <sstream>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/strip.h"
#include "worker/common/field_error.h"
#include "worker/common/fnv.h"
#include "worker/common/status_macros.h"
#include "worker/model/quote.h"
#include "worker/model/validate.h"

namespace alicebench {
namespace {

namespace pb = google::protobuf;
// Ordered, so that "the first error" is the first one in the document.
using Json = nlohmann::ordered_json;

// A spec is a few kilobytes; long disturbance sequences belong in a CSV file. A larger file is
// almost certainly not a spec, and reading it whole could exhaust the client's memory.
constexpr std::uintmax_t kMaxSpecFileBytes = 64u << 20;
// 1e7 steps (kMaxHorizon) x 3 columns x ~25 characters is about 750 MB; a CSV beyond this is far
// outside anything a job can use (kMaxTrialSteps) and is refused before it is read.
constexpr std::uintmax_t kMaxCsvFileBytes = 2ull << 30;

constexpr char kMatrixType[] = "alicebench.v1.Matrix";
constexpr char kSweepValueType[] = "alicebench.v1.SweepValue";

constexpr char kFileReferenceRefused[] =
    "names a file; this parser opens no file (a server never does): send the data itself "
    "(alicebench submit reads the file on the client and sends the sequence)";

// The TOML and JSON parsers' own messages quote the input around an error ("last read:
// '...'"): kept to this many characters, escaped.
constexpr size_t kMaxParserMessageChars = 200;

// Debian's Abseil has its own string_view (not std::string_view): convert at the boundary.
absl::string_view Sv(std::string_view s) { return absl::string_view(s.data(), s.size()); }

absl::Status Error(const std::string& path, absl::string_view message) {
  return FieldError(absl::StatusCode::kInvalidArgument, path.empty() ? "(root)" : path,
                    std::string(message));
}

std::string Child(const std::string& path, std::string_view key) {
  return path.empty() ? std::string(key) : absl::StrCat(path, ".", Sv(key));
}

std::string Index(const std::string& path, size_t i) { return absl::StrCat(path, "[", i, "]"); }

// "a table", "an array", ... for messages like "expected a number, got a string".
std::string Kind(const Json& v) {
  switch (v.type()) {
    case Json::value_t::object:
      return "a table";
    case Json::value_t::array:
      return "an array";
    case Json::value_t::string:
      return absl::StrCat("a string (", QuoteInput(v.get_ref<const std::string&>()), ")");
    case Json::value_t::boolean:
      return "a boolean";
    case Json::value_t::number_integer:
    case Json::value_t::number_unsigned:
      return "an integer";
    case Json::value_t::number_float:
      return "a number";
    case Json::value_t::null:
      return "null";
    default:
      return "an unsupported value";
  }
}

std::string FormatDouble(double x) {
  std::ostringstream os;
  os.precision(17);
  os << x;
  return os.str();
}

// protobuf's JSON parser accepts these strings for double fields; a spec must not.
bool IsNonFiniteSpelling(std::string_view s) {
  const std::string lower = absl::AsciiStrToLower(Sv(s));
  for (const char* w :
       {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"}) {
    if (lower == w) return true;
  }
  return false;
}

// ---------------------------------------------------------------------------------------------
// The descriptor walk.

class Walker {
 public:
  explicit Walker(bool resolve_files) : resolve_files_(resolve_files) {}

  absl::Status Message(const pb::Descriptor* d, const Json& in, const std::string& path,
                       Json* out) {
    if (!in.is_object()) return Error(path, absl::StrCat("expected a table, got ", Kind(in)));
    *out = Json::object();
    std::vector<std::pair<const pb::FieldDescriptor*, std::string>> seen;  // field, key used
    for (const auto& [key, value] : in.items()) {
      const pb::FieldDescriptor* f = FindField(d, key);
      if (f == nullptr) {
        std::vector<std::string> known;
        for (int i = 0; i < d->field_count(); ++i) known.push_back(d->field(i)->name());
        // The key is input: escaped and bounded like any quote of it.
        return Error(Child(path, EscapeText(key, kMaxQuotedChars, /*escape_quotes=*/false)),
                     absl::StrCat("unknown field; known: ", absl::StrJoin(known, ", ")));
      }
      const std::string field_path = Child(path, f->name());
      // By the field's descriptor, not its key: every spelling protobuf accepts ("csv_path",
      // "csvPath") resolves to the same field, and a future file-like field needs only the
      // option in spec.proto.
      if (!resolve_files_ && f->options().GetExtension(v1::file_reference)) {
        return Error(field_path, kFileReferenceRefused);
      }
      for (const auto& [other, other_key] : seen) {
        if (other == f) {
          return Error(field_path, absl::StrCat("given twice (as ", QuoteInput(other_key), " and ",
                                                QuoteInput(key), ")"));
        }
      }
      if (value.is_null()) continue;  // null means absent, as in protobuf's JSON mapping
      if (const pb::OneofDescriptor* o = f->real_containing_oneof(); o != nullptr) {
        for (const auto& [other, other_key] : seen) {
          if (other->real_containing_oneof() == o) {  // `seen` holds non-null fields only
            return Error(field_path,
                         absl::StrCat("only one of the ", o->name(), " fields may be set; ",
                                      other->name(), " is set too"));
          }
        }
      }
      seen.emplace_back(f, key);
      Json converted;
      AB_RETURN_IF_ERROR(Field(f, value, field_path, &converted));
      (*out)[f->name()] = std::move(converted);
    }
    return absl::OkStatus();
  }

 private:
  bool resolve_files_;

  static const pb::FieldDescriptor* FindField(const pb::Descriptor* d, const std::string& key) {
    if (const pb::FieldDescriptor* f = d->FindFieldByName(key); f != nullptr) return f;
    for (int i = 0; i < d->field_count(); ++i) {
      if (d->field(i)->json_name() == key) return d->field(i);
    }
    return nullptr;
  }

  absl::Status Field(const pb::FieldDescriptor* f, const Json& v, const std::string& path,
                     Json* out) {
    if (f->is_repeated()) {
      if (!v.is_array()) return Error(path, absl::StrCat("expected an array, got ", Kind(v)));
      *out = Json::array();
      for (size_t i = 0; i < v.size(); ++i) {
        Json element;
        AB_RETURN_IF_ERROR(Single(f, v[i], Index(path, i), &element));
        out->push_back(std::move(element));
      }
      return absl::OkStatus();
    }
    return Single(f, v, path, out);
  }

  absl::Status Single(const pb::FieldDescriptor* f, const Json& v, const std::string& path,
                      Json* out) {
    if (f->type() == pb::FieldDescriptor::TYPE_MESSAGE) {
      if (f->message_type()->full_name() == kMatrixType) return MatrixValue(f, v, path, out);
      if (f->message_type()->full_name() == kSweepValueType) return SweepValueOf(f, v, path, out);
      return Message(f->message_type(), v, path, out);
    }
    return Scalar(f, v, path, out);
  }

  // A matrix is written as rows of numbers: [[1, 0], [0, 1]]. The message form
  // {rows, cols, data} (what MessageToJsonString writes) is accepted too; ValidateSpec checks
  // that its data has rows * cols entries.
  absl::Status MatrixValue(const pb::FieldDescriptor* f, const Json& v, const std::string& path,
                           Json* out) {
    if (v.is_object()) return Message(f->message_type(), v, path, out);
    if (!v.is_array()) {
      return Error(path, absl::StrCat("expected a matrix (an array of rows), got ", Kind(v)));
    }
    if (v.empty()) return Error(path, "empty matrix; give at least one row");
    size_t cols = 0;
    Json data = Json::array();
    for (size_t r = 0; r < v.size(); ++r) {
      const Json& row = v[r];
      if (!row.is_array()) {
        return Error(path, absl::StrCat("row ", r + 1, " is ", Kind(row),
                                        "; expected a row (an array of numbers)"));
      }
      if (row.empty()) return Error(path, absl::StrCat("row ", r + 1, " is empty"));
      if (r == 0) cols = row.size();
      if (row.size() != cols) {
        return Error(path,
                     absl::StrCat("row ", r + 1, " has ", row.size(), " entries, expected ", cols));
      }
      for (size_t c = 0; c < cols; ++c) {
        const Json& e = row[c];
        const std::string where = absl::StrCat("row ", r + 1, ", column ", c + 1);
        if (!e.is_number()) {
          if (e.is_string() && IsNonFiniteSpelling(e.get_ref<const std::string&>())) {
            return Error(path, absl::StrCat(where, " is not finite (", Kind(e), ")"));
          }
          return Error(path, absl::StrCat(where, " is ", Kind(e), ", expected a number"));
        }
        const double x = e.get<double>();
        if (!std::isfinite(x)) {
          return Error(path, absl::StrCat(where, " is not finite (", FormatDouble(x), ")"));
        }
        data.push_back(x);
      }
    }
    *out = Json::object();
    (*out)["rows"] = v.size();
    (*out)["cols"] = cols;
    (*out)["data"] = std::move(data);
    return absl::OkStatus();
  }

  // A sweep's value is written bare: a number, an integer, a string (an enum value's name) or a
  // boolean; ExpandSweeps checks it against the field it sets. The message form
  // {number = 1.2} is accepted too.
  absl::Status SweepValueOf(const pb::FieldDescriptor* f, const Json& v, const std::string& path,
                            Json* out) {
    if (v.is_object()) return Message(f->message_type(), v, path, out);
    *out = Json::object();
    if (v.is_number_float()) {
      const double x = v.get<double>();
      if (!std::isfinite(x)) {
        return Error(path,
                     absl::StrCat("not finite (", FormatDouble(x), "); numbers must be finite"));
      }
      (*out)["number"] = x;
    } else if (v.is_number_unsigned()) {
      if (v.get<uint64_t>() > static_cast<uint64_t>(std::numeric_limits<int64_t>::max())) {
        return Error(path, absl::StrCat(v.get<uint64_t>(), " is out of range for int64"));
      }
      (*out)["integer"] = std::to_string(v.get<uint64_t>());
    } else if (v.is_number_integer()) {
      (*out)["integer"] = std::to_string(v.get<int64_t>());
    } else if (v.is_string()) {
      if (IsNonFiniteSpelling(v.get_ref<const std::string&>())) {
        return Error(path, absl::StrCat("not finite (", Kind(v), "); numbers must be finite"));
      }
      (*out)["name"] = v;
    } else if (v.is_boolean()) {
      (*out)["boolean"] = v;
    } else {
      return Error(path, absl::StrCat("expected a number, an integer, an enum value's name or a "
                                      "boolean, got ",
                                      Kind(v)));
    }
    return absl::OkStatus();
  }

  absl::Status Scalar(const pb::FieldDescriptor* f, const Json& v, const std::string& path,
                      Json* out) {
    switch (f->cpp_type()) {
      case pb::FieldDescriptor::CPPTYPE_DOUBLE:
      case pb::FieldDescriptor::CPPTYPE_FLOAT: {
        if (!v.is_number()) {
          if (v.is_string() && IsNonFiniteSpelling(v.get_ref<const std::string&>())) {
            return Error(path, absl::StrCat("not finite (", Kind(v), "); numbers must be finite"));
          }
          return Error(path, absl::StrCat("expected a number, got ", Kind(v)));
        }
        const double x = v.get<double>();
        if (!std::isfinite(x)) {
          return Error(path,
                       absl::StrCat("not finite (", FormatDouble(x), "); numbers must be finite"));
        }
        if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_FLOAT &&
            std::fabs(x) > std::numeric_limits<float>::max()) {
          return Error(path, "out of range for a float");
        }
        *out = x;
        return absl::OkStatus();
      }
      case pb::FieldDescriptor::CPPTYPE_INT32:
      case pb::FieldDescriptor::CPPTYPE_INT64:
      case pb::FieldDescriptor::CPPTYPE_UINT32:
      case pb::FieldDescriptor::CPPTYPE_UINT64:
        return Integer(f, v, path, out);
      case pb::FieldDescriptor::CPPTYPE_BOOL:
        if (!v.is_boolean()) return Error(path, absl::StrCat("expected a boolean, got ", Kind(v)));
        *out = v;
        return absl::OkStatus();
      case pb::FieldDescriptor::CPPTYPE_STRING:
        if (!v.is_string()) return Error(path, absl::StrCat("expected a string, got ", Kind(v)));
        *out = v;
        return absl::OkStatus();
      case pb::FieldDescriptor::CPPTYPE_ENUM:
        return Enum(f->enum_type(), v, path, out);
      case pb::FieldDescriptor::CPPTYPE_MESSAGE:
        break;  // handled by Single
    }
    return Error(path, "unsupported field type");
  }

  // Integers: a number with an integral value (TOML integers, JSON 1000 or 1e3) or a decimal
  // string (protobuf's JSON form of 64-bit integers), range-checked for the field's type.
  static absl::Status Integer(const pb::FieldDescriptor* f, const Json& v, const std::string& path,
                              Json* out) {
    __int128 value = 0;
    if (v.is_number_unsigned()) {
      value = v.get<uint64_t>();
    } else if (v.is_number_integer()) {
      value = v.get<int64_t>();
    } else if (v.is_number_float()) {
      const double x = v.get<double>();
      if (!std::isfinite(x)) return Error(path, absl::StrCat("not finite (", FormatDouble(x), ")"));
      if (x != std::floor(x)) {
        return Error(path, absl::StrCat("expected an integer, got ", FormatDouble(x)));
      }
      if (std::fabs(x) >= 0x1p64)
        return Error(path, absl::StrCat(FormatDouble(x), " is out of range"));
      value = static_cast<__int128>(x);
    } else if (v.is_string()) {
      const std::string& s = v.get_ref<const std::string&>();
      const bool negative = !s.empty() && s[0] == '-';
      const char* begin = s.data() + (negative ? 1 : 0);
      const char* end = s.data() + s.size();
      uint64_t magnitude = 0;
      const auto [ptr, ec] = std::from_chars(begin, end, magnitude);
      if (begin == end || ec != std::errc() || ptr != end) {
        return Error(path, absl::StrCat("expected an integer, got ", Kind(v)));
      }
      value = negative ? -static_cast<__int128>(magnitude) : static_cast<__int128>(magnitude);
    } else {
      return Error(path, absl::StrCat("expected an integer, got ", Kind(v)));
    }
    const auto [lo, hi, type] = IntegerRangeOf(f);
    if (value < lo || value > hi) {
      const bool neg = value < 0;
      const unsigned __int128 mag =
          neg ? -static_cast<unsigned __int128>(value) : static_cast<unsigned __int128>(value);
      std::string digits;
      for (unsigned __int128 r = mag; r != 0; r /= 10)
        digits.push_back(static_cast<char>('0' + r % 10));
      std::reverse(digits.begin(), digits.end());
      return Error(path, absl::StrCat(neg ? "-" : "", digits, " is out of range for ", type));
    }
    // 64-bit integers go to protobuf as decimal strings (exact, unlike JSON numbers).
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_UINT64) {
      *out = std::to_string(static_cast<uint64_t>(value));
    } else if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_INT64) {
      *out = std::to_string(static_cast<int64_t>(value));
    } else {
      *out = static_cast<int64_t>(value);
    }
    return absl::OkStatus();
  }

  // Enums by name ("SWITCH"); case-insensitive ("switch").
  static absl::Status Enum(const pb::EnumDescriptor* e, const Json& v, const std::string& path,
                           Json* out) {
    std::vector<std::string> known;
    for (int i = 0; i < e->value_count(); ++i) known.push_back(e->value(i)->name());
    if (!v.is_string()) {
      return Error(path,
                   absl::StrCat("expected one of ", absl::StrJoin(known, ", "), "; got ", Kind(v)));
    }
    const std::string& s = v.get_ref<const std::string&>();
    for (int i = 0; i < e->value_count(); ++i) {
      if (absl::EqualsIgnoreCase(e->value(i)->name(), s)) {
        *out = e->value(i)->name();
        return absl::OkStatus();
      }
    }
    return Error(path, absl::StrCat("unknown value ", QuoteInput(s),
                                    "; known: ", absl::StrJoin(known, ", ")));
  }
};

// ---------------------------------------------------------------------------------------------
// TOML -> JSON.

absl::Status TomlToJson(const toml::node& node, const std::string& path, Json* out) {
  switch (node.type()) {
    case toml::node_type::table: {
      const toml::table& t = *node.as_table();
      // toml++ keeps keys sorted; restore document order so errors come in reading order.
      std::vector<std::pair<const toml::key*, const toml::node*>> entries;
      for (auto&& [k, v] : t) entries.emplace_back(&k, &v);
      std::stable_sort(entries.begin(), entries.end(), [](const auto& a, const auto& b) {
        const auto& pa = a.first->source().begin;
        const auto& pb = b.first->source().begin;
        return std::tie(pa.line, pa.column) < std::tie(pb.line, pb.column);
      });
      *out = Json::object();
      for (const auto& [k, v] : entries) {
        Json child;
        AB_RETURN_IF_ERROR(TomlToJson(*v, Child(path, k->str()), &child));
        (*out)[std::string(k->str())] = std::move(child);
      }
      return absl::OkStatus();
    }
    case toml::node_type::array: {
      const toml::array& a = *node.as_array();
      *out = Json::array();
      for (size_t i = 0; i < a.size(); ++i) {
        Json child;
        AB_RETURN_IF_ERROR(TomlToJson(a[i], Index(path, i), &child));
        out->push_back(std::move(child));
      }
      return absl::OkStatus();
    }
    case toml::node_type::string:
      *out = node.as_string()->get();
      return absl::OkStatus();
    case toml::node_type::integer:
      *out = node.as_integer()->get();
      return absl::OkStatus();
    case toml::node_type::floating_point:
      *out = node.as_floating_point()->get();  // nan/inf kept: the walk names them
      return absl::OkStatus();
    case toml::node_type::boolean:
      *out = node.as_boolean()->get();
      return absl::OkStatus();
    default:
      return Error(path, "dates and times are not used by the schema");
  }
}

absl::StatusOr<Json> ParseToml(std::string_view text) {
  try {
    const toml::table root = toml::parse(text, std::string_view("spec.toml"));
    Json out;
    AB_RETURN_IF_ERROR(TomlToJson(root, "", &out));
    return out;
  } catch (const toml::parse_error& e) {
    return absl::InvalidArgumentError(absl::StrCat(
        "TOML syntax error at line ", e.source().begin.line, ", column ", e.source().begin.column,
        ": ", EscapeText(e.description(), kMaxParserMessageChars, false)));
  }
}

// JSON, with duplicate keys refused (nlohmann keeps the last one silently).
absl::StatusOr<Json> ParseJson(std::string_view text) {
  struct Frame {
    bool is_array = false;
    size_t index = 0;
    std::string key;
    std::vector<std::string> keys;
  };
  std::vector<Frame> stack;
  std::string duplicate;  // path of the first duplicate key
  auto path_of = [&stack](const std::string& key) {
    // Every enclosing container contributes its current key or index; the innermost one is
    // the object that holds the duplicate.
    std::string p;
    for (size_t i = 0; i + 1 < stack.size(); ++i) {
      const Frame& f = stack[i];
      p = f.is_array ? Index(p, f.index) : Child(p, f.key);
    }
    return Child(p, key);
  };
  auto finish_value = [&stack]() {
    if (!stack.empty() && stack.back().is_array) ++stack.back().index;
  };
  Json::parser_callback_t cb = [&](int /*depth*/, Json::parse_event_t event, Json& parsed) {
    switch (event) {
      case Json::parse_event_t::object_start:
        stack.push_back(Frame{});
        break;
      case Json::parse_event_t::array_start: {
        Frame f;
        f.is_array = true;
        stack.push_back(std::move(f));
        break;
      }
      case Json::parse_event_t::key: {
        Frame& f = stack.back();
        f.key = parsed.get<std::string>();
        if (duplicate.empty() && std::find(f.keys.begin(), f.keys.end(), f.key) != f.keys.end()) {
          duplicate = path_of(f.key);
        }
        f.keys.push_back(f.key);
        break;
      }
      case Json::parse_event_t::object_end:
      case Json::parse_event_t::array_end:
        if (!stack.empty()) stack.pop_back();
        finish_value();
        break;
      case Json::parse_event_t::value:
        finish_value();
        break;
    }
    return true;
  };
  try {
    Json out = Json::parse(text.begin(), text.end(), cb);
    if (!duplicate.empty()) {
      return Error(EscapeText(duplicate, kMaxQuotedChars, false), "duplicate key");
    }
    return out;
  } catch (const Json::parse_error& e) {
    std::string what = e.what();
    const size_t p = what.find("] ");
    if (p != std::string::npos) what = what.substr(p + 2);
    return absl::InvalidArgumentError(
        absl::StrCat("JSON syntax error: ", EscapeText(what, kMaxParserMessageChars, false)));
  } catch (const Json::exception& e) {
    std::string what = e.what();
    const size_t p = what.find("] ");
    if (p != std::string::npos) what = what.substr(p + 2);
    return absl::InvalidArgumentError(
        absl::StrCat("JSON: ", EscapeText(what, kMaxParserMessageChars, false)));
  }
}

// ---------------------------------------------------------------------------------------------
// The EXPLICIT disturbance CSV.

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  return s;
}

bool ParseDouble(std::string_view s, double* x) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  if (s.empty()) return false;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), *x);
  return ec == std::errc() && ptr == s.data() + s.size();
}

// A file named by the user, opened for reading only if it is a regular file: a FIFO would block
// the reader for ever, a device (/dev/zero) never ends. O_NONBLOCK makes the open itself return
// at once for a FIFO; fstat on the opened descriptor then decides (no race with a rename).
class RegularFile {
 public:
  // Messages start with `field` ("disturbance.csv_path: ") when it is not empty, and quote
  // the file name.
  static absl::StatusOr<RegularFile> Open(const std::string& file, const std::string& field,
                                          std::uintmax_t max_bytes) {
    const std::string lead = field.empty() ? "" : absl::StrCat(field, ": ");
    const std::string name = QuotePath(file);
    const int fd = ::open(file.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC | O_NOCTTY);
    if (fd < 0) {
      const int err = errno;
      return absl::Status(
          err == ENOENT ? absl::StatusCode::kNotFound : absl::StatusCode::kInvalidArgument,
          absl::StrCat(lead, "cannot read ", name, ": ", std::strerror(err)));
    }
    RegularFile f(fd);
    struct stat st;
    if (::fstat(fd, &st) != 0) {
      return absl::InvalidArgumentError(
          absl::StrCat(lead, "cannot read ", name, ": ", std::strerror(errno)));
    }
    if (!S_ISREG(st.st_mode)) {
      return absl::InvalidArgumentError(absl::StrCat(lead, name, " is not a regular file (it is ",
                                                     S_ISDIR(st.st_mode)    ? "a directory"
                                                     : S_ISFIFO(st.st_mode) ? "a FIFO"
                                                     : S_ISCHR(st.st_mode) || S_ISBLK(st.st_mode)
                                                         ? "a device"
                                                         : "a special file",
                                                     ")"));
    }
    if (static_cast<std::uintmax_t>(st.st_size) > max_bytes) {
      return absl::ResourceExhaustedError(
          absl::StrCat(lead, name, " has ", st.st_size, " bytes; the limit is ", max_bytes));
    }
    return f;
  }
  RegularFile(RegularFile&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
  RegularFile& operator=(RegularFile&&) = delete;
  ~RegularFile() {
    if (fd_ >= 0) ::close(fd_);
  }

  // The next line (without its '\n') into `line`; false at the end of the file. A line longer
  // than `max_line` bytes is an error (ok_ false, *too_long set).
  bool ReadLine(std::string* line, size_t max_line, bool* too_long) {
    line->clear();
    for (;;) {
      if (pos_ == len_) {
        const ssize_t r = ::read(fd_, buf_, sizeof buf_);
        if (r < 0 && errno == EINTR) continue;
        if (r < 0) {
          error_ = true;
          return false;
        }
        if (r == 0) return !line->empty();
        pos_ = 0;
        len_ = static_cast<size_t>(r);
      }
      const char* begin = buf_ + pos_;
      const char* nl = static_cast<const char*>(std::memchr(begin, '\n', len_ - pos_));
      const size_t take = nl != nullptr ? static_cast<size_t>(nl - begin) : len_ - pos_;
      if (line->size() + take > max_line) {
        *too_long = true;
        return false;
      }
      line->append(begin, take);
      pos_ += take;
      if (nl != nullptr) {
        ++pos_;
        return true;
      }
    }
  }
  bool error() const { return error_; }

  // The whole rest of the file.
  absl::StatusOr<std::string> ReadAll(const std::string& what) {
    std::string out;
    for (;;) {
      const ssize_t r = ::read(fd_, buf_, sizeof buf_);
      if (r < 0 && errno == EINTR) continue;
      if (r < 0) return absl::InternalError(absl::StrCat(what, ": read error"));
      if (r == 0) return out;
      out.append(buf_, static_cast<size_t>(r));
    }
  }

 private:
  explicit RegularFile(int fd) : fd_(fd) {}
  int fd_ = -1;
  char buf_[1 << 16];
  size_t pos_ = 0, len_ = 0;
  bool error_ = false;
};

// A CSV row holds at most kMaxDimension numbers of ~25 characters: a line far longer than that
// is not a row of this format (/dev/zero-like input must not grow one line without bound).
constexpr size_t kMaxCsvLineBytes = 64 << 10;

// One row per step, comma separated, the same number of numeric columns on every row; the first
// non-blank line may be a header (it is one when none of its fields is a number, so that a bad
// first data row is still reported); blank lines are skipped. Lines are counted from 1 as in an
// editor. Messages quote at most kMaxQuotedChars of the file name and of a field.
absl::Status LoadCsv(const std::string& file, v1::Matrix* out) {
  constexpr char kPath[] = "disturbance.csv_path";
  const std::string name = QuotePath(file);
  absl::StatusOr<RegularFile> in = RegularFile::Open(file, kPath, kMaxCsvFileBytes);
  if (!in.ok()) {
    // A spec that names a missing file is a bad spec, as for any other field.
    return in.status().code() == absl::StatusCode::kNotFound
               ? absl::InvalidArgumentError(in.status().message())
               : in.status();
  }
  out->Clear();
  std::string line;
  int64_t line_no = 0;
  int64_t rows = 0;
  size_t cols = 0;
  bool first = true;
  bool too_long = false;
  std::vector<double> values;
  while (in->ReadLine(&line, kMaxCsvLineBytes, &too_long)) {
    ++line_no;
    const std::string_view trimmed = Trim(line);
    if (trimmed.empty()) continue;
    std::vector<std::string_view> fields;
    for (std::string_view rest = trimmed;;) {
      const size_t comma = rest.find(',');
      fields.push_back(Trim(rest.substr(0, comma)));
      if (comma == std::string_view::npos) break;
      rest.remove_prefix(comma + 1);
    }
    values.assign(fields.size(), 0.0);
    size_t bad = fields.size();  // the first field that is not a number
    size_t numeric = 0;
    for (size_t c = 0; c < fields.size(); ++c) {
      if (ParseDouble(fields[c], &values[c])) {
        ++numeric;
      } else if (bad == fields.size()) {
        bad = c;
      }
    }
    const std::string where = absl::StrCat(name, " line ", line_no);
    if (first) {
      first = false;
      if (numeric == 0) continue;  // a header line: no field is a number
    }
    if (bad != fields.size()) {
      return Error(kPath, absl::StrCat(where, ": column ", bad + 1, " is not a number (",
                                       QuoteInput(fields[bad]), ")"));
    }
    if (rows == 0) {
      cols = fields.size();
      if (cols > static_cast<size_t>(kMaxDimension)) {
        return FieldError(absl::StatusCode::kResourceExhausted, kPath,
                          absl::StrCat(where, " has ", cols,
                                       " columns; the limit is kMaxDimension = ", kMaxDimension));
      }
    } else if (fields.size() != cols) {
      return Error(kPath, absl::StrCat(where, " has ", fields.size(), " columns, expected ", cols));
    }
    for (size_t c = 0; c < cols; ++c) {
      if (!std::isfinite(values[c])) {
        return Error(kPath, absl::StrCat(where, ": column ", c + 1, " is not finite (",
                                         QuoteInput(fields[c]), ")"));
      }
      out->add_data(values[c]);
    }
    if (++rows > kMaxHorizon) {
      return FieldError(absl::StatusCode::kResourceExhausted, kPath,
                        absl::StrCat(name, " has more than kMaxHorizon = ", kMaxHorizon, " rows"));
    }
  }
  if (too_long) {
    return Error(kPath, absl::StrCat(name, " line ", line_no + 1, " is longer than ",
                                     kMaxCsvLineBytes, " bytes"));
  }
  if (in->error()) return Error(kPath, absl::StrCat("error reading ", name));
  if (rows == 0) return Error(kPath, absl::StrCat(name, " has no data rows"));
  out->set_rows(static_cast<uint32_t>(rows));
  out->set_cols(static_cast<uint32_t>(cols));
  return absl::OkStatus();
}

absl::Status ResolveCsv(const std::string& base_dir, v1::ExperimentSpec* spec) {
  if (!spec->has_disturbance() || spec->disturbance().csv_path().empty()) return absl::OkStatus();
  v1::Disturbance* d = spec->mutable_disturbance();
  if (d->kind() != v1::Disturbance::EXPLICIT) {
    return Error("disturbance.csv_path", "only for kind EXPLICIT");
  }
  if (d->has_sequence()) {
    return Error("disturbance.csv_path", "give either sequence or csv_path, not both");
  }
  std::filesystem::path file(d->csv_path());
  if (file.is_relative()) file = std::filesystem::path(base_dir) / file;
  AB_RETURN_IF_ERROR(LoadCsv(file.string(), d->mutable_sequence()));
  d->clear_csv_path();
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<v1::ExperimentSpec> ParseSpec(std::string_view text, SpecFormat format,
                                             const ParseOptions& options) {
  AB_ASSIGN_OR_RETURN(const Json tree,
                      format == SpecFormat::kToml ? ParseToml(text) : ParseJson(text));
  try {
    Json normalised;
    Walker walker(options.resolve_files);
    AB_RETURN_IF_ERROR(walker.Message(v1::ExperimentSpec::descriptor(), tree, "", &normalised));
    v1::ExperimentSpec spec;
    pb::util::JsonParseOptions json_options;
    json_options.ignore_unknown_fields = false;
    const auto status = pb::util::JsonStringToMessage(normalised.dump(), &spec, json_options);
    if (!status.ok()) {
      // The walk should have caught everything protobuf refuses; report it anyway.
      return FieldError(absl::StatusCode::kInvalidArgument, "spec",
                        EscapeText(status.message().ToString(), kMaxParserMessageChars, false));
    }
    if (!options.resolve_files) {
      // The walk refused them already; this holds whatever the walk becomes.
      AB_RETURN_IF_ERROR(RefuseFileReferences(spec));
      return spec;
    }
    AB_RETURN_IF_ERROR(ResolveCsv(options.base_dir, &spec));
    return spec;
  } catch (const Json::exception& e) {
    return FieldError(absl::StatusCode::kInvalidArgument, "spec",
                      EscapeText(e.what(), kMaxParserMessageChars, false));
  }
}

absl::StatusOr<v1::ExperimentSpec> ParseSpec(std::string_view text, SpecFormat format,
                                             const std::string& base_dir) {
  ParseOptions options;
  options.base_dir = base_dir;
  return ParseSpec(text, format, options);
}

absl::StatusOr<v1::ExperimentSpec> ParseSpecFile(const std::string& path) {
  const std::filesystem::path p(path);
  const std::string ext = absl::AsciiStrToLower(p.extension().string());
  SpecFormat format;
  if (ext == ".toml") {
    format = SpecFormat::kToml;
  } else if (ext == ".json") {
    format = SpecFormat::kJson;
  } else {
    return absl::InvalidArgumentError(absl::StrCat(QuotePath(path), ": unknown spec format ",
                                                   QuoteInput(ext), "; use .toml or .json"));
  }
  std::string text;
  {
    absl::StatusOr<RegularFile> in = RegularFile::Open(path, "", kMaxSpecFileBytes);
    if (!in.ok()) {
      if (in.status().code() == absl::StatusCode::kResourceExhausted) {
        return absl::ResourceExhaustedError(
            absl::StrCat(in.status().message(), " (put long disturbance sequences in a CSV file)"));
      }
      return in.status();
    }
    AB_ASSIGN_OR_RETURN(text, in->ReadAll(QuotePath(path)));
  }
  const std::string base = p.has_parent_path() ? p.parent_path().string() : std::string(".");
  absl::StatusOr<v1::ExperimentSpec> spec = ParseSpec(text, format, base);
  if (!spec.ok()) {
    return absl::Status(spec.status().code(), absl::StrCat(path, ": ", spec.status().message()));
  }
  return spec;
}

namespace {

absl::Status RefuseFileFields(const pb::Message& m, const std::string& path) {
  const pb::Reflection* r = m.GetReflection();
  std::vector<const pb::FieldDescriptor*> fields;
  r->ListFields(m, &fields);  // the fields that are set
  for (const pb::FieldDescriptor* f : fields) {
    const std::string p = Child(path, f->name());
    if (f->options().GetExtension(v1::file_reference)) return Error(p, kFileReferenceRefused);
    if (f->cpp_type() != pb::FieldDescriptor::CPPTYPE_MESSAGE) continue;
    if (f->is_repeated()) {
      for (int i = 0; i < r->FieldSize(m, f); ++i) {
        AB_RETURN_IF_ERROR(RefuseFileFields(r->GetRepeatedMessage(m, f, i), Index(p, i)));
      }
    } else {
      AB_RETURN_IF_ERROR(RefuseFileFields(r->GetMessage(m, f), p));
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status RefuseFileReferences(const v1::ExperimentSpec& spec) {
  return RefuseFileFields(spec, "");
}

IntegerFieldRange IntegerRangeOf(const google::protobuf::FieldDescriptor* f) {
  switch (f->cpp_type()) {
    case pb::FieldDescriptor::CPPTYPE_INT32:
      return {std::numeric_limits<int32_t>::min(), std::numeric_limits<int32_t>::max(), "int32"};
    case pb::FieldDescriptor::CPPTYPE_UINT32:
      return {0, std::numeric_limits<uint32_t>::max(), "uint32"};
    case pb::FieldDescriptor::CPPTYPE_UINT64:
      return {0, std::numeric_limits<uint64_t>::max(), "uint64"};
    default:
      return {std::numeric_limits<int64_t>::min(), std::numeric_limits<int64_t>::max(), "int64"};
  }
}

std::string CanonicalBytes(const v1::ExperimentSpec& spec) {
  std::string out;
  {
    pb::io::StringOutputStream stream(&out);
    pb::io::CodedOutputStream coded(&stream);
    coded.SetSerializationDeterministic(true);
    spec.SerializeToCodedStream(&coded);
  }  // the CodedOutputStream trims `out` to the bytes written when it is destroyed
  return out;
}

uint64_t SpecHash(const v1::ExperimentSpec& spec) { return FnvBytes(CanonicalBytes(spec)); }

}  // namespace alicebench
