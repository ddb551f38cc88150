// ExpandSweeps (worker/model/sweep.h): the order and labels of the expanded entries, the grid of
// two axes, LINEAR and LOG ranges against numpy's linspace and geomspace, every error with the
// field it names, the caps, that a spec without sweeps is unchanged byte for byte, and that the
// validation errors of an expanded entry name it.
#include "worker/model/sweep.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "worker/common/field_error.h"
#include "worker/model/spec_io.h"
#include "worker/model/validate.h"

namespace alicebench {
namespace {

using ::testing::HasSubstr;

// Like tests/data/specs/base.toml (n = 3, m = 2; entries "alice", with alpha = 0.95 so that
// any gamma > 1/0.95 is valid, and "optimal"), with `extra` appended.
std::string BaseToml(const std::string& extra) {
  return absl::StrCat(R"(name = "sweep"
horizon = 50
trials = 4
seed = 7
[system]
A = [[1.01, 0.01, 0.0], [0.01, 1.01, 0.01], [0.0, 0.01, 1.01]]
B = [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]]
[disturbance]
sigma = [1.0, 1.0, 1.0]
[cost]
eta = 10.0
beta = 1.0
[[algorithms]]
label = "alice"
[algorithms.alice]
gamma = 1.2
alpha = 0.95
[[algorithms]]
label = "optimal"
optimal = {}
)",
                      extra);
}

v1::ExperimentSpec Parse(const std::string& toml) {
  absl::StatusOr<v1::ExperimentSpec> s = ParseSpec(toml, SpecFormat::kToml);
  EXPECT_TRUE(s.ok()) << s.status();
  return s.ok() ? *s : v1::ExperimentSpec();
}

SweepExpansion Expand(const std::string& sweeps) {
  absl::StatusOr<SweepExpansion> e = ExpandSweeps(Parse(BaseToml(sweeps)));
  EXPECT_TRUE(e.ok()) << e.status();
  return e.ok() ? *std::move(e) : SweepExpansion();
}

std::vector<std::string> Labels(const v1::ExperimentSpec& spec) {
  std::vector<std::string> out;
  for (const v1::AlgorithmSpec& a : spec.algorithms()) out.push_back(a.label());
  return out;
}

void ExpectFieldError(const absl::Status& s, absl::StatusCode code, const std::string& field,
                      const std::string& what) {
  EXPECT_EQ(s.code(), code) << what << ": " << s;
  const std::optional<FieldErrorInfo> f = GetFieldError(s);
  ASSERT_TRUE(f.has_value()) << what << ": " << s;
  EXPECT_EQ(f->path, field) << what << ": " << s;
}

TEST(SweepTest, ASpecWithoutSweepsIsUnchangedByteForByte) {
  std::vector<v1::ExperimentSpec> specs = {Parse(BaseToml(""))};
  for (const auto& p : std::filesystem::directory_iterator(ALICEBENCH_SOURCE_DIR "/experiments")) {
    if (p.path().extension() != ".toml") continue;
    absl::StatusOr<v1::ExperimentSpec> s = ParseSpecFile(p.path().string());
    ASSERT_TRUE(s.ok()) << p.path() << ": " << s.status();
    specs.push_back(*s);
  }
  ASSERT_GT(specs.size(), 1u);
  for (const v1::ExperimentSpec& spec : specs) {
    ASSERT_EQ(spec.sweeps_size(), 0);
    absl::StatusOr<SweepExpansion> e = ExpandSweeps(spec);
    ASSERT_TRUE(e.ok()) << spec.name() << ": " << e.status();
    EXPECT_EQ(CanonicalBytes(e->spec), CanonicalBytes(spec)) << spec.name();
    EXPECT_EQ(SpecHash(e->spec), SpecHash(spec)) << spec.name();
    // Errors of a spec without sweeps pass through untouched.
    const absl::Status err =
        FieldError(absl::StatusCode::kInvalidArgument, "algorithms[1].label", "x");
    EXPECT_EQ(e->Attribute(err), err);
  }
}

TEST(SweepTest, ValuesReplaceTheEntryInPlaceInOrder) {
  const SweepExpansion e = Expand(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
values = [1.1, 1.2, 1.5, 2]
)");
  EXPECT_EQ(e.spec.sweeps_size(), 0);
  EXPECT_THAT(Labels(e.spec),
              ::testing::ElementsAre("alice[gamma=1.1]", "alice[gamma=1.2]", "alice[gamma=1.5]",
                                     "alice[gamma=2]", "optimal"));
  const std::vector<double> gammas = {1.1, 1.2, 1.5, 2.0};
  for (int i = 0; i < 4; ++i) {
    ASSERT_TRUE(e.spec.algorithms(i).has_alice());
    EXPECT_EQ(e.spec.algorithms(i).alice().gamma(), gammas[i]);
    EXPECT_EQ(e.spec.algorithms(i).alice().alpha(), 0.95) << "other fields stay as written";
    EXPECT_FALSE(e.spec.algorithms(i).alice().has_lambda()) << "absent fields stay absent";
    EXPECT_EQ(e.origin[i].entry, 0);
    EXPECT_EQ(e.origin[i].sweep, 0);
    EXPECT_EQ(e.origin[i].point, i);
  }
  EXPECT_TRUE(e.spec.algorithms(4).has_optimal());
  EXPECT_EQ(e.origin[4].entry, 1);
  EXPECT_EQ(e.origin[4].sweep, -1);
  EXPECT_TRUE(ValidateSpec(e.spec).ok()) << ValidateSpec(e.spec);
}

TEST(SweepTest, TwoAxesAreTheirGridFirstAxisSlowest) {
  const SweepExpansion e = Expand(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
values = [1.5, 2.0]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.lambda"
range = { start = 1e-4, stop = 1e-1, num = 4, scale = "LOG" }
)");
  // std::to_chars writes the shortest form, %e when it is shorter than %f: 1e-04, not 0.0001
  // ([charconv.to.chars]: the fewest characters, %f on a tie).
  EXPECT_THAT(
      Labels(e.spec),
      ::testing::ElementsAre("alice[gamma=1.5,lambda=1e-04]", "alice[gamma=1.5,lambda=0.001]",
                             "alice[gamma=1.5,lambda=0.01]", "alice[gamma=1.5,lambda=0.1]",
                             "alice[gamma=2,lambda=1e-04]", "alice[gamma=2,lambda=0.001]",
                             "alice[gamma=2,lambda=0.01]", "alice[gamma=2,lambda=0.1]", "optimal"));
  EXPECT_EQ(e.spec.algorithms(5).alice().gamma(), 2.0);
  EXPECT_EQ(e.spec.algorithms(5).alice().lambda(), 1e-3);
  EXPECT_EQ(e.origin[5].assignment, "gamma=2,lambda=0.001");
  EXPECT_EQ(e.origin[5].points, 8);
  EXPECT_TRUE(ValidateSpec(e.spec).ok()) << ValidateSpec(e.spec);
}

// Every point draws from the swept entry's stream: its label, or the stream_label it already
// has; entries no sweep names keep theirs (none).
TEST(SweepTest, PointsShareTheSweptEntrysStream) {
  const SweepExpansion own = Expand(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
values = [1.2, 1.5]
)");
  ASSERT_EQ(own.spec.algorithms_size(), 3);
  EXPECT_EQ(own.spec.algorithms(0).stream_label(), "alice");
  EXPECT_EQ(own.spec.algorithms(1).stream_label(), "alice");
  EXPECT_EQ(own.spec.algorithms(2).stream_label(), "");

  std::string toml = BaseToml(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
values = [1.2, 1.5]
)");
  toml.replace(toml.find("label = \"alice\""), 15, "label = \"alice\"\nstream_label = \"base\"");
  absl::StatusOr<SweepExpansion> kept = ExpandSweeps(Parse(toml));
  ASSERT_TRUE(kept.ok()) << kept.status();
  EXPECT_EQ(kept->spec.algorithms(0).stream_label(), "base");
  EXPECT_EQ(kept->spec.algorithms(1).stream_label(), "base");
}

TEST(SweepTest, RangesFollowNumpyWithExactEndpoints) {
  // Expected values: numpy 1.24 (python3-numpy), repr of each float:
  //   numpy.linspace(0.1, 0.7, 4)     -> 0.1, 0.3, 0.5, 0.7
  //   numpy.geomspace(1.1, 2.0, 3)    -> 1.1, 1.4832396974191326, 2.0
  //   numpy.linspace(1, 10, 4)        -> 1.0, 4.0, 7.0, 10.0
  const SweepExpansion linear = Expand(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.lambda"
range = { start = 0.1, stop = 0.7, num = 4 }
)");
  const std::vector<double> lin = {0.1, 0.3, 0.5, 0.7};
  for (int i = 0; i < 4; ++i) EXPECT_EQ(linear.spec.algorithms(i).alice().lambda(), lin[i]) << i;
  EXPECT_EQ(linear.spec.algorithms(1).label(), "alice[lambda=0.3]");

  const SweepExpansion log = Expand(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
range = { start = 1.1, stop = 2.0, num = 3, scale = "log" }
)");
  const std::vector<double> geo = {1.1, 1.4832396974191326, 2.0};
  for (int i = 0; i < 3; ++i) EXPECT_EQ(log.spec.algorithms(i).alice().gamma(), geo[i]) << i;
  EXPECT_EQ(log.spec.algorithms(1).label(), "alice[gamma=1.4832396974191326]");

  // An integer field takes a range whose points are integers.
  const SweepExpansion ints = Expand(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.t_w"
range = { start = 1, stop = 10, num = 4, scale = "LINEAR" }
)");
  EXPECT_THAT(Labels(ints.spec),
              ::testing::ElementsAre("alice[t_w=1]", "alice[t_w=4]", "alice[t_w=7]",
                                     "alice[t_w=10]", "optimal"));
  EXPECT_EQ(ints.spec.algorithms(3).alice().t_w(), 10);
}

TEST(SweepTest, EnumsByNameIntegersAndBooleansAndDeeperPaths) {
  const SweepExpansion e = Expand(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.deadband_action"
values = ["ZERO", "hold"]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.t_c"
values = [1, 5.0]
)");
  EXPECT_THAT(Labels(e.spec),
              ::testing::ElementsAre("alice[deadband_action=ZERO,t_c=1]",
                                     "alice[deadband_action=ZERO,t_c=5]",
                                     "alice[deadband_action=HOLD,t_c=1]",
                                     "alice[deadband_action=HOLD,t_c=5]", "optimal"));
  EXPECT_EQ(e.spec.algorithms(2).alice().deadband_action(), v1::AliceParams::HOLD);
  EXPECT_EQ(e.spec.algorithms(3).alice().t_c(), 5);
  EXPECT_TRUE(ValidateSpec(e.spec).ok()) << ValidateSpec(e.spec);

  // Through a singular message (an algorithm's own system) to an integer field.
  const std::string own = R"(
[[algorithms]]
label = "switched"
alice = {}
[algorithms.system]
A = [[1.01, 0.01, 0.0], [0.01, 1.01, 0.01], [0.0, 0.01, 1.01]]
schedule = { kind = "SWITCH", switch_time = 10, A_switch = [[1.2, 0, 0], [0, 1, 0], [0, 0, 1]] }
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=switched].system.schedule.switch_time"
values = [5, 20]
)";
  const SweepExpansion s = Expand(own);
  EXPECT_THAT(Labels(s.spec), ::testing::ElementsAre("alice", "optimal", "switched[switch_time=5]",
                                                     "switched[switch_time=20]"));
  EXPECT_EQ(s.spec.algorithms(3).system().schedule().switch_time(), 20);
  EXPECT_TRUE(ValidateSpec(s.spec).ok()) << ValidateSpec(s.spec);
}

TEST(SweepTest, JsonHasTheSameShape) {
  const std::string toml = R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
values = [1.1, 2]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.lambda_norm"
values = ["SPECTRAL"]
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=optimal].optimal"
values = [1]
)";
  // (The second sweep is invalid: it checks the JSON error path too.)
  const v1::ExperimentSpec from_toml = Parse(BaseToml(toml));
  const std::string json = R"({"name": "sweep", "horizon": 50, "trials": 4, "seed": 7,
    "system": {"A": [[1.01, 0.01, 0.0], [0.01, 1.01, 0.01], [0.0, 0.01, 1.01]],
               "B": [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]]},
    "disturbance": {"sigma": [1.0, 1.0, 1.0]}, "cost": {"eta": 10.0, "beta": 1.0},
    "algorithms": [{"label": "alice", "alice": {"gamma": 1.2, "alpha": 0.95}},
                   {"label": "optimal", "optimal": {}}],
    "sweeps": [{"axes": [{"parameter": "algorithms[label=alice].alice.gamma",
                          "values": [1.1, 2]},
                         {"parameter": "algorithms[label=alice].alice.lambda_norm",
                          "values": ["SPECTRAL"]}]},
               {"axes": [{"parameter": "algorithms[label=optimal].optimal", "values": [1]}]}]})";
  absl::StatusOr<v1::ExperimentSpec> from_json = ParseSpec(json, SpecFormat::kJson);
  ASSERT_TRUE(from_json.ok()) << from_json.status();
  EXPECT_EQ(CanonicalBytes(*from_json), CanonicalBytes(from_toml));
  ExpectFieldError(ExpandSweeps(*from_json).status(), absl::StatusCode::kInvalidArgument,
                   "sweeps[1].axes[0].parameter", "a message as the swept field");
}

struct ErrorCase {
  std::string what;
  std::string sweeps;  // TOML appended to the base spec
  absl::StatusCode code;
  std::string field;
  std::string message;  // a part of the message
};

TEST(SweepTest, EveryErrorNamesItsField) {
  const auto axis = [](const std::string& parameter, const std::string& rest) {
    return absl::StrCat("[[sweeps]]\n[[sweeps.axes]]\nparameter = \"", parameter, "\"\n", rest,
                        "\n");
  };
  const std::string gamma = "algorithms[label=alice].alice.gamma";
  const absl::StatusCode kInvalid = absl::StatusCode::kInvalidArgument;
  const absl::StatusCode kExhausted = absl::StatusCode::kResourceExhausted;
  std::string values65 = "values = [";
  for (int i = 0; i <= kMaxSweepPoints; ++i) absl::StrAppend(&values65, i == 0 ? "" : ", ", 2 + i);
  values65 += "]";
  std::string axes5 = "[[sweeps]]\n";
  for (const char* f : {"gamma", "alpha", "lambda", "explore_scale", "eta"}) {
    absl::StrAppend(&axes5, "[[sweeps.axes]]\nparameter = \"algorithms[label=alice].alice.", f,
                    "\"\nvalues = [2]\n");
  }
  const std::vector<ErrorCase> cases = {
      {"no axes", "[[sweeps]]\naxes = []\n", kInvalid, "sweeps[0].axes", "at least one axis"},
      {"not a path", axis("alice.gamma", "values = [2]"), kInvalid, "sweeps[0].axes[0].parameter",
       "algorithms[label=LABEL].FIELD"},
      {"no field", axis("algorithms[label=alice]", "values = [2]"), kInvalid,
       "sweeps[0].axes[0].parameter", "algorithms[label=LABEL].FIELD"},
      {"unknown label", axis("algorithms[label=bob].alice.gamma", "values = [2]"), kInvalid,
       "sweeps[0].axes[0].parameter", "no algorithm entry has the label \"bob\""},
      {"unknown field", axis("algorithms[label=alice].alice.gama", "values = [2]"), kInvalid,
       "sweeps[0].axes[0].parameter", "\"gama\" is not a field of algorithms[label=alice].alice"},
      {"another kind", axis("algorithms[label=alice].ofu.reg", "values = [2]"), kInvalid,
       "sweeps[0].axes[0].parameter", "has alice parameters, not ofu"},
      {"the label", axis("algorithms[label=alice].label", "values = [2]"), kInvalid,
       "sweeps[0].axes[0].parameter", "the label is not a parameter"},
      {"a matrix", axis("algorithms[label=alice].alice.warmup_actions", "values = [2]"), kInvalid,
       "sweeps[0].axes[0].parameter", "is a matrix"},
      {"a message", axis("algorithms[label=alice].system", "values = [2]"), kInvalid,
       "sweeps[0].axes[0].parameter", "is a message"},
      {"past a scalar", axis("algorithms[label=alice].alice.gamma.x", "values = [2]"), kInvalid,
       "sweeps[0].axes[0].parameter", "is not a message"},
      {"two entries in one sweep",
       "[[algorithms]]\nlabel = \"alice2\"\nalice = {}\n" + axis(gamma, "values = [2]") +
           "[[sweeps.axes]]\nparameter = \"algorithms[label=alice2].alice.alpha\"\nvalues = [1]\n",
       kInvalid, "sweeps[0].axes[1].parameter", "every axis of a sweep names the same entry"},
      {"one entry in two sweeps", axis(gamma, "values = [2]") + axis(gamma, "values = [3]"),
       kInvalid, "sweeps[1].axes[0].parameter", "already swept by sweeps[0]"},
      {"a field twice",
       axis(gamma, "values = [2]") + "[[sweeps.axes]]\nparameter = \"" + gamma +
           "\"\nvalues = [3]\n",
       kInvalid, "sweeps[0].axes[1].parameter", "names the same field as axes[0]"},
      {"neither values nor range", axis(gamma, ""), kInvalid, "sweeps[0].axes[0]",
       "give values or range"},
      {"values and range", axis(gamma, "values = [2]\nrange = { start = 2, stop = 3, num = 2 }"),
       kInvalid, "sweeps[0].axes[0].range", "not both"},
      {"a name for a double", axis(gamma, "values = [2, \"HOLD\"]"), kInvalid,
       "sweeps[0].axes[0].values[1]", "expected a number"},
      {"a boolean for a double", axis(gamma, "values = [true]"), kInvalid,
       "sweeps[0].axes[0].values[0]", "expected a number"},
      {"a fraction for an integer", axis("algorithms[label=alice].alice.t_w", "values = [2.5]"),
       kInvalid, "sweeps[0].axes[0].values[0]", "expected an integer"},
      {"a number for an enum",
       axis("algorithms[label=alice].alice.deadband_action", "values = [1]"), kInvalid,
       "sweeps[0].axes[0].values[0]", "expected one of DEADBAND_ACTION_UNSPECIFIED"},
      {"an unknown enum name",
       axis("algorithms[label=alice].alice.deadband_action", "values = [\"ZERO\", \"KEEP\"]"),
       kInvalid, "sweeps[0].axes[0].values[1]", "unknown value \"KEEP\""},
      {"a value twice", axis(gamma, "values = [2, 1.5, 2.0]"), kInvalid,
       "sweeps[0].axes[0].values[2]", "2 is already values[0]"},
      {"a range of an enum",
       axis("algorithms[label=alice].alice.deadband_action",
            "range = { start = 1, stop = 2, num = 2 }"),
       kInvalid, "sweeps[0].axes[0].range", "needs a number or integer field"},
      {"one point", axis(gamma, "range = { start = 2, stop = 3, num = 1 }"), kInvalid,
       "sweeps[0].axes[0].range.num", "must be >= 2"},
      {"a LOG range from 0",
       axis(gamma, "range = { start = 0, stop = 3, num = 3, scale = \"LOG\" }"), kInvalid,
       "sweeps[0].axes[0].range.start", "needs start > 0"},
      {"a LOG range to -1",
       axis(gamma, "range = { start = 1, stop = -1, num = 3, scale = \"LOG\" }"), kInvalid,
       "sweeps[0].axes[0].range.stop", "needs stop > 0"},
      {"an empty range", axis(gamma, "range = { start = 2, stop = 2, num = 3 }"), kInvalid,
       "sweeps[0].axes[0].range.stop", "must differ from start"},
      {"an overflowing range", axis(gamma, "range = { start = -1.7e308, stop = 1.7e308, num = 3 }"),
       kInvalid, "sweeps[0].axes[0].range", "overflows"},
      {"a fractional point of an integer range",
       axis("algorithms[label=alice].alice.t_w", "range = { start = 1, stop = 10, num = 3 }"),
       kInvalid, "sweeps[0].axes[0].range", "point 1 is 5.5, not an integer"},
      // The caps.
      {"too many values", axis(gamma, values65), kExhausted, "sweeps[0].axes[0].values",
       "kMaxSweepPoints = 64"},
      {"too many range points", axis(gamma, "range = { start = 2, stop = 3, num = 65 }"),
       kExhausted, "sweeps[0].axes[0].range.num", "kMaxSweepPoints = 64"},
      {"too many axes", axes5, kExhausted, "sweeps[0].axes", "kMaxSweepAxes = 4"},
      {"too many entries",
       axis(gamma, "range = { start = 2, stop = 3, num = 8 }") +
           "[[sweeps.axes]]\nparameter = \"algorithms[label=alice].alice.lambda\"\n"
           "range = { start = 0, stop = 1, num = 9 }\n",
       kExhausted, "sweeps", "73 algorithm entries; the limit is kMaxAlgorithms = 64"},
  };
  for (const ErrorCase& c : cases) {
    absl::StatusOr<v1::ExperimentSpec> spec = ParseSpec(BaseToml(c.sweeps), SpecFormat::kToml);
    ASSERT_TRUE(spec.ok()) << c.what << ": " << spec.status();
    const absl::Status s = ExpandSweeps(*spec).status();
    ExpectFieldError(s, c.code, c.field, c.what);
    EXPECT_THAT(std::string(s.message()), HasSubstr(c.message)) << c.what;
  }
}

TEST(SweepTest, TheCapOfEntriesIsInclusive) {
  // 63 points and "optimal": exactly kMaxAlgorithms entries.
  const SweepExpansion e = Expand(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
range = { start = 1.5, stop = 4.6, num = 63 }
)");
  EXPECT_EQ(e.spec.algorithms_size(), kMaxAlgorithms);
  EXPECT_TRUE(ValidateSpec(e.spec).ok()) << ValidateSpec(e.spec);
}

TEST(SweepTest, CopiesOfALargeEntryAreCapped) {
  // An entry with its own piecewise system of 64x64 matrices: 40 segments are about 1.3 MB,
  // 64 copies of it past kMaxSweepCopyBytes.
  v1::ExperimentSpec spec = Parse(BaseToml(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
range = { start = 1.5, stop = 4.0, num = 60 }
)"));
  v1::Schedule* schedule = spec.mutable_algorithms(0)->mutable_system()->mutable_schedule();
  schedule->set_kind(v1::Schedule::PIECEWISE);
  for (int i = 0; i < 40; ++i) {
    v1::Matrix* a = schedule->add_segments()->mutable_a();
    a->set_rows(64);
    a->set_cols(64);
    for (int k = 0; k < 64 * 64; ++k) a->add_data(1.0);
  }
  ASSERT_GT(60 * static_cast<int64_t>(spec.algorithms(0).ByteSizeLong()), kMaxSweepCopyBytes);
  ExpectFieldError(ExpandSweeps(spec).status(), absl::StatusCode::kResourceExhausted, "sweeps[0]",
                   "copies");
}

TEST(SweepTest, ParserRefusesValuesThatAreNoScalar) {
  for (const char* v : {"[[1]]", "[{ rows = 1 }]", "[nan]", "[\"inf\"]"}) {
    absl::StatusOr<v1::ExperimentSpec> s =
        ParseSpec(BaseToml(absl::StrCat(
                      "[[sweeps]]\n[[sweeps.axes]]\nparameter = \"x\"\nvalues = ", v, "\n")),
                  SpecFormat::kToml);
    ASSERT_FALSE(s.ok()) << v;
    const std::optional<FieldErrorInfo> f = GetFieldError(s.status());
    ASSERT_TRUE(f.has_value()) << v << ": " << s.status();
    EXPECT_THAT(f->path, ::testing::StartsWith("sweeps[0].axes[0].values[0]")) << s.status();
  }
}

TEST(SweepTest, ValidationErrorsOfAnExpandedEntryNameItAndItsPoint) {
  const SweepExpansion e = Expand(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
values = [1.2, 0.5]
)");
  const absl::Status raw = ValidateSpec(e.spec);
  ExpectFieldError(raw, absl::StatusCode::kInvalidArgument, "algorithms[1].alice.gamma", "raw");
  const absl::Status s = e.Attribute(raw);
  ExpectFieldError(s, absl::StatusCode::kInvalidArgument, "algorithms[1].alice.gamma",
                   "attributed");
  EXPECT_EQ(std::string(s.message()),
            "algorithms[1].alice.gamma: must be finite and > 1, got 0.5 (algorithms[1] is "
            "alice[gamma=0.5]: point 2 of 2 of sweeps[0], over algorithms[0])");
  // An entry no sweep names: its index before the expansion (optimal: 1 in the file, 2 here).
  const absl::Status other = e.Attribute(
      FieldError(absl::StatusCode::kInvalidArgument, "algorithms[2].optimal", "broken"));
  ExpectFieldError(other, absl::StatusCode::kInvalidArgument, "algorithms[2].optimal", "other");
  EXPECT_EQ(std::string(other.message()),
            "algorithms[2].optimal: broken (algorithms[2] is optimal, algorithms[1] of the spec "
            "before its sweeps were expanded)");
  // Errors about other fields, or without a field, are left alone.
  const absl::Status trials = FieldError(absl::StatusCode::kInvalidArgument, "trials", "x");
  EXPECT_EQ(e.Attribute(trials), trials);
  EXPECT_EQ(e.Attribute(absl::InternalError("y")), absl::InternalError("y"));
}

TEST(SweepTest, ValidateSpecRefusesUnexpandedSweepsAndChecksSweepLabels) {
  v1::ExperimentSpec spec = Parse(BaseToml(R"(
[[sweeps]]
[[sweeps.axes]]
parameter = "algorithms[label=alice].alice.gamma"
values = [1.5]
)"));
  ExpectFieldError(ValidateSpec(spec), absl::StatusCode::kInvalidArgument, "sweeps", "unexpanded");

  // The label of a sweep point: LABEL[name=value,...], values as std::to_chars writes them.
  v1::ExperimentSpec plain = Parse(BaseToml(""));
  for (const char* ok : {"alice[gamma=1e+20]", "a.b-c[x_1=-0.5,y=HOLD]", "a[t=true]"}) {
    plain.mutable_algorithms(0)->set_label(ok);
    EXPECT_TRUE(ValidateSpec(plain).ok()) << ok << ": " << ValidateSpec(plain);
  }
  for (const char* bad :
       {"alice[", "alice[]", "alice[gamma]", "alice[=1]", "alice[gamma=]", "[gamma=1]",
        "alice[gamma=1]x", "alice[gamma=1,]", "alice[a.b=1]", "alice[g=1 ]", "a b"}) {
    plain.mutable_algorithms(0)->set_label(bad);
    ExpectFieldError(ValidateSpec(plain), absl::StatusCode::kInvalidArgument, "algorithms[0].label",
                     bad);
  }
}

}  // namespace
}  // namespace alicebench
