// ExpandSweeps (worker/model/sweep.h): the sweeps of a spec -> ordinary labelled algorithm
// entries. Types are checked against the field a parameter path names, through protobuf
// reflection, so any scalar field of an algorithm entry can be swept without code here.
#include "worker/model/sweep.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <string_view>
#include <unordered_map>
#include <utility>
#include <vector>

#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "worker/common/field_error.h"
#include "worker/common/status_macros.h"
#include "worker/model/quote.h"
#include "worker/model/spec_io.h"

namespace alicebench {
namespace {

namespace pb = google::protobuf;

constexpr char kMatrixType[] = "alicebench.v1.Matrix";
constexpr absl::string_view kParameterPrefix = "algorithms[label=";
// Integers above this are not all exact as doubles: an integer sweep value for a double field
// must be at most this in magnitude.
constexpr double kMaxExactInteger = 9007199254740992.0;  // 2^53

template <typename... Args>
absl::Status Invalid(const std::string& path, const Args&... args) {
  return FieldError(absl::StatusCode::kInvalidArgument, path, absl::StrCat(args...));
}

template <typename... Args>
absl::Status Exhausted(const std::string& path, const Args&... args) {
  return FieldError(absl::StatusCode::kResourceExhausted, path, absl::StrCat(args...));
}

// The shortest text that reads back to the same double (std::to_chars).
std::string Shortest(double x) {
  char buf[64];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, x);
  return std::string(buf, ec == std::errc() ? end : buf);
}

std::string ShortestFloat(float x) {
  char buf[64];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, x);
  return std::string(buf, ec == std::errc() ? end : buf);
}

// The parameter a sweep axis names: an entry's label and the field path below the entry.
struct Parameter {
  std::string label;
  std::vector<const pb::FieldDescriptor*> fields;  // from AlgorithmSpec down to the scalar
  std::string Dotted() const {
    std::vector<std::string> names;
    for (const pb::FieldDescriptor* f : fields) names.push_back(f->name());
    return absl::StrJoin(names, ".");
  }
  const pb::FieldDescriptor* leaf() const { return fields.back(); }
};

std::string TypeName(const pb::FieldDescriptor* f) {
  switch (f->cpp_type()) {
    case pb::FieldDescriptor::CPPTYPE_DOUBLE:
    case pb::FieldDescriptor::CPPTYPE_FLOAT:
      return "a number field";
    case pb::FieldDescriptor::CPPTYPE_INT32:
    case pb::FieldDescriptor::CPPTYPE_INT64:
    case pb::FieldDescriptor::CPPTYPE_UINT32:
    case pb::FieldDescriptor::CPPTYPE_UINT64:
      return "an integer field";
    case pb::FieldDescriptor::CPPTYPE_ENUM:
      return "an enum field";
    case pb::FieldDescriptor::CPPTYPE_BOOL:
      return "a boolean field";
    default:
      return "a field of another type";
  }
}

// "algorithms[label=LABEL].f1.f2...": the entry by label, then singular message fields down to a
// scalar (a number, an integer, an enum or a boolean). `entry` is the entry the label names.
absl::StatusOr<Parameter> ParseParameter(const std::string& text, const std::string& path,
                                         const v1::ExperimentSpec& spec, int* entry) {
  const std::string example = "e.g. \"algorithms[label=alice].alice.gamma\"";
  if (!absl::StartsWith(text, kParameterPrefix)) {
    return Invalid(path, "expected algorithms[label=LABEL].FIELD (", example, "), got ",
                   QuoteInput(text));
  }
  const size_t close = text.find(']', kParameterPrefix.size());
  if (close == std::string::npos || close + 1 >= text.size() || text[close + 1] != '.') {
    return Invalid(path, "expected algorithms[label=LABEL].FIELD (", example, "), got ",
                   QuoteInput(text));
  }
  Parameter p;
  p.label = text.substr(kParameterPrefix.size(), close - kParameterPrefix.size());
  *entry = -1;
  for (int i = 0; i < spec.algorithms_size(); ++i) {
    if (spec.algorithms(i).label() == p.label) {
      *entry = i;
      break;
    }
  }
  if (*entry < 0) {
    return Invalid(path, "no algorithm entry has the label ", QuoteInput(p.label));
  }
  const v1::AlgorithmSpec& a = spec.algorithms(*entry);
  const pb::Descriptor* d = v1::AlgorithmSpec::descriptor();
  const std::vector<std::string> names = absl::StrSplit(text.substr(close + 2), '.');
  for (size_t k = 0; k < names.size(); ++k) {
    const std::string so_far =
        absl::StrCat("algorithms[label=", p.label, "]", p.Dotted().empty() ? "" : ".", p.Dotted());
    const pb::FieldDescriptor* f = d->FindFieldByName(names[k]);
    if (f == nullptr) {
      std::vector<std::string> known;
      for (int i = 0; i < d->field_count(); ++i) known.push_back(d->field(i)->name());
      return Invalid(path, QuoteInput(names[k]), " is not a field of ", so_far,
                     "; known: ", absl::StrJoin(known, ", "));
    }
    if (k == 0 && f->name() == "label") {
      return Invalid(path, "the label is not a parameter (the sweep makes the labels)");
    }
    if (k == 0 && f->real_containing_oneof() != nullptr &&
        f->number() != static_cast<int>(a.params_case())) {
      const pb::FieldDescriptor* set = d->FindFieldByNumber(static_cast<int>(a.params_case()));
      return Invalid(path, "algorithms[label=", p.label, "] has ",
                     set == nullptr ? std::string("no") : set->name(), " parameters, not ",
                     f->name());
    }
    p.fields.push_back(f);
    const bool last = k + 1 == names.size();
    if (f->is_repeated()) {
      return Invalid(path, p.Dotted(), " is a repeated field; a sweep sets one scalar field");
    }
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_MESSAGE) {
      if (f->message_type()->full_name() == kMatrixType) {
        return Invalid(path, p.Dotted(), " is a matrix; a sweep sets one scalar field");
      }
      if (last) {
        return Invalid(path, p.Dotted(),
                       " is a message; name one of its fields (a number, an integer, an enum "
                       "or a boolean)");
      }
      d = f->message_type();
      continue;
    }
    if (!last)
      return Invalid(path, p.Dotted(), " is not a message; it has no field ", names[k + 1]);
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_STRING) {
      return Invalid(path, p.Dotted(),
                     " is a string; a sweep sets a number, an integer, an enum or a boolean");
    }
  }
  return p;
}

// One typed point of an axis: what is set, and its text in the label.
struct Point {
  double number = 0;
  int64_t integer = 0;
  uint64_t unsigned_integer = 0;
  int enum_number = 0;
  bool boolean = false;
  std::string text;
};

std::string ValueKind(const v1::SweepValue& v) {
  switch (v.value_case()) {
    case v1::SweepValue::kNumber:
      return absl::StrCat("the number ", Shortest(v.number()));
    case v1::SweepValue::kInteger:
      return absl::StrCat("the integer ", v.integer());
    case v1::SweepValue::kName:
      return absl::StrCat("the name ", QuoteInput(v.name()));
    case v1::SweepValue::kBoolean:
      return v.boolean() ? "true" : "false";
    default:
      return "nothing";
  }
}

// An integral value for an integer field, range-checked for its type.
absl::StatusOr<Point> IntegerPoint(const pb::FieldDescriptor* f, long double value,
                                   const std::string& path, const std::string& shown) {
  const IntegerFieldRange range = IntegerRangeOf(f);
  const auto lo = static_cast<long double>(range.lo);
  const auto hi = static_cast<long double>(range.hi);
  const char* type = range.type;
  if (!(value >= lo && value <= hi)) {
    return Invalid(path, shown, " is out of range for ", f->name(), " (", type, ")");
  }
  Point p;
  if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_UINT64) {
    p.unsigned_integer = static_cast<uint64_t>(value);
    p.text = absl::StrCat(p.unsigned_integer);
  } else {
    p.integer = static_cast<int64_t>(value);
    p.text = absl::StrCat(p.integer);
  }
  return p;
}

absl::StatusOr<Point> NumberPoint(const pb::FieldDescriptor* f, double x, const std::string& path) {
  if (!std::isfinite(x)) return Invalid(path, "not finite; numbers must be finite");
  Point p;
  if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_FLOAT) {
    if (std::fabs(x) > std::numeric_limits<float>::max()) {
      return Invalid(path, Shortest(x), " is out of range for a float");
    }
    p.number = x;
    p.text = ShortestFloat(static_cast<float>(x));
    return p;
  }
  p.number = x;
  p.text = Shortest(x);
  return p;
}

// A listed value for the field `f`, type-checked.
absl::StatusOr<Point> ValuePoint(const pb::FieldDescriptor* f, const v1::SweepValue& v,
                                 const std::string& path) {
  const std::string mismatch = absl::StrCat(f->name(), " is ", TypeName(f), ", got ", ValueKind(v));
  switch (f->cpp_type()) {
    case pb::FieldDescriptor::CPPTYPE_DOUBLE:
    case pb::FieldDescriptor::CPPTYPE_FLOAT:
      if (v.value_case() == v1::SweepValue::kNumber) return NumberPoint(f, v.number(), path);
      if (v.value_case() == v1::SweepValue::kInteger) {
        if (std::fabs(static_cast<double>(v.integer())) > kMaxExactInteger) {
          return Invalid(path, v.integer(), " is not exact as a double (|x| <= 2^53)");
        }
        return NumberPoint(f, static_cast<double>(v.integer()), path);
      }
      return Invalid(path, "expected a number: ", mismatch);
    case pb::FieldDescriptor::CPPTYPE_INT32:
    case pb::FieldDescriptor::CPPTYPE_INT64:
    case pb::FieldDescriptor::CPPTYPE_UINT32:
    case pb::FieldDescriptor::CPPTYPE_UINT64:
      if (v.value_case() == v1::SweepValue::kInteger) {
        return IntegerPoint(f, static_cast<long double>(v.integer()), path,
                            absl::StrCat(v.integer()));
      }
      // A number with an integral value, as for integer fields anywhere in a spec (1e3).
      if (v.value_case() == v1::SweepValue::kNumber && std::isfinite(v.number()) &&
          v.number() == std::floor(v.number())) {
        return IntegerPoint(f, static_cast<long double>(v.number()), path, Shortest(v.number()));
      }
      return Invalid(path, "expected an integer: ", mismatch);
    case pb::FieldDescriptor::CPPTYPE_ENUM: {
      const pb::EnumDescriptor* e = f->enum_type();
      std::vector<std::string> known;
      for (int i = 0; i < e->value_count(); ++i) known.push_back(e->value(i)->name());
      if (v.value_case() != v1::SweepValue::kName) {
        return Invalid(path, "expected one of ", absl::StrJoin(known, ", "), ": ", mismatch);
      }
      for (int i = 0; i < e->value_count(); ++i) {
        if (absl::EqualsIgnoreCase(e->value(i)->name(), v.name())) {
          Point p;
          p.enum_number = e->value(i)->number();
          p.text = e->value(i)->name();
          return p;
        }
      }
      return Invalid(path, "unknown value ", QuoteInput(v.name()), " for ", f->name(),
                     "; known: ", absl::StrJoin(known, ", "));
    }
    case pb::FieldDescriptor::CPPTYPE_BOOL:
      if (v.value_case() != v1::SweepValue::kBoolean) {
        return Invalid(path, "expected true or false: ", mismatch);
      }
      {
        Point p;
        p.boolean = v.boolean();
        p.text = v.boolean() ? "true" : "false";
        return p;
      }
    default:
      return Invalid(path, mismatch);
  }
}

// The points of a range: numpy.linspace (LINEAR) or numpy.geomspace (LOG) with both endpoints
// exactly as given.
absl::StatusOr<std::vector<Point>> RangePoints(const pb::FieldDescriptor* f,
                                               const v1::SweepRange& r, const std::string& path) {
  if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_ENUM ||
      f->cpp_type() == pb::FieldDescriptor::CPPTYPE_BOOL) {
    return Invalid(path, "a range needs a number or integer field; ", f->name(), " is ",
                   TypeName(f), " (list its values instead)");
  }
  if (r.num() > kMaxSweepPoints) {
    return Exhausted(path + ".num", r.num(),
                     " points exceed the limit kMaxSweepPoints = ", kMaxSweepPoints);
  }
  if (r.num() < 2) {
    return Invalid(path + ".num", "must be >= 2 (both endpoints are included), got ", r.num(),
                   "; for one value give values = [x]");
  }
  if (!std::isfinite(r.start())) return Invalid(path + ".start", "not finite");
  if (!std::isfinite(r.stop())) return Invalid(path + ".stop", "not finite");
  if (!v1::SweepRange::Scale_IsValid(r.scale())) {
    return Invalid(path + ".scale", "unknown value ", static_cast<int>(r.scale()));
  }
  if (r.start() == r.stop()) {
    return Invalid(path + ".stop", "must differ from start (", Shortest(r.start()), ")");
  }
  const bool log = r.scale() == v1::SweepRange::LOG;
  if (log && !(r.start() > 0)) {
    return Invalid(path + ".start", "a LOG range needs start > 0, got ", Shortest(r.start()));
  }
  if (log && !(r.stop() > 0)) {
    return Invalid(path + ".stop", "a LOG range needs stop > 0, got ", Shortest(r.stop()));
  }
  const double lo = log ? std::log10(r.start()) : r.start();
  const double hi = log ? std::log10(r.stop()) : r.stop();
  const int64_t div = r.num() - 1;
  const double step = (hi - lo) / static_cast<double>(div);
  if (!std::isfinite(step)) return Invalid(path, "stop - start overflows a double");
  std::vector<Point> points;
  for (int64_t k = 0; k <= div; ++k) {
    // numpy.linspace: k * step + start, the last point stop itself; geomspace takes 10^ of that
    // and puts both endpoints back exactly.
    double x = static_cast<double>(k) * step + lo;
    if (log) x = std::pow(10.0, x);
    if (k == 0) x = r.start();
    if (k == div) x = r.stop();
    if (f->cpp_type() == pb::FieldDescriptor::CPPTYPE_DOUBLE ||
        f->cpp_type() == pb::FieldDescriptor::CPPTYPE_FLOAT) {
      AB_ASSIGN_OR_RETURN(Point p, NumberPoint(f, x, path));
      points.push_back(std::move(p));
      continue;
    }
    if (x != std::floor(x)) {
      return Invalid(path, "point ", k, " is ", Shortest(x), ", not an integer; ", f->name(),
                     " is an integer field (list its values instead)");
    }
    AB_ASSIGN_OR_RETURN(Point p, IntegerPoint(f, static_cast<long double>(x), path, Shortest(x)));
    points.push_back(std::move(p));
  }
  return points;
}

// Sets the parameter of `entry` to `p`, creating the messages on its path.
void Set(v1::AlgorithmSpec* entry, const Parameter& param, const Point& p) {
  pb::Message* m = entry;
  for (size_t k = 0; k + 1 < param.fields.size(); ++k) {
    m = m->GetReflection()->MutableMessage(m, param.fields[k]);
  }
  const pb::FieldDescriptor* f = param.leaf();
  const pb::Reflection* r = m->GetReflection();
  switch (f->cpp_type()) {
    case pb::FieldDescriptor::CPPTYPE_DOUBLE:
      r->SetDouble(m, f, p.number);
      break;
    case pb::FieldDescriptor::CPPTYPE_FLOAT:
      r->SetFloat(m, f, static_cast<float>(p.number));
      break;
    case pb::FieldDescriptor::CPPTYPE_INT32:
      r->SetInt32(m, f, static_cast<int32_t>(p.integer));
      break;
    case pb::FieldDescriptor::CPPTYPE_INT64:
      r->SetInt64(m, f, p.integer);
      break;
    case pb::FieldDescriptor::CPPTYPE_UINT32:
      r->SetUInt32(m, f, static_cast<uint32_t>(p.integer));
      break;
    case pb::FieldDescriptor::CPPTYPE_UINT64:
      r->SetUInt64(m, f, p.unsigned_integer);
      break;
    case pb::FieldDescriptor::CPPTYPE_ENUM:
      r->SetEnumValue(m, f, p.enum_number);
      break;
    case pb::FieldDescriptor::CPPTYPE_BOOL:
      r->SetBool(m, f, p.boolean);
      break;
    default:
      break;  // ParseParameter admits scalars of the types above only
  }
}

struct Axis {
  Parameter parameter;
  std::vector<Point> points;
};

struct CheckedSweep {
  int entry = 0;  // the submitted entry it replaces
  std::vector<Axis> axes;
  int64_t points = 1;
};

absl::StatusOr<CheckedSweep> CheckSweep(const v1::ExperimentSpec& spec, int i,
                                        std::unordered_map<int, int>* swept) {
  const v1::Sweep& s = spec.sweeps(i);
  const std::string sp = absl::StrCat("sweeps[", i, "]");
  if (s.axes_size() == 0) return Invalid(sp + ".axes", "at least one axis is required");
  if (s.axes_size() > kMaxSweepAxes) {
    return Exhausted(sp + ".axes", s.axes_size(),
                     " axes exceed the limit kMaxSweepAxes = ", kMaxSweepAxes);
  }
  CheckedSweep out;
  for (int j = 0; j < s.axes_size(); ++j) {
    const v1::SweepAxis& a = s.axes(j);
    const std::string ap = absl::StrCat(sp, ".axes[", j, "]");
    int entry = -1;
    AB_ASSIGN_OR_RETURN(Parameter param,
                        ParseParameter(a.parameter(), ap + ".parameter", spec, &entry));
    if (j == 0) {
      out.entry = entry;
      if (const auto [it, inserted] = swept->emplace(entry, i); !inserted) {
        return Invalid(ap + ".parameter", "algorithms[label=", param.label,
                       "] is already swept by sweeps[", it->second,
                       "]; one sweep per entry (put both axes in one sweep for their grid)");
      }
    } else if (entry != out.entry) {
      return Invalid(ap + ".parameter", "names algorithms[label=", param.label,
                     "], but axes[0] names algorithms[label=", spec.algorithms(out.entry).label(),
                     "]; every axis of a sweep names the same entry");
    }
    for (int k = 0; k < j; ++k) {
      if (out.axes[k].parameter.fields == param.fields) {
        return Invalid(ap + ".parameter", "names the same field as axes[", k, "]");
      }
    }
    Axis axis{std::move(param), {}};
    const pb::FieldDescriptor* f = axis.parameter.leaf();
    if (a.values_size() > 0 && a.has_range()) {
      return Invalid(ap + ".range", "give values or range, not both");
    }
    if (a.has_range()) {
      AB_ASSIGN_OR_RETURN(axis.points, RangePoints(f, a.range(), ap + ".range"));
    } else {
      if (a.values_size() == 0) return Invalid(ap, "give values or range");
      if (a.values_size() > kMaxSweepPoints) {
        return Exhausted(ap + ".values", a.values_size(),
                         " values exceed the limit kMaxSweepPoints = ", kMaxSweepPoints);
      }
      for (int k = 0; k < a.values_size(); ++k) {
        const std::string vp = absl::StrCat(ap, ".values[", k, "]");
        AB_ASSIGN_OR_RETURN(Point p, ValuePoint(f, a.values(k), vp));
        for (int q = 0; q < k; ++q) {
          if (axis.points[q].text == p.text) {
            return Invalid(vp, p.text, " is already values[", q, "]");
          }
        }
        axis.points.push_back(std::move(p));
      }
    }
    // Each axis has at most kMaxSweepPoints <= 64 points and there are at most 4 axes: no
    // overflow.
    out.points *= static_cast<int64_t>(axis.points.size());
    out.axes.push_back(std::move(axis));
  }
  // At most 64^4 points of an entry of at most the request's size: no overflow.
  const int64_t bytes =
      out.points * static_cast<int64_t>(spec.algorithms(out.entry).ByteSizeLong());
  if (bytes > kMaxSweepCopyBytes) {
    return Exhausted(sp, out.points, " copies of algorithms[", out.entry, "] (",
                     spec.algorithms(out.entry).ByteSizeLong(), " bytes each) exceed the limit ",
                     "kMaxSweepCopyBytes = ", kMaxSweepCopyBytes);
  }
  return out;
}

}  // namespace

absl::StatusOr<SweepExpansion> ExpandSweeps(const v1::ExperimentSpec& spec) {
  SweepExpansion out;
  if (spec.sweeps_size() == 0) {
    out.spec = spec;
    for (int i = 0; i < spec.algorithms_size(); ++i) {
      out.origin.push_back(SweepOrigin{i, -1, 0, 1, "", spec.algorithms(i).label()});
    }
    return out;
  }
  // Bounds first: the work below is O(sweeps x entries).
  if (spec.algorithms_size() > kMaxAlgorithms) {
    return Exhausted("algorithms", spec.algorithms_size(),
                     " entries exceed the limit kMaxAlgorithms = ", kMaxAlgorithms);
  }
  if (spec.sweeps_size() > kMaxSweeps) {
    return Exhausted("sweeps", spec.sweeps_size(),
                     " sweeps exceed the limit kMaxSweeps = ", kMaxSweeps);
  }
  std::unordered_map<int, int> swept;  // submitted entry -> its sweep
  std::vector<CheckedSweep> sweeps;
  int64_t total = spec.algorithms_size();
  for (int i = 0; i < spec.sweeps_size(); ++i) {
    AB_ASSIGN_OR_RETURN(CheckedSweep s, CheckSweep(spec, i, &swept));
    total += s.points - 1;
    sweeps.push_back(std::move(s));
  }
  if (total > kMaxAlgorithms) {
    return Exhausted("sweeps", "the sweeps expand the spec to ", total,
                     " algorithm entries; the limit is kMaxAlgorithms = ", kMaxAlgorithms);
  }

  out.spec = spec;
  out.spec.clear_sweeps();
  out.spec.clear_algorithms();
  for (int e = 0; e < spec.algorithms_size(); ++e) {
    const auto it = swept.find(e);
    if (it == swept.end()) {
      *out.spec.add_algorithms() = spec.algorithms(e);
      out.origin.push_back(SweepOrigin{e, -1, 0, 1, "", spec.algorithms(e).label()});
      continue;
    }
    const CheckedSweep& s = sweeps[it->second];
    for (int64_t point = 0; point < s.points; ++point) {
      v1::AlgorithmSpec entry = spec.algorithms(e);
      // Mixed radix, the last axis fastest.
      std::vector<std::string> parts(s.axes.size());
      int64_t rest = point;
      for (size_t j = s.axes.size(); j-- > 0;) {
        const Axis& axis = s.axes[j];
        const int64_t n = static_cast<int64_t>(axis.points.size());
        const Point& p = axis.points[static_cast<size_t>(rest % n)];
        rest /= n;
        Set(&entry, axis.parameter, p);
        parts[j] = absl::StrCat(axis.parameter.leaf()->name(), "=", p.text);
      }
      const std::string assignment = absl::StrJoin(parts, ",");
      entry.set_label(absl::StrCat(spec.algorithms(e).label(), "[", assignment, "]"));
      // Every point draws from the swept entry's stream (its stream_label, else its label): the
      // points are paired (common random numbers), and a point with the entry's own parameters
      // reproduces the entry's trials (docs/spec-format.md section 8.1).
      if (entry.stream_label().empty()) entry.set_stream_label(spec.algorithms(e).label());
      out.origin.push_back(SweepOrigin{e, it->second, static_cast<int>(point),
                                       static_cast<int>(s.points), assignment, entry.label()});
      *out.spec.add_algorithms() = std::move(entry);
    }
  }
  return out;
}

absl::Status SweepExpansion::Attribute(const absl::Status& status) const {
  if (status.ok()) return status;
  bool any = false;
  for (const SweepOrigin& o : origin) any = any || o.sweep >= 0;
  if (!any) return status;
  const std::optional<FieldErrorInfo> field = GetFieldError(status);
  if (!field || !absl::StartsWith(field->path, "algorithms[")) return status;
  const size_t close = field->path.find(']');
  if (close == std::string::npos) return status;
  const std::string digits = field->path.substr(11, close - 11);
  size_t index = 0;
  const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), index);
  if (ec != std::errc() || end != digits.data() + digits.size() || digits.empty() ||
      index >= origin.size()) {
    return status;
  }
  const SweepOrigin& o = origin[index];
  // The path stays that of the expanded spec (the one stored, `jobs get --spec`); the message
  // names the entry's label and where it comes from.
  const std::string where =
      o.sweep < 0
          ? absl::StrCat(" (algorithms[", index, "] is ", o.label, ", algorithms[", o.entry,
                         "] of the spec before its sweeps were expanded)")
          : absl::StrCat(" (algorithms[", index, "] is ", o.label, ": point ", o.point + 1, " of ",
                         o.points, " of sweeps[", o.sweep, "], over algorithms[", o.entry, "])");
  absl::Status out =
      FieldError(status.code(), field->path, absl::StrCat(field->description, where));
  status.ForEachPayload([&](absl::string_view url, const absl::Cord& payload) {
    if (url != kFieldErrorTypeUrl) out.SetPayload(url, payload);
  });
  return out;
}

}  // namespace alicebench
