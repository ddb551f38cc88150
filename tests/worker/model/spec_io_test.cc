// ParseSpec / ParseSpecFile / CanonicalBytes / SpecHash (worker/model/spec_io.h): errors name the field
// path, TOML and JSON agree, the CSV sequence is loaded, truncated input never crashes, and the
// paper presets (experiments/*.toml) parse, validate and say what the paper says.
#include "worker/model/spec_io.h"

#include <gmock/gmock.h>
#include <google/protobuf/stubs/common.h>
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/message_differencer.h>
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "worker/model/quote.h"
#include "worker/model/validate.h"

namespace alicebench {
namespace {

using ::google::protobuf::util::MessageDifferencer;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::StartsWith;

const std::string kSpecs = ALICEBENCH_SOURCE_DIR "/tests/data/specs/";
const std::string kExperiments = ALICEBENCH_SOURCE_DIR "/experiments/";

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

absl::StatusOr<v1::ExperimentSpec> Toml(const std::string& text) {
  return ParseSpec(text, SpecFormat::kToml);
}
absl::StatusOr<v1::ExperimentSpec> Json(const std::string& text) {
  return ParseSpec(text, SpecFormat::kJson);
}

// The parse must fail with InvalidArgument and a message starting with `prefix`.
void ExpectError(const absl::StatusOr<v1::ExperimentSpec>& r, const std::string& prefix) {
  ASSERT_FALSE(r.ok()) << "parsed, expected an error starting with: " << prefix;
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << r.status();
  EXPECT_THAT(std::string(r.status().message()), StartsWith(prefix)) << r.status();
}

std::vector<double> Data(const v1::Matrix& m) { return {m.data().begin(), m.data().end()}; }

// ---------------------------------------------------------------------------------------------
// TOML and JSON, round trips.

TEST(ParseTest, TomlAndJsonOfTheSameSpecAgree) {
  auto toml = ParseSpecFile(kSpecs + "rich.toml");
  auto json = ParseSpecFile(kSpecs + "rich.json");
  ASSERT_TRUE(toml.ok()) << toml.status();
  ASSERT_TRUE(json.ok()) << json.status();
  std::string diff;
  MessageDifferencer d;
  d.ReportDifferencesToString(&diff);
  EXPECT_TRUE(d.Compare(*toml, *json)) << diff;

  // And the content is what the file says (not two equally empty messages).
  const v1::ExperimentSpec& s = *toml;
  EXPECT_EQ(s.seed(), 18446744073709551ull);
  EXPECT_EQ(s.trials(), 3);
  EXPECT_EQ(s.divergence_cap(), 1e9);
  EXPECT_EQ(s.system().a().rows(), 2u);
  EXPECT_EQ(s.system().a().cols(), 2u);
  EXPECT_THAT(Data(s.system().a()), ElementsAre(0.9, 0.1, 0.0, 1.1));
  EXPECT_EQ(s.system().b().rows(), 2u);
  EXPECT_EQ(s.system().b().cols(), 1u);
  EXPECT_EQ(s.system().schedule().kind(), v1::Schedule::SWITCH);  // written "switch"
  EXPECT_EQ(s.system().schedule().switch_time(), 40);
  EXPECT_THAT(Data(s.system().schedule().a_switch()), ElementsAre(0.5, 0.0, 0.2, 1.2));
  EXPECT_EQ(s.x0().kind(), v1::InitialState::GAUSSIAN);
  EXPECT_THAT(Data(s.x0().cov()), ElementsAre(1.0, 0.5, 0.5, 2.0));
  EXPECT_EQ(s.disturbance().dof(), 5.0);
  EXPECT_FALSE(s.cost().has_eta());
  EXPECT_EQ(s.cost().beta(), 0.5);
  ASSERT_EQ(s.algorithms_size(), 3);
  const v1::AliceParams& a = s.algorithms(0).alice();
  EXPECT_TRUE(a.has_lambda());  // 0 given: present, not the default
  EXPECT_EQ(a.lambda(), 0.0);
  EXPECT_EQ(a.t_c(), 3);
  EXPECT_EQ(a.lambda_norm(), v1::AliceParams::SPECTRAL);
  EXPECT_EQ(a.warmup_actions().rows(), 2u);
  EXPECT_EQ(a.warmup_actions().cols(), 1u);
  EXPECT_TRUE(s.algorithms(1).has_optimal());
  EXPECT_FALSE(s.algorithms(1).has_system());  // null = absent
  const v1::Schedule& own = s.algorithms(2).system().schedule();
  ASSERT_EQ(own.segments_size(), 2);
  EXPECT_EQ(own.segments(1).start(), 50);
  EXPECT_THAT(Data(own.segments(1).d()), ElementsAre(0.0, 0.0, 0.0, 0.001));
  EXPECT_TRUE(ValidateSpec(s).ok()) << ValidateSpec(s);
}

TEST(ParseTest, ProtobufJsonRoundTrips) {
  auto spec = ParseSpecFile(kSpecs + "rich.toml");
  ASSERT_TRUE(spec.ok()) << spec.status();
  for (bool proto_names : {false, true}) {
    google::protobuf::util::JsonPrintOptions options;
    options.preserve_proto_field_names = proto_names;
    std::string json;
    ASSERT_TRUE(google::protobuf::util::MessageToJsonString(*spec, &json, options).ok());
    auto back = Json(json);
    ASSERT_TRUE(back.ok()) << back.status() << "\n" << json;
    EXPECT_TRUE(MessageDifferencer::Equals(*spec, *back)) << json;
  }
}

TEST(ParseTest, EnumsAreCaseInsensitive) {
  auto r = Toml("[system.schedule]\nkind = \"Drift\"\n[cost]\nconvention = \"alice\"\n");
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->system().schedule().kind(), v1::Schedule::DRIFT);
  EXPECT_EQ(r->cost().convention(), v1::Cost::ALICE);
}

// ---------------------------------------------------------------------------------------------
// Unknown fields, wrong types.

TEST(ParseTest, UnknownFieldsAreNamedWithTheKnownOnes) {
  auto r = Toml("[system]\nschedul = {}\n");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(std::string(r.status().message()),
            "system.schedul: unknown field; known: A, B, schedule");
  ExpectError(Toml("horizonn = 5\n"), "horizonn: unknown field; known: name, description");
  ExpectError(Toml("[[algorithms]]\nlabel = \"a\"\n[[algorithms]]\nlabel = \"b\"\n"
                   "[algorithms.alice]\nalpah = 0.9\n"),
              "algorithms[1].alice.alpah: unknown field; known: alpha, lambda, gamma");
  ExpectError(Json(R"({"x0": {"valeu": [1, 2]}})"), "x0.valeu: unknown field");
  ExpectError(
      Json(
          R"({"algorithms": [{"label": "a", "system": {"schedule": {"segments": [{"strat": 0}]}}}]})"),
      "algorithms[0].system.schedule.segments[0].strat: unknown field");
  // Matrix in its message form is walked too.
  ExpectError(Json(R"({"system": {"A": {"rows": 1, "cols": 1, "values": [1]}}})"),
              "system.A.values: unknown field; known: rows, cols, data");
}

TEST(ParseTest, WrongTypesAreNamed) {
  ExpectError(Toml("horizon = \"ten\"\n"), "horizon: expected an integer, got a string");
  ExpectError(Toml("horizon = 1.5\n"), "horizon: expected an integer, got 1.5");
  ExpectError(Toml("horizon = true\n"), "horizon: expected an integer, got a boolean");
  ExpectError(Toml("seed = -1\n"), "seed: -1 is out of range for uint64");
  ExpectError(Json(R"({"horizon": 9223372036854775808})"),
              "horizon: 9223372036854775808 is out of range for int64");
  ExpectError(Toml("x0 = 5\n"), "x0: expected a table, got an integer");
  ExpectError(Toml("[disturbance]\nsigma = 1.0\n"), "disturbance.sigma: expected an array");
  ExpectError(Toml("[disturbance]\nsigma = [1.0, \"a\"]\n"),
              "disturbance.sigma[1]: expected a number, got a string");
  ExpectError(Toml("[[algorithms]]\nlabel = 3\n"), "algorithms[0].label: expected a string");
  ExpectError(Toml("algorithms = { label = \"a\" }\n"), "algorithms: expected an array");
  ExpectError(Toml("[system.schedule]\nkind = \"SWTICH\"\n"),
              "system.schedule.kind: unknown value \"SWTICH\"; known: KIND_UNSPECIFIED, CONSTANT");
  ExpectError(Toml("[system.schedule]\nkind = 2\n"), "system.schedule.kind: expected one of");
  ExpectError(Toml("[[algorithms]]\nlabel = \"a\"\noptimal = 1\n"),
              "algorithms[0].optimal: expected a table");
  ExpectError(Toml("name = 1979-05-27\n"), "name: dates and times are not used");
  // Integral numbers and decimal strings are integers; both are protobuf's JSON forms.
  auto r = Json(R"({"horizon": 1e3, "trials": "12", "seed": "18446744073709551615"})");
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->horizon(), 1000);
  EXPECT_EQ(r->trials(), 12);
  EXPECT_EQ(r->seed(), 18446744073709551615ull);
}

TEST(ParseTest, OneofAndRepeatedKeys) {
  ExpectError(Toml("[[algorithms]]\nlabel = \"a\"\nalice = {}\noptimal = {}\n"),
              "algorithms[0].optimal: only one of the params fields may be set; alice is set too");
  ExpectError(Json(R"({"divergence_cap": 1, "divergenceCap": 2})"), "divergence_cap: given twice");
  ExpectError(Json(R"({"horizon": 1, "horizon": 2})"), "horizon: duplicate key");
  ExpectError(Json(R"({"algorithms": [{"label": "a"}, {"label": "b", "label": "c"}]})"),
              "algorithms[1].label: duplicate key");
  ExpectError(Json(R"({"system": {"A": [[1]], "B": [[1]]}, "system": {}})"),
              "system: duplicate key");
  ExpectError(Toml("horizon = 1\nhorizon = 2\n"), "TOML syntax error at line 2");
}

// ---------------------------------------------------------------------------------------------
// Matrices and non-finite numbers.

TEST(ParseTest, MatrixErrorsAreNamed) {
  auto r = Toml("[system]\nA = [[1, 2, 3], [4, 5], [7, 8, 9]]\n");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(std::string(r.status().message()), "system.A: row 2 has 2 entries, expected 3");
  ExpectError(Toml("[system]\nA = []\n"), "system.A: empty matrix");
  ExpectError(Toml("[system]\nA = [[]]\n"), "system.A: row 1 is empty");
  ExpectError(Toml("[system]\nA = 5\n"),
              "system.A: expected a matrix (an array of rows), got an integer");
  ExpectError(Toml("[system]\nA = [1, 2]\n"), "system.A: row 1 is an integer; expected a row");
  ExpectError(Toml("[system]\nA = [[1, 2], 3]\n"), "system.A: row 2 is an integer; expected a row");
  ExpectError(Toml("[system]\nB = [[1, \"x\"]]\n"), "system.B: row 1, column 2 is a string");
  ExpectError(Toml("[system]\nB = [[1, [2]]]\n"), "system.B: row 1, column 2 is an array");
  ExpectError(Json(R"({"x0": {"cov": [[1, 0], [0, 1], [1]]}})"),
              "x0.cov: row 3 has 1 entries, expected 2");
  // A deep alicebench.v1.Matrix field: rows become {rows, cols, data}.
  auto ok =
      Toml("[[algorithms]]\nlabel = \"a\"\n[algorithms.alice]\nwarmup_actions = [[1, 2, 3]]\n");
  ASSERT_TRUE(ok.ok()) << ok.status();
  EXPECT_EQ(ok->algorithms(0).alice().warmup_actions().rows(), 1u);
  EXPECT_EQ(ok->algorithms(0).alice().warmup_actions().cols(), 3u);
}

TEST(ParseTest, NonFiniteTomlNumbersAreRefused) {
  ExpectError(Toml("divergence_cap = nan\n"), "divergence_cap: not finite");
  ExpectError(Toml("divergence_cap = +inf\n"), "divergence_cap: not finite");
  ExpectError(Toml("[disturbance]\nsigma = [1.0, -inf]\n"), "disturbance.sigma[1]: not finite");
  ExpectError(Toml("[system]\nA = [[1.0, inf], [0.0, 1.0]]\n"),
              "system.A: row 1, column 2 is not finite");
  ExpectError(Toml("[[algorithms]]\nlabel = \"a\"\nalice = { alpha = nan }\n"),
              "algorithms[0].alice.alpha: not finite");
}

TEST(ParseTest, NonFiniteJsonSpellingsAreRefused) {
  // protobuf's own JSON parser would take these for doubles.
  ExpectError(Json(R"({"divergence_cap": "NaN"})"), "divergence_cap: not finite");
  ExpectError(Json(R"({"divergence_cap": "-Infinity"})"), "divergence_cap: not finite");
  ExpectError(Json(R"({"disturbance": {"sigma": [1, "Infinity"]}})"),
              "disturbance.sigma[1]: not finite");
  ExpectError(Json(R"({"system": {"A": [["-Infinity"]]}})"),
              "system.A: row 1, column 1 is not finite");
  ExpectError(Json(R"({"system": {"A": {"rows": 1, "cols": 1, "data": ["NaN"]}}})"),
              "system.A.data[0]: not finite");
  ExpectError(Json(R"({"divergence_cap": 1e400})"), "JSON: number overflow");
}

// ---------------------------------------------------------------------------------------------
// Syntax errors and truncation.

TEST(ParseTest, SyntaxErrorsGiveLineAndColumn) {
  ExpectError(Toml("name = \"a\"\nhorizon = \n"), "TOML syntax error at line 2, column");
  ExpectError(Json("{\n  \"name\": \"a\",\n  \"horizon\": ]\n}"),
              "JSON syntax error: parse error at line 3, column");
  ExpectError(Json(""), "JSON syntax error");
  ExpectError(Json("[1, 2]"), "(root): expected a table");
}

TEST(ParseTest, TruncatedFilesNeverCrash) {
  for (const char* file : {"rich.toml", "rich.json"}) {
    const std::string text = ReadFile(kSpecs + file);
    ASSERT_GT(text.size(), 500u) << file;
    const SpecFormat format =
        std::string(file).ends_with(".json") ? SpecFormat::kJson : SpecFormat::kToml;
    int errors = 0;
    for (size_t len = 0; len < text.size(); ++len) {
      const auto r = ParseSpec(std::string_view(text).substr(0, len), format);
      if (!r.ok()) {
        ++errors;
        EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << file << " " << len;
        EXPECT_FALSE(r.status().message().empty());
      }
    }
    EXPECT_GT(errors, 0) << file;  // most prefixes are broken documents
    EXPECT_TRUE(ParseSpec(text, format).ok()) << file;
  }
}

// ---------------------------------------------------------------------------------------------
// The EXPLICIT CSV sequence.

class CsvTest : public ::testing::Test {
 protected:
  // Writes `csv` next to a spec that reads it and parses the spec.
  absl::StatusOr<v1::ExperimentSpec> WithCsv(const std::string& csv) {
    const std::string dir = ::testing::TempDir();
    std::ofstream(dir + "/spec_io_test.csv", std::ios::binary) << csv;
    return ParseSpec("[disturbance]\nkind = \"EXPLICIT\"\ncsv_path = \"spec_io_test.csv\"\n",
                     SpecFormat::kToml, dir);
  }
};

TEST_F(CsvTest, LoadsTheSequenceRelativeToTheSpecFile) {
  auto r = ParseSpecFile(kSpecs + "explicit_csv.toml");
  ASSERT_TRUE(r.ok()) << r.status();
  const v1::Disturbance& d = r->disturbance();
  EXPECT_TRUE(d.csv_path().empty());
  EXPECT_EQ(d.sequence().rows(), 4u);
  EXPECT_EQ(d.sequence().cols(), 2u);
  // tests/data/specs/w.csv: a header, a blank line, a CRLF line, a '+' sign.
  EXPECT_THAT(Data(d.sequence()), ElementsAre(0.5, -0.25, 1e-3, 2.0, -1.0, 3.5, 0.0, 0.0));
  EXPECT_TRUE(ValidateSpec(*r).ok()) << ValidateSpec(*r);
}

TEST_F(CsvTest, ErrorsNameTheLine) {
  auto r = ParseSpecFile(kSpecs + "bad_row.toml");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(r.status().message()), HasSubstr("disturbance.csv_path: "));
  EXPECT_THAT(std::string(r.status().message()),
              HasSubstr("bad_row.csv\" line 3: column 2 is not a number (\"x7\")"));

  ExpectError(WithCsv("1,2\n3\n"), "disturbance.csv_path: ");
  EXPECT_THAT(std::string(WithCsv("1,2\n3\n").status().message()),
              HasSubstr("line 2 has 1 columns, expected 2"));
  EXPECT_THAT(std::string(WithCsv("a,b\n1,2\nnan,1\n").status().message()),
              HasSubstr("line 3: column 1 is not finite"));
  EXPECT_THAT(std::string(WithCsv("a,b\n1,2\n1,inf\n").status().message()),
              HasSubstr("line 3: column 2 is not finite"));
  EXPECT_THAT(std::string(WithCsv("1,2\n1,,3\n").status().message()),
              HasSubstr("line 2: column 2 is not a number"));
  // A first line with some numbers is a bad data row, not a header.
  EXPECT_THAT(std::string(WithCsv("1,x\n2,3\n").status().message()),
              HasSubstr("line 1: column 2 is not a number (\"x\")"));
  EXPECT_THAT(std::string(WithCsv("w1,w2\n").status().message()), HasSubstr("has no data rows"));
  EXPECT_THAT(std::string(WithCsv("").status().message()), HasSubstr("has no data rows"));
  ExpectError(ParseSpec("[disturbance]\nkind = \"EXPLICIT\"\ncsv_path = \"no_such.csv\"\n",
                        SpecFormat::kToml, ::testing::TempDir()),
              "disturbance.csv_path: cannot read");
  ExpectError(ParseSpec("[disturbance]\ncsv_path = \"w.csv\"\n", SpecFormat::kToml, kSpecs),
              "disturbance.csv_path: only for kind EXPLICIT");
  ExpectError(
      ParseSpec("[disturbance]\nkind = \"EXPLICIT\"\ncsv_path = \"w.csv\"\nsequence = [[1, 2]]\n",
                SpecFormat::kToml, kSpecs),
      "disturbance.csv_path: give either sequence or csv_path");
}

// The CSV (and spec) reader opens only regular files: a FIFO would block it for ever, a device
// never ends, and its messages quote at most a short excerpt of a line.
TEST_F(CsvTest, RefusesFilesThatAreNotRegular) {
  const std::string dir = ::testing::TempDir();
  const std::string fifo = dir + "/spec_io_test.fifo";
  std::remove(fifo.c_str());
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0) << std::strerror(errno);
  for (const auto& [path, what] :
       std::vector<std::pair<std::string, std::string>>{{fifo, "a FIFO"},
                                                        {"/dev/zero", "a device"},
                                                        {"/dev/null", "a device"},
                                                        {dir, "a directory"}}) {
    auto r =
        ParseSpec(absl::StrCat("[disturbance]\nkind = \"EXPLICIT\"\ncsv_path = \"", path, "\"\n"),
                  SpecFormat::kToml, dir);
    ASSERT_FALSE(r.ok()) << path;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << path;
    EXPECT_THAT(std::string(r.status().message()),
                HasSubstr(absl::StrCat("is not a regular file (it is ", what, ")")))
        << path;
  }
  // Spec files likewise (the extension is checked first, so the FIFO needs one).
  const std::string fifo_spec = dir + "/spec_io_test_fifo.toml";
  std::remove(fifo_spec.c_str());
  ASSERT_EQ(::mkfifo(fifo_spec.c_str(), 0600), 0) << std::strerror(errno);
  auto f = ParseSpecFile(fifo_spec);
  ASSERT_FALSE(f.ok());
  EXPECT_THAT(std::string(f.status().message()), HasSubstr("is not a regular file (it is a FIFO)"));
  std::remove(fifo_spec.c_str());
  std::remove(fifo.c_str());
}

TEST_F(CsvTest, QuotesAtMostAShortEscapedExcerpt) {
  // A field of 5000 characters, with bytes that are not UTF-8 and a control character.
  const std::string field = std::string(2500, 'z') + "\xff\xfe\x01" + std::string(2500, 'y');
  auto r = WithCsv("1,2\n3," + field + "\n");
  ASSERT_FALSE(r.ok());
  const std::string m(r.status().message());
  EXPECT_THAT(m, HasSubstr("line 2: column 2 is not a number (\"zzzz"));
  EXPECT_THAT(m, HasSubstr("more bytes)"));
  EXPECT_LT(m.size(), 600u) << m;
  EXPECT_EQ(m.find('\xff'), std::string::npos);
  // A line longer than any row of the format is refused rather than read without end.
  auto r2 = WithCsv("1,2\n" + std::string(200000, '7') + "\n");
  ASSERT_FALSE(r2.ok());
  EXPECT_THAT(std::string(r2.status().message()), HasSubstr("line 2 is longer than"));
}

// With file resolution off (the server's parser), every spelling of a file reference is refused
// by the field's descriptor, and no file is read: the spec names an existing, valid CSV.
TEST(NoFilesTest, EverySpellingOfAFileReferenceIsRefused) {
  ParseOptions no_files;
  no_files.resolve_files = false;
  no_files.base_dir = kSpecs;  // w.csv is there and valid: resolution would succeed
  const std::string head = "horizon = 4\n[disturbance]\nkind = \"EXPLICIT\"\n";
  for (const std::string& key :
       {std::string("csv_path"), std::string("csvPath"), std::string("\"csv_path\""),
        std::string("'csvPath'"), std::string("\"csv\\u005fpath\"")}) {
    auto r = ParseSpec(head + key + " = \"w.csv\"\n", SpecFormat::kToml, no_files);
    ASSERT_FALSE(r.ok()) << key;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << key;
    EXPECT_THAT(std::string(r.status().message()),
                StartsWith("disturbance.csv_path: names a file; this parser opens no file"))
        << key;
    // The same document resolves with files on: the refusal is the option, not the text.
    EXPECT_TRUE(ParseSpec(head + key + " = \"w.csv\"\n", SpecFormat::kToml, kSpecs).ok()) << key;
  }
  for (const std::string& key : {std::string("csv_path"), std::string("csvPath"),
                                 std::string("csv\\u005fpath"), std::string("csv\\u0050ath")}) {
    auto r = ParseSpec("{\"disturbance\": {\"kind\": \"EXPLICIT\", \"" + key + "\": \"w.csv\"}}",
                       SpecFormat::kJson, no_files);
    ASSERT_FALSE(r.ok()) << key;
    EXPECT_THAT(std::string(r.status().message()), StartsWith("disturbance.csv_path: names a file"))
        << key;
  }
  // Dotted keys and inline tables reach the same field.
  EXPECT_FALSE(ParseSpec("disturbance.csv_path = \"w.csv\"\n", SpecFormat::kToml, no_files).ok());
  EXPECT_FALSE(
      ParseSpec("disturbance = { csvPath = \"w.csv\" }\n", SpecFormat::kToml, no_files).ok());
}

// A spec built as a message (the API's `spec`) that still names a file is refused at validation.
TEST(NoFilesTest, ValidationRefusesAMessageThatNamesAFile) {
  auto r = ParseSpecFile(kSpecs + "explicit_csv.toml");
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_TRUE(RefuseFileReferences(*r).ok());
  r->mutable_disturbance()->set_csv_path("/etc/passwd");
  const absl::Status s = RefuseFileReferences(*r);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), StartsWith("disturbance.csv_path: names a file"));
}

TEST(ErrorEchoTest, MessagesQuoteABoundedEscapedExcerptOfTheInput) {
  const std::string big(4000, 'Q');
  const std::vector<std::pair<std::string, SpecFormat>> inputs = {
      {"[cost]\nconvention = \"" + big + "\"\n", SpecFormat::kToml},                // enum value
      {"horizon = \"" + big + "\"\n", SpecFormat::kToml},                           // wrong type
      {"[system]\n" + big + " = 1\n", SpecFormat::kToml},                           // unknown key
      {"{\"" + big + "\": 1}", SpecFormat::kJson},                                  // unknown key
      {"{\"horizon\": 1, \"horizon\": 2, \"" + big + "\": [}", SpecFormat::kJson},  // syntax
      {"{\"name\": \"\xff\xfe" + big + "\"}", SpecFormat::kJson},                   // not UTF-8
      {"name = \"\xff\xfe" + big + "\"\n", SpecFormat::kToml},                      // not UTF-8
      {"[cost]\nconvention = \"\xc0\xaf" + big + "\"\n", SpecFormat::kToml},
  };
  for (const auto& [text, format] : inputs) {
    auto r = ParseSpec(text, format);
    ASSERT_FALSE(r.ok()) << text.substr(0, 40);
    const std::string m(r.status().message());
    EXPECT_LT(m.size(), 700u) << m;
    EXPECT_EQ(m.find(std::string(kMaxQuotedChars + 110, 'Q')), std::string::npos) << m;
    EXPECT_TRUE(
        google::protobuf::internal::IsStructurallyValidUTF8(m.data(), static_cast<int>(m.size())))
        << m;
  }
}

TEST(ParseFileTest, ExtensionsAndMissingFiles) {
  auto r = ParseSpecFile(kSpecs + "w.csv");
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(r.status().message()), HasSubstr("use .toml or .json"));
  r = ParseSpecFile(kSpecs + "does_not_exist.toml");
  EXPECT_EQ(r.status().code(), absl::StatusCode::kNotFound);
  // Errors inside a file are prefixed with the file's path.
  const std::string bad = ::testing::TempDir() + "/spec_io_test_bad.toml";
  std::ofstream(bad) << "[system]\nA = [[1, 2], [3]]\n";
  r = ParseSpecFile(bad);
  EXPECT_EQ(std::string(r.status().message()), bad + ": system.A: row 2 has 1 entries, expected 2");
}

// ---------------------------------------------------------------------------------------------
// Canonical bytes and the hash.

TEST(CanonicalTest, StableAcrossFormatsCopiesAndRoundTrips) {
  auto toml = ParseSpecFile(kSpecs + "rich.toml");
  auto json = ParseSpecFile(kSpecs + "rich.json");
  ASSERT_TRUE(toml.ok() && json.ok());
  const std::string bytes = CanonicalBytes(*toml);
  EXPECT_FALSE(bytes.empty());
  EXPECT_EQ(bytes, CanonicalBytes(*json));
  EXPECT_EQ(bytes, CanonicalBytes(*toml));
  v1::ExperimentSpec back;
  ASSERT_TRUE(back.ParseFromString(bytes));
  EXPECT_TRUE(MessageDifferencer::Equals(back, *toml));
  EXPECT_EQ(CanonicalBytes(back), bytes);
  EXPECT_EQ(SpecHash(back), SpecHash(*toml));

  v1::ExperimentSpec changed = *toml;
  changed.mutable_algorithms(0)->mutable_alice()->set_alpha(0.95000000000000007);
  EXPECT_NE(CanonicalBytes(changed), bytes);
  EXPECT_NE(SpecHash(changed), SpecHash(*toml));
}

TEST(CanonicalTest, HashIsFnv1a64OfTheCanonicalBytes) {
  // The empty message serialises to no bytes: FNV-1a's offset basis (the FNV specification).
  EXPECT_EQ(SpecHash(v1::ExperimentSpec()), 0xcbf29ce484222325ull);
  // Against an independent FNV-1a in Python, over the bytes of a preset.
  auto spec = ParseSpecFile(kExperiments + "alice_exp2.toml");
  ASSERT_TRUE(spec.ok()) << spec.status();
  const std::string path = ::testing::TempDir() + "/spec_io_test_canonical.bin";
  std::ofstream(path, std::ios::binary) << CanonicalBytes(*spec);
  const std::string cmd = std::string(ALICEBENCH_PYTHON) +
                          " -c \"import sys\nh=0xcbf29ce484222325\n"
                          "for b in open(sys.argv[1],'rb').read():\n"
                          "  h=((h^b)*0x100000001b3)%(1<<64)\nprint(h)\" " +
                          path;
  FILE* p = popen(cmd.c_str(), "r");
  ASSERT_NE(p, nullptr);
  char buf[64] = {0};
  ASSERT_NE(fgets(buf, sizeof buf, p), nullptr);
  ASSERT_EQ(pclose(p), 0);
  EXPECT_EQ(std::stoull(buf), SpecHash(*spec));
}

// The complete example of docs/spec-format.md parses and validates (the doc cannot drift).
TEST(DocsTest, SpecFormatExampleIsValid) {
  const std::string doc = ReadFile(ALICEBENCH_SOURCE_DIR "/docs/spec-format.md");
  const size_t begin = doc.find("```toml\n");
  ASSERT_NE(begin, std::string::npos);
  const size_t end = doc.find("```", begin + 8);
  ASSERT_NE(end, std::string::npos);
  auto spec = Toml(doc.substr(begin + 8, end - begin - 8));
  ASSERT_TRUE(spec.ok()) << spec.status();
  EXPECT_TRUE(ValidateSpec(*spec).ok()) << ValidateSpec(*spec);
  EXPECT_EQ(spec->algorithms_size(), 2);
  EXPECT_EQ(spec->system().schedule().kind(), v1::Schedule::SWITCH);
}

// ---------------------------------------------------------------------------------------------
// The paper presets (paper Section 5, SPEC section 5).

const std::vector<double> kDeanA = {1.01, 0.01, 0.0, 0.01, 1.01, 0.01, 0.0, 0.01, 1.01};
const std::vector<double> kI3 = {1, 0, 0, 0, 1, 0, 0, 0, 1};

v1::ExperimentSpec Preset(const std::string& name) {
  auto spec = ParseSpecFile(kExperiments + name + ".toml");
  EXPECT_TRUE(spec.ok()) << spec.status();
  if (!spec.ok()) return {};
  EXPECT_TRUE(ValidateSpec(*spec).ok()) << name << ": " << ValidateSpec(*spec);
  EXPECT_EQ(spec->name(), name);
  EXPECT_THAT(Data(spec->system().a()), ::testing::ElementsAreArray(kDeanA));
  EXPECT_THAT(Data(spec->system().b()), ::testing::ElementsAreArray(kI3));
  EXPECT_EQ(spec->cost().convention(), v1::Cost::ALICE);
  EXPECT_EQ(spec->cost().eta(), 10.0);
  EXPECT_EQ(spec->cost().beta(), 1.0);
  EXPECT_EQ(spec->trials(), 500);
  for (const v1::AlgorithmSpec& a : spec->algorithms()) {
    if (!a.has_alice()) continue;
    // The paper's settings (Section 5): gamma 1.2, alpha 0.9, lambda 0.001, t_w = t_c = 1.
    EXPECT_EQ(a.alice().alpha(), 0.9);
    EXPECT_EQ(a.alice().lambda(), 0.001);
    EXPECT_EQ(a.alice().gamma(), 1.2);
    EXPECT_EQ(a.alice().t_w(), 1);
    EXPECT_EQ(a.alice().t_c(), 1);
  }
  return *spec;
}

std::vector<std::string> Labels(const v1::ExperimentSpec& s) {
  std::vector<std::string> out;
  for (const auto& a : s.algorithms()) out.push_back(a.label());
  return out;
}

TEST(PresetTest, Experiment1) {
  const v1::ExperimentSpec s = Preset("alice_exp1");
  EXPECT_EQ(s.horizon(), 1000);
  EXPECT_EQ(s.system().schedule().kind(), v1::Schedule::KIND_UNSPECIFIED);
  EXPECT_THAT(s.disturbance().sigma(), ElementsAre(1.0, 1.0, 1.0));
  EXPECT_THAT(s.x0().value(), ElementsAre(0.0, 0.0, 0.0));
  // The paper's two, then the Dean et al. set added for issue 3 (SPEC section 5).
  EXPECT_THAT(Labels(s),
              ElementsAre("alice", "optimal", "nominal", "ofu", "ts", "sls_fir", "sls_cl"));
  EXPECT_TRUE(s.algorithms(5).has_sls_fir());
  EXPECT_TRUE(s.algorithms(6).has_sls_cl());
  EXPECT_TRUE(s.algorithms(1).has_optimal());
}

TEST(PresetTest, Experiment2) {
  const v1::ExperimentSpec s = Preset("alice_exp2");
  EXPECT_EQ(s.horizon(), 200);
  EXPECT_THAT(s.disturbance().sigma(), ElementsAre(0.1, 0.1, 0.1));
  EXPECT_THAT(s.x0().value(), ElementsAre(5.0, 5.0, 5.0));
  EXPECT_EQ(s.system().schedule().kind(), v1::Schedule::SWITCH);
  EXPECT_EQ(s.system().schedule().switch_time(), 10);
  std::vector<double> a_prime = kDeanA;
  a_prime[0] = 4.01;  // the paper's A'
  EXPECT_THAT(Data(s.system().schedule().a_switch()), ::testing::ElementsAreArray(a_prime));
  EXPECT_THAT(Labels(s), ElementsAre("alice", "alice_noswitch"));
  const v1::System& own = s.algorithms(1).system();
  EXPECT_EQ(own.schedule().kind(), v1::Schedule::CONSTANT);
  EXPECT_THAT(Data(own.a()), ::testing::ElementsAreArray(kDeanA));
  EXPECT_FALSE(own.has_b());
  EXPECT_FALSE(s.algorithms(0).has_system());
}

TEST(PresetTest, Experiment3) {
  const v1::ExperimentSpec s = Preset("alice_exp3");
  EXPECT_EQ(s.horizon(), 200);
  EXPECT_THAT(s.disturbance().sigma(), ElementsAre(0.1, 0.1, 0.1));
  EXPECT_THAT(s.x0().value(), ElementsAre(5.0, 5.0, 5.0));
  EXPECT_EQ(s.system().schedule().kind(), v1::Schedule::DRIFT);
  // A_t[0,0] = 1.01 + 0.1 t: D = 0.1 e1 e1'.
  EXPECT_THAT(Data(s.system().schedule().d()), ElementsAre(0.1, 0, 0, 0, 0, 0, 0, 0, 0));
  EXPECT_THAT(Labels(s), ElementsAre("alice"));
}

TEST(PresetTest, Dean2018) {
  // Not Preset(): that checks the paper's ALICE-convention settings; dean2018 is in DEAN's.
  absl::StatusOr<v1::ExperimentSpec> parsed = ParseSpecFile(kExperiments + "dean2018.toml");
  ASSERT_TRUE(parsed.ok()) << parsed.status();
  ASSERT_TRUE(ValidateSpec(*parsed).ok()) << ValidateSpec(*parsed);
  const v1::ExperimentSpec& s = *parsed;
  EXPECT_EQ(s.horizon(), 200);
  EXPECT_EQ(s.cost().convention(), v1::Cost::DEAN);
  EXPECT_TRUE(s.has_protocol());
  EXPECT_THAT(Labels(s), ElementsAre("optimal", "nominal", "ofu", "ts", "sls_fir", "sls_cl"));
  EXPECT_EQ(s.algorithms(4).sls_fir().fir_length(), 12);
  EXPECT_EQ(s.algorithms(4).sls_fir().error_bound().mode(), v1::ErrorBoundParams::ORACLE);
}

}  // namespace
}  // namespace alicebench
