// client/report.cc, figure.cc and local_report.cc: the CSV and JSON parse back to the curves'
// numbers, the table shows what it must, the figure is a real PNG/SVG (when gnuplot is
// installed), the trial dump round-trips. The fixture's ReportInfo and curves are what
// `run --local` renders (FillReportInfo, ComputeReportCurves), the messages GetJob and GetCurves
// return.
#include "client/report.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "client/figure.h"
#include "client/local_report.h"
#include "server/report_info.h"

namespace alicebench {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
namespace fs = std::filesystem;

constexpr double kInf = std::numeric_limits<double>::infinity();

v1::Matrix Mat(std::initializer_list<double> row_major, uint32_t rows, uint32_t cols) {
  v1::Matrix m;
  m.set_rows(rows);
  m.set_cols(cols);
  for (double v : row_major) m.add_data(v);
  return m;
}

// T = 1000 with the default grid (dense to 1000), two labels of the LQR policy, ALICE cost.
v1::ExperimentSpec Spec(int64_t T, int64_t trials) {
  v1::ExperimentSpec s;
  s.set_name("Bob's \"report\", test");  // quotes and a comma: gnuplot/JSON quoting
  *s.mutable_system()->mutable_a() = Mat({1.01, 0.1, 0.0, 0.95}, 2, 2);
  *s.mutable_system()->mutable_b() = Mat({0.0, 1.0}, 2, 1);
  s.mutable_disturbance()->add_sigma(1.0);
  s.mutable_disturbance()->add_sigma(0.5);
  s.mutable_cost()->set_convention(v1::Cost::ALICE);
  s.mutable_cost()->set_eta(2.0);
  s.mutable_cost()->set_beta(1.0);
  s.set_horizon(T);
  s.set_trials(trials);
  s.set_seed(5);
  for (const char* label : {"lqr_a", "lqr.b"}) {
    v1::AlgorithmSpec* a = s.add_algorithms();
    a->set_label(label);
    a->mutable_optimal();
  }
  return s;
}

std::shared_ptr<const Experiment> Make(const v1::ExperimentSpec& spec) {
  absl::StatusOr<std::shared_ptr<const Experiment>> e = Experiment::Create(spec);
  EXPECT_TRUE(e.ok()) << e.status();
  return e.ok() ? *e : nullptr;
}

// Hand-made trials: regret grows like sqrt(k) scaled per trial, a state norm that decays;
// trials 0-2 of the second algorithm diverge at k = 300 (a third of them: the top quartile
// and the CI's upper end turn +inf there).
std::vector<TrialResult> Results(const Experiment& e) {
  std::vector<TrialResult> out;
  const std::vector<int64_t>& grid = e.checkpoints();
  for (int a = 0; a < 2; ++a) {
    for (int64_t t = 0; t < e.trials(); ++t) {
      TrialResult r;
      r.algorithm = a;
      r.trial = t;
      for (int64_t k : grid) {
        const double kd = static_cast<double>(k);
        const double scale = (1.0 + 0.1 * static_cast<double>(t)) * (a == 0 ? 1.0 : 2.0);
        r.cum_comparator_cost.push_back(3.0 * kd);
        r.cum_cost.push_back(3.0 * kd + scale * std::sqrt(kd) - 1.0);
        r.x_norm2.push_back(1.0 + scale * 5.0 / (1.0 + 0.05 * kd));
        r.x_norminf.push_back(r.x_norm2.back());
        r.u_norm2.push_back(0.5);
        r.counters.emplace_back();
      }
      if (a == 1 && t < 3) {
        r.outcome = Outcome::kDiverged;
        r.failure_step = 300;
        for (size_t i = 0; i < grid.size(); ++i) {
          if (grid[i] >= 300) r.cum_cost[i] = r.x_norm2[i] = r.x_norminf[i] = kInf;
        }
      }
      out.push_back(std::move(r));
    }
  }
  return out;
}

std::vector<std::string> SplitCsvLine(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        cur += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        cur += c;
      }
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      out.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  out.push_back(cur);
  return out;
}

double ParseNum(const std::string& s) { return std::strtod(s.c_str(), nullptr); }

class ReportTest : public ::testing::Test {
 protected:
  void SetUp() override {
    e_ = Make(Spec(1000, 9));
    ASSERT_NE(e_, nullptr);
    results_ = Results(*e_);
    FillReportInfo(*e_, &info_);
    absl::StatusOr<std::vector<v1::GetCurvesResponse>> c =
        ComputeReportCurves(*e_, results_, ReportMetrics(info_));
    ASSERT_TRUE(c.ok()) << c.status();
    curves_ = *std::move(c);
    dir_ = fs::temp_directory_path() /
           ("alicebench_report_test_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  std::shared_ptr<const Experiment> e_;
  std::vector<TrialResult> results_;
  v1::ReportInfo info_;
  std::vector<v1::GetCurvesResponse> curves_;
  fs::path dir_;
};

TEST_F(ReportTest, MetricsFollowTheDynamics) {
  // Constant A: both regrets and the state norm.
  ASSERT_EQ(curves_.size(), 3u);
  EXPECT_EQ(curves_[0].metric(), v1::REGRET_PATH);
  EXPECT_EQ(curves_[1].metric(), v1::REGRET_AVG);
  EXPECT_EQ(curves_[2].metric(), v1::STATE_NORM2);
  v1::ExperimentSpec spec = Spec(100, 3);
  v1::Schedule* s = spec.mutable_system()->mutable_schedule();
  s->set_kind(v1::Schedule::SWITCH);
  s->set_switch_time(50);
  *s->mutable_a_switch() = Mat({1.2, 0.1, 0.0, 0.9}, 2, 2);
  const auto varying = Make(spec);
  ASSERT_NE(varying, nullptr);
  v1::ReportInfo varying_info;
  FillReportInfo(*varying, &varying_info);
  const std::vector<v1::Metric> m = ReportMetrics(varying_info);
  EXPECT_EQ(m, (std::vector<v1::Metric>{v1::REGRET_PATH, v1::STATE_NORM2}));
}

TEST_F(ReportTest, SummaryStepsAreRoundCheckpointsEndingAtT) {
  EXPECT_EQ(SummarySteps(info_), (std::vector<int64_t>{10, 50, 100, 200, 500, 1000}));
  const auto small = Make(Spec(120, 2));
  ASSERT_NE(small, nullptr);
  v1::ReportInfo small_info;
  FillReportInfo(*small, &small_info);
  EXPECT_EQ(SummarySteps(small_info), (std::vector<int64_t>{10, 50, 100, 120}));
  // A long horizon with a log grid: at most six, each a checkpoint, the last is T.
  v1::ExperimentSpec spec = Spec(1000000, 2);
  spec.mutable_checkpoints()->set_dense_until(100);
  spec.mutable_checkpoints()->set_log_points(60);
  const auto big = Make(spec);
  ASSERT_NE(big, nullptr);
  v1::ReportInfo big_info;
  FillReportInfo(*big, &big_info);
  const std::vector<int64_t> steps = SummarySteps(big_info);
  EXPECT_LE(steps.size(), 6u);
  EXPECT_EQ(steps.back(), 1000000);
  EXPECT_EQ(steps.front(), 10);
  for (int64_t k : steps) {
    EXPECT_TRUE(std::binary_search(big->checkpoints().begin(), big->checkpoints().end(), k))
        << k;
  }
}

TEST_F(ReportTest, SummaryTableShowsConventionContractsOutcomesAndQuartiles) {
  std::ostringstream os;
  PrintSummaryTable(os, info_, curves_);
  const std::string text = os.str();
  EXPECT_THAT(text, HasSubstr("cost convention: ALICE"));
  EXPECT_THAT(text, HasSubstr("9 of 9 trials: 9 OK, 0 DIVERGED, 0 ALGORITHM_FAILED"));
  EXPECT_THAT(text, HasSubstr("9 of 9 trials: 6 OK, 3 DIVERGED, 0 ALGORITHM_FAILED"));
  EXPECT_THAT(text, HasSubstr("knows: B, cost; ORACLE: true A"));
  EXPECT_THAT(text, HasSubstr("[oracle-informed baseline]"));
  EXPECT_THAT(text, HasSubstr("R_path"));
  EXPECT_THAT(text, HasSubstr("R_avg"));
  EXPECT_THAT(text, HasSubstr("||x||_2"));
  // J* as the experiment computed it, to the table's four significant digits.
  const size_t at = text.find("J* = ");
  ASSERT_NE(at, std::string::npos);
  const double J = e_->dynamics(0).J_star();
  EXPECT_NEAR(std::strtod(text.c_str() + at + 5, nullptr), J, 5e-4 * J);
  // The median R_path at k = 100 for "lqr_a": trials t = 0..8 give (1 + 0.1 t) 10 - 1,
  // median t = 4: 13.
  EXPECT_THAT(text, HasSubstr("13.00"));
  // Every data row of a block has the same width (aligned columns).
  std::istringstream lines(text);
  std::string line;
  std::map<size_t, int> widths;
  while (std::getline(lines, line)) {
    if (line.rfind("  ", 0) == 0 && line.find('[') != std::string::npos) ++widths[line.size()];
  }
  EXPECT_GE(widths.size(), 1u);
  EXPECT_LE(widths.size(), 2u);  // one width per algorithm block at most
  std::cout << text;             // for a human reading the test log
}

TEST_F(ReportTest, CsvParsesBackToTheCurves) {
  // Both fixture algorithms are `optimal` (told the true A); give the first an honest contract
  // so both values of oracle_informed are written and checked.
  std::vector<v1::GetCurvesResponse> curves = curves_;
  for (v1::GetCurvesResponse& mc : curves) {
    ASSERT_FALSE(mc.curves().empty());
    *mc.mutable_curves(0)->mutable_contract() = v1::InformationContract();
    mc.mutable_curves(0)->mutable_contract()->set_knows_b(true);
  }
  std::ostringstream os;
  ASSERT_TRUE(WriteCurvesCsv(os, info_, curves).ok());
  std::istringstream in(os.str());
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  const std::vector<std::string> header = SplitCsvLine(line);
  EXPECT_EQ(header, (std::vector<std::string>{"algorithm", "metric", "step", "trials", "q25",
                                              "median", "q75", "median_lo", "median_hi",
                                              "ci_level", "convention", "oracle_informed"}));
  size_t rows = 0, infinities = 0;
  std::map<std::string, size_t> oracle_rows;
  std::map<std::string, const v1::AlgorithmCurve*> by_key;
  for (const v1::GetCurvesResponse& mc : curves)
    for (const v1::AlgorithmCurve& c : mc.curves())
      by_key[c.label() + "|" + MetricName(mc.metric())] = &c;
  std::map<std::string, size_t> next_step;
  while (std::getline(in, line)) {
    const std::vector<std::string> f = SplitCsvLine(line);
    ASSERT_EQ(f.size(), header.size()) << line;
    const std::string key = f[0] + "|" + f[1];
    ASSERT_TRUE(by_key.count(key)) << key;
    const v1::AlgorithmCurve& c = *by_key[key];
    const int s = static_cast<int>(next_step[key]++);
    ASSERT_LT(s, c.steps_size());
    EXPECT_EQ(std::stoll(f[2]), c.steps(s));
    EXPECT_EQ(std::stoll(f[3]), c.trials());
    for (int q = 0; q < 3; ++q) {
      EXPECT_EQ(ParseNum(f[4 + q]), c.quantiles(q).values(s)) << line;  // %.17g: bit-exact
      infinities += std::isinf(ParseNum(f[4 + q]));
    }
    EXPECT_EQ(ParseNum(f[7]), c.median_lo(s));
    EXPECT_EQ(ParseNum(f[8]), c.median_hi(s));
    EXPECT_EQ(ParseNum(f[9]), 0.95);
    EXPECT_EQ(f[10], "ALICE");
    EXPECT_EQ(f[11], f[0] == "lqr_a" ? "0" : "1") << line;
    ++oracle_rows[f[11]];
    ++rows;
  }
  EXPECT_EQ(rows, 3 * 2 * e_->checkpoints().size());
  EXPECT_EQ(next_step.size(), 6u);  // every (algorithm, metric)
  EXPECT_GT(infinities, 0u);        // "lqr.b" from k = 300: inf survives the round trip
  EXPECT_EQ(oracle_rows.size(), 2u) << "the fixture has an honest and an oracle-informed one";
}

TEST_F(ReportTest, JsonParsesWithContractsOutcomesAndCurves) {
  std::ostringstream os;
  ASSERT_TRUE(WriteCurvesJson(os, info_, curves_).ok());
  const nlohmann::json doc = nlohmann::json::parse(os.str());
  EXPECT_EQ(doc["experiment"], e_->spec().name());
  EXPECT_EQ(doc["convention"], "ALICE");
  EXPECT_EQ(doc["horizon"], 1000);
  EXPECT_EQ(doc["trials"], 9);
  ASSERT_EQ(doc["algorithms"].size(), 2u);
  const nlohmann::json& b = doc["algorithms"][1];
  EXPECT_EQ(b["label"], "lqr.b");
  EXPECT_EQ(b["outcomes"]["DIVERGED"], 3);
  EXPECT_EQ(b["outcomes"]["OK"], 6);
  EXPECT_EQ(b["contract"]["knows_A"], true);
  EXPECT_EQ(b["oracle_informed"], true);
  EXPECT_DOUBLE_EQ(b["J_star"].get<double>(), e_->dynamics(0).J_star());
  ASSERT_EQ(doc["metrics"].size(), 3u);
  for (size_t m = 0; m < 3; ++m) {
    const nlohmann::json& jm = doc["metrics"][m];
    EXPECT_EQ(jm["metric"], MetricName(curves_[m].metric()));
    for (size_t a = 0; a < 2; ++a) {
      const nlohmann::json& jc = jm["curves"][a];
      const v1::AlgorithmCurve& c = curves_[m].curves(static_cast<int>(a));
      EXPECT_EQ(jc["steps"].get<std::vector<int64_t>>(),
                std::vector<int64_t>(c.steps().begin(), c.steps().end()));
      const nlohmann::json& med = jc["quantiles"]["median"];
      ASSERT_EQ(med.size(), static_cast<size_t>(c.steps_size()));
      for (int s = 0; s < c.steps_size(); ++s) {
        const double v = c.quantiles(1).values(s);
        if (std::isfinite(v)) {
          EXPECT_EQ(med[s].get<double>(), v);
        } else {
          EXPECT_TRUE(med[s].is_null());
        }
      }
    }
  }
}

bool HasProgram(const std::string& name) {
  const char* path = std::getenv("PATH");
  std::istringstream dirs(path ? path : "");
  std::string d;
  while (std::getline(dirs, d, ':')) {
    if (!d.empty() && ::access((fs::path(d) / name).c_str(), X_OK) == 0) return true;
  }
  return false;
}

std::string Head(const fs::path& p, size_t n) {
  std::ifstream in(p, std::ios::binary);
  std::string s(n, '\0');
  in.read(s.data(), static_cast<std::streamsize>(n));
  s.resize(static_cast<size_t>(in.gcount()));
  return s;
}

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

TEST_F(ReportTest, FigureIsAValidPngAndSvg) {
  if (!HasProgram("gnuplot")) GTEST_SKIP() << "gnuplot is not installed";
  FigureOptions opt;
  opt.output = (dir_ / "fig.png").string();
  opt.log_x = true;
  absl::Status st = RenderFigure(info_, curves_, opt);
  ASSERT_TRUE(st.ok()) << st;
  EXPECT_EQ(Head(opt.output, 8), std::string("\x89PNG\r\n\x1a\n", 8));
  EXPECT_GT(fs::file_size(opt.output), 10000u);  // not an empty canvas
  EXPECT_TRUE(fs::exists(dir_ / "fig.gp"));
  EXPECT_TRUE(fs::exists(dir_ / "fig.dat"));

  EXPECT_THAT(Slurp(dir_ / "fig.gp"), HasSubstr("set logscale x"));
  EXPECT_THAT(Slurp(dir_ / "fig.gp"), Not(HasSubstr("\nset logscale y")));

  opt.output = (dir_ / "fig.svg").string();
  opt.regret = v1::REGRET_AVG;
  opt.log_x = false;
  opt.log_y = true;
  st = RenderFigure(info_, curves_, opt);
  ASSERT_TRUE(st.ok()) << st;
  const std::string svg = Head(opt.output, 4096);
  EXPECT_THAT(svg, HasSubstr("<svg"));
  const std::string all = Slurp(opt.output);
  // R_avg is negative here (cost below k J*): that panel stays linear, ||x||_2 goes log.
  const std::string gp = Slurp(dir_ / "fig.gp");
  EXPECT_THAT(gp, HasSubstr("unset logscale y\nset ylabel 'regret R_avg"));
  EXPECT_THAT(gp, HasSubstr("(linear: values <= 0)"));
  EXPECT_THAT(gp, HasSubstr("set logscale y\nset ylabel '||x_k||_2'"));
  EXPECT_THAT(gp, Not(HasSubstr("set logscale x")));
  EXPECT_THAT(all, HasSubstr("lqr.b"));  // the key names each algorithm
  // Both fixture algorithms are `optimal`, told the true A: the key says so.
  EXPECT_THAT(gp, HasSubstr("title 'lqr.b [oracle] (3 of 9 failed)'"));
  EXPECT_THAT(gp, HasSubstr("title 'lqr_a [oracle]'"));
  EXPECT_THAT(all, HasSubstr("9 trials"));
  EXPECT_THAT(all, HasSubstr("Bob's"));  // the title survived gnuplot's quoting
}

TEST_F(ReportTest, FigureErrorsNameTheCause) {
  FigureOptions opt;
  opt.output = (dir_ / "fig.pdf").string();
  EXPECT_THAT(RenderFigure(info_, curves_, opt).message(), HasSubstr("must end in .png or .svg"));
  opt.output = (dir_ / "fig.png").string();
  opt.gnuplot = "alicebench-no-such-gnuplot";
  const absl::Status missing = RenderFigure(info_, curves_, opt);
  EXPECT_EQ(missing.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(missing.message(), HasSubstr("gnuplot"));
  if (HasProgram("false")) {
    opt.gnuplot = "false";  // runs and fails: exit 1
    const absl::Status failed = RenderFigure(info_, curves_, opt);
    EXPECT_EQ(failed.code(), absl::StatusCode::kInternal);
    EXPECT_THAT(failed.message(), HasSubstr("gnuplot failed (exit 1)"));
  }
  std::vector<v1::GetCurvesResponse> only_cost = curves_;
  for (v1::GetCurvesResponse& mc : only_cost) mc.set_metric(v1::INPUT_NORM2);
  opt.gnuplot = "gnuplot";
  EXPECT_EQ(RenderFigure(info_, only_cost, opt).code(), absl::StatusCode::kInvalidArgument);
}

TEST(ContractTest, SummaryNamesEveryFieldAndOracles) {
  v1::InformationContract c;
  EXPECT_EQ(ContractSummary(c), "nothing beyond the states");
  EXPECT_FALSE(OracleInformed(c));
  c.set_knows_b(true);
  c.set_knows_noise_scale(true);
  c.set_knows_cost(true);
  c.set_knows_k_init(true);
  EXPECT_EQ(ContractSummary(c), "B, sigma, cost, K_init");
  EXPECT_FALSE(OracleInformed(c));
  c.set_knows_true_error(true);
  EXPECT_EQ(ContractSummary(c), "B, sigma, cost, K_init; ORACLE: true estimation error");
  EXPECT_TRUE(OracleInformed(c));
}

TEST(TrialCsvTest, HeaderAndNumbersRoundTrip) {
  std::vector<StepRecord> steps(3);
  for (int t = 0; t < 3; ++t) {
    steps[t].t = t;
    steps[t].x = {0.1 * t, -1.0 / 3.0, 1e-300};
    steps[t].u = {std::sqrt(2.0) * t};
    steps[t].w = {1.0, 2.0 + t, -kInf};
    steps[t].cost = 12.5 + t;
    steps[t].comparator_cost = 12.0 + t;
  }
  std::ostringstream os;
  WriteTrialCsv(os, steps);
  std::istringstream in(os.str());
  std::string line;
  ASSERT_TRUE(std::getline(in, line));
  EXPECT_EQ(line, "t,x_1,x_2,x_3,u_1,w_1,w_2,w_3,cost,comparator_cost");
  for (int t = 0; t < 3; ++t) {
    ASSERT_TRUE(std::getline(in, line));
    const std::vector<std::string> f = SplitCsvLine(line);
    ASSERT_EQ(f.size(), 10u);
    EXPECT_EQ(std::stoll(f[0]), t);
    for (int i = 0; i < 3; ++i) EXPECT_EQ(ParseNum(f[1 + i]), steps[t].x[i]);
    EXPECT_EQ(ParseNum(f[4]), steps[t].u[0]);
    for (int i = 0; i < 3; ++i) EXPECT_EQ(ParseNum(f[5 + i]), steps[t].w[i]);
    EXPECT_EQ(ParseNum(f[8]), steps[t].cost);
    EXPECT_EQ(ParseNum(f[9]), steps[t].comparator_cost);
  }
  EXPECT_FALSE(std::getline(in, line));
}

TEST(DesignLogCsvTest, QuotesCellsThatNeedIt) {
  Controller::DesignLog log;
  log.columns = {"step", "status", "error"};
  log.rows = {{"-1", "OPTIMAL", ""},
              {"10", "CALL_FAILED", "estimate: singular, \"V\" not PD"},
              {"30", "INFEASIBLE", "line one\nline two"}};
  std::ostringstream os;
  WriteDesignLogCsv(os, log);
  EXPECT_EQ(os.str(),
            "step,status,error\n"
            "-1,OPTIMAL,\n"
            "10,CALL_FAILED,\"estimate: singular, \"\"V\"\" not PD\"\n"
            "30,INFEASIBLE,\"line one\nline two\"\n");
  std::ostringstream none;
  WriteDesignLogCsv(none, Controller::DesignLog{});
  EXPECT_EQ(none.str(), "\n");
}

}  // namespace
}  // namespace alicebench
