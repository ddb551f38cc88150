#include "client/report.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "nlohmann/json.hpp"

extern char** environ;

namespace alicebench {
namespace {

// Table candidates: the 1-2-5 series from 10 on, then T. Six rows fit a terminal next to
// three metrics and still show early, middle and final behaviour.
constexpr int kSummaryRows = 6;
constexpr int64_t kFirstSummaryStep = 10;
// An error message quotes at most this much of gnuplot's stderr.
constexpr size_t kMaxStderrInMessage = 2000;

// Colour-blind-safe qualitative palette (Okabe and Ito 2008), then a few more distinct hues.
constexpr const char* kPalette[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00",
                                    "#56B4E9", "#000000", "#F0E442", "#8C564B", "#7F7F7F"};

// The shortest of %.15g..%.17g that reads back to the same double (0.95, not
// 0.94999999999999996); inf and nan spelled the way strtod and Python read them.
std::string Full(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[32];
  for (int digits = 15; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof buf, "%.*g", digits, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
  return buf;
}

// About four significant digits for a table; exponent form only for very large or small.
std::string Short(double v) {
  if (std::isnan(v)) return "-";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[32];
  const double a = std::fabs(v);
  if (a == 0.0) return "0";
  if (a >= 1e6 || a < 1e-3) {
    std::snprintf(buf, sizeof buf, "%.3e", v);
  } else {
    const int decimals = std::max(0, 3 - static_cast<int>(std::floor(std::log10(a))));
    std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  }
  return buf;
}

// "median" for 0.5, else "q" and the percentage: q25, q75, q2.5, q90.
std::string QuantileColumn(double p) {
  if (p == 0.5) return "median";
  char buf[32];
  std::snprintf(buf, sizeof buf, "q%g", p * 100.0);
  return buf;
}

std::string CsvField(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) {
    if (c == '"') out += '"';
    out += c;
  }
  return out + "\"";
}

// A gnuplot single-quoted string: a quote inside is doubled.
std::string GpQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') out += '\'';
    if (c == '\n') {
      out += ' ';
      continue;
    }
    out += c;
  }
  return out + "'";
}

int QuantileIndex(const CurveRequest& req, double p) {
  for (size_t q = 0; q < req.quantiles.size(); ++q)
    if (req.quantiles[q] == p) return static_cast<int>(q);
  return -1;
}

const char* MetricTitle(Metric m) {
  switch (m) {
    case Metric::kRegretPath: return "R_path";
    case Metric::kRegretAvg: return "R_avg";
    case Metric::kCumCost: return "cum cost";
    case Metric::kStateNorm2: return "||x||_2";
    case Metric::kStateNormInf: return "||x||_inf";
    case Metric::kInputNorm2: return "||u||_2";
  }
  return "?";
}

std::string MetricAxisLabel(Metric m, Convention c) {
  switch (m) {
    case Metric::kRegretPath:
      return absl::StrCat("pathwise regret R_path(k)  (", ConventionName(c), " cost)");
    case Metric::kRegretAvg:
      return absl::StrCat("regret R_avg(k) = sum c_t - k J*  (", ConventionName(c), " cost)");
    case Metric::kCumCost:
      return absl::StrCat("cumulative cost  (", ConventionName(c), ")");
    case Metric::kStateNorm2: return "||x_k||_2";
    case Metric::kStateNormInf: return "||x_k||_inf";
    case Metric::kInputNorm2: return "||u_{k-1}||_2";
  }
  return "";
}

std::string JStarText(const Dynamics& d) {
  return d.time_varying() ? "undefined (A_t varies)" : Short(d.J_star());
}

// Plain-text table with right-aligned columns and a two-row header.
class TextTable {
 public:
  void AddRow(std::vector<std::string> row) { rows_.push_back(std::move(row)); }
  void Print(std::ostream& os, const std::string& indent) const {
    std::vector<size_t> width;
    for (const auto& r : rows_) {
      if (width.size() < r.size()) width.resize(r.size(), 0);
      for (size_t j = 0; j < r.size(); ++j) width[j] = std::max(width[j], r[j].size());
    }
    for (const auto& r : rows_) {
      std::string line = indent;
      for (size_t j = 0; j < r.size(); ++j) {
        if (j > 0) line += j % 3 == 1 ? "   " : "  ";  // a wider gap before each metric group
        line += std::string(width[j] - r[j].size(), ' ') + r[j];
      }
      while (!line.empty() && line.back() == ' ') line.pop_back();
      os << line << '\n';
    }
  }

 private:
  std::vector<std::vector<std::string>> rows_;
};

const AlgorithmCurve* FindCurve(const MetricCurves& mc, const std::string& label) {
  for (const AlgorithmCurve& c : mc.curves)
    if (c.label == label) return &c;
  return nullptr;
}

struct Counts {
  int64_t trials = 0;
  OutcomeCounts outcomes;
};

Counts CountsOf(const std::vector<MetricCurves>& curves, const std::string& label) {
  for (const MetricCurves& mc : curves) {
    if (const AlgorithmCurve* c = FindCurve(mc, label)) return {c->trials, c->outcomes};
  }
  return {};
}

std::string OutcomeText(const OutcomeCounts& o) {
  return absl::StrCat(o.ok, " OK, ", o.diverged, " DIVERGED, ", o.algorithm_failed,
                      " ALGORITHM_FAILED");
}

// The key entry: the label, "[oracle]" when the algorithm was told the true A or the true
// estimation error (so it cannot pass for an honest one in a figure either), and how many
// trials failed when any did.
std::string KeyTitle(const AlgorithmCurve& c) {
  const int64_t failed = c.outcomes.diverged + c.outcomes.algorithm_failed;
  const std::string label = OracleInformed(c.contract) ? c.label + " [oracle]" : c.label;
  if (failed == 0) return label;
  return absl::StrCat(label, " (", failed, " of ", c.trials, " failed)");
}

absl::Status ReadAll(const std::string& path, std::string* out) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot read"));
  out->assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  return absl::OkStatus();
}

// Runs `program script` with stderr into `err_path`; returns the exit status or an error.
absl::StatusOr<int> Spawn(const std::string& program, const std::string& script,
                          const std::string& err_path) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDERR_FILENO, err_path.c_str(),
                                   O_WRONLY | O_CREAT | O_TRUNC, 0644);
  std::vector<char*> argv = {const_cast<char*>(program.c_str()),
                             const_cast<char*>(script.c_str()), nullptr};
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, program.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    if (rc == ENOENT) {
      return absl::FailedPreconditionError(absl::StrCat(
          "gnuplot: '", program, "' not found on PATH (install gnuplot-nox to draw figures)"));
    }
    return absl::InternalError(absl::StrCat("gnuplot: cannot start '", program,
                                            "': ", std::strerror(rc)));
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return absl::InternalError("gnuplot: waitpid failed");
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  return absl::InternalError(absl::StrCat("gnuplot: killed by signal ", WTERMSIG(status)));
}

}  // namespace

std::vector<Metric> ReportMetrics(const Experiment& e) {
  std::vector<Metric> out = {Metric::kRegretPath};
  bool any_varying = false;
  for (int a = 0; a < static_cast<int>(e.algorithms().size()); ++a)
    any_varying = any_varying || e.dynamics_of(a).time_varying();
  if (!any_varying) out.push_back(Metric::kRegretAvg);
  out.push_back(Metric::kStateNorm2);
  return out;
}

absl::StatusOr<std::vector<MetricCurves>> ComputeReportCurves(
    const Experiment& e, const std::vector<TrialResult>& results,
    const std::vector<Metric>& metrics, const std::vector<int64_t>& at, double ci_level) {
  std::vector<MetricCurves> out;
  for (Metric m : metrics) {
    MetricCurves mc;
    mc.request.metric = m;
    mc.request.quantiles = {0.25, 0.5, 0.75};
    mc.request.at = at;
    mc.request.ci_level = ci_level;
    absl::StatusOr<std::vector<AlgorithmCurve>> c = ComputeCurves(e, results, mc.request);
    if (!c.ok()) return c.status();
    mc.curves = *std::move(c);
    out.push_back(std::move(mc));
  }
  return out;
}

std::vector<int64_t> SummarySteps(const Experiment& e) {
  const std::vector<int64_t>& grid = e.checkpoints();
  const int64_t T = grid.back();
  std::vector<int64_t> steps;
  // 10, 50, 100, 200, 500, 1000, 2000, 5000, ...: round numbers a reader compares across runs.
  for (int64_t decade = kFirstSummaryStep; decade < T; decade *= 10) {
    for (int64_t mult : {1, 2, 5}) {
      if (decade == kFirstSummaryStep && mult == 2) continue;
      const int64_t target = decade * mult;
      if (target >= T) break;
      // The nearest checkpoint (the grid is log-spaced past its dense part).
      auto it = std::lower_bound(grid.begin(), grid.end(), target);
      int64_t k = *it;
      if (it != grid.begin() && target - *(it - 1) < k - target) k = *(it - 1);
      if (k < T && (steps.empty() || k > steps.back())) steps.push_back(k);
    }
  }
  if (static_cast<int>(steps.size()) > kSummaryRows - 1) {
    // Keep the first and the last candidate, evenly spaced in between.
    std::vector<int64_t> thin;
    const int keep = kSummaryRows - 1;
    for (int j = 0; j < keep; ++j) {
      const size_t idx = static_cast<size_t>(std::llround(
          static_cast<double>(j) * static_cast<double>(steps.size() - 1) / (keep - 1)));
      if (thin.empty() || steps[idx] > thin.back()) thin.push_back(steps[idx]);
    }
    steps = std::move(thin);
  }
  steps.push_back(T);
  return steps;
}

const char* ConventionName(Convention c) { return c == Convention::kAlice ? "ALICE" : "DEAN"; }

const char* ConventionFormula(Convention c) {
  // SPEC section 2; ALICE is Eq. (3) [ft].
  return c == Convention::kAlice
             ? "f_t = 1/2 x_t'Q x_t + 1/2 u_{t-1}'R u_{t-1}, summed over t = 1..T"
             : "c_t = x_t'Q x_t + u_t'R u_t, summed over t = 0..T-1";
}

bool OracleInformed(const v1::InformationContract& c) {
  return c.knows_a() || c.knows_true_error();
}

std::string ContractSummary(const v1::InformationContract& c) {
  std::vector<std::string> knows, oracle;
  if (c.knows_b()) knows.push_back("B");
  if (c.knows_noise_scale()) knows.push_back("sigma");
  if (c.knows_cost()) knows.push_back("cost");
  if (c.knows_k_init()) knows.push_back("K_init");
  if (c.knows_a()) oracle.push_back("true A");
  if (c.knows_true_error()) oracle.push_back("true estimation error");
  std::string out = knows.empty() ? "nothing beyond the states" : absl::StrJoin(knows, ", ");
  if (!oracle.empty()) absl::StrAppend(&out, "; ORACLE: ", absl::StrJoin(oracle, ", "));
  return out;
}

void PrintSummaryTable(std::ostream& os, const Experiment& e,
                       const std::vector<MetricCurves>& curves) {
  const std::string& name = e.spec().name();
  os << (name.empty() ? "(unnamed experiment)" : name) << ": " << e.trials()
     << " trials, T = " << e.horizon() << ", n = " << e.n() << ", m = " << e.m()
     << ", seed " << e.seed() << '\n';
  os << "cost convention: " << ConventionName(e.convention()) << "  ("
     << ConventionFormula(e.convention()) << ")\n";
  os << "regret: R_path = cum cost - cum cost of K* on the same x_0 and w";
  if (std::any_of(curves.begin(), curves.end(),
                  [](const MetricCurves& mc) { return mc.request.metric == Metric::kRegretAvg; }))
    os << ";  R_avg = cum cost - k J*";
  os << '\n';
  os << "cells: median [q25, q75] across trials; a failed trial counts +inf from its failure "
        "step on\n";

  const std::vector<int64_t> steps = SummarySteps(e);
  for (int a = 0; a < static_cast<int>(e.algorithms().size()); ++a) {
    const AlgorithmSlot& slot = e.algorithms()[a];
    const Counts counts = CountsOf(curves, slot.label);
    os << '\n' << slot.label << "  (" << counts.trials << " of " << e.trials() << " trials: "
       << OutcomeText(counts.outcomes) << ")\n";
    os << "  knows: " << ContractSummary(slot.contract)
       << (OracleInformed(slot.contract) ? "  [oracle-informed baseline]" : "") << '\n';
    os << "  J* = " << JStarText(e.dynamics_of(a))
       << (slot.dynamics != 0 ? "  (its own A_t schedule)" : "") << '\n';

    TextTable table;
    std::vector<std::string> group = {""}, head = {"step"};
    for (const MetricCurves& mc : curves) {
      group.insert(group.end(), {MetricTitle(mc.request.metric), "", ""});
      head.insert(head.end(), {"median", "[q25", "q75]"});
    }
    // The group title sits over its median column.
    table.AddRow(group);
    table.AddRow(head);
    for (int64_t k : steps) {
      std::vector<std::string> row = {std::to_string(k)};
      bool any = false;
      for (const MetricCurves& mc : curves) {
        const AlgorithmCurve* c = FindCurve(mc, slot.label);
        const auto it = c != nullptr ? std::find(c->steps.begin(), c->steps.end(), k)
                                     : std::vector<int64_t>::const_iterator();
        if (c == nullptr || it == c->steps.end()) {
          row.insert(row.end(), {"-", "-", "-"});
          continue;
        }
        any = true;
        const size_t s = static_cast<size_t>(it - c->steps.begin());
        auto cell = [&](double p) {
          const int q = QuantileIndex(mc.request, p);
          return q < 0 ? std::string("-") : Short(c->quantiles[q][s]);
        };
        row.insert(row.end(), {cell(0.5), "[" + cell(0.25) + ",", cell(0.75) + "]"});
      }
      if (any) table.AddRow(std::move(row));
    }
    table.Print(os, "  ");
  }
}

absl::Status WriteCurvesCsv(std::ostream& os, const Experiment& e,
                            const std::vector<MetricCurves>& curves) {
  // One column per distinct quantile over all metrics, ascending.
  std::vector<double> ps;
  for (const MetricCurves& mc : curves) ps.insert(ps.end(), mc.request.quantiles.begin(),
                                                  mc.request.quantiles.end());
  std::sort(ps.begin(), ps.end());
  ps.erase(std::unique(ps.begin(), ps.end()), ps.end());
  os << "algorithm,metric,step,trials";
  for (double p : ps) os << ',' << QuantileColumn(p);
  // Every row says its cost convention and whether the algorithm was told the true A or the
  // true estimation error, so an oracle-informed baseline cannot pass for an honest one even
  // in a file cut down to a few rows (the JSON and the table give the whole contract).
  os << ",median_lo,median_hi,ci_level,convention,oracle_informed\n";
  const char* convention = ConventionName(e.convention());
  for (const MetricCurves& mc : curves) {
    std::vector<int> index;
    for (double p : ps) index.push_back(QuantileIndex(mc.request, p));
    for (const AlgorithmCurve& c : mc.curves) {
      for (size_t s = 0; s < c.steps.size(); ++s) {
        os << CsvField(c.label) << ',' << MetricName(mc.request.metric) << ',' << c.steps[s]
           << ',' << c.trials;
        for (int q : index) os << ',' << (q < 0 ? "" : Full(c.quantiles[q][s]));
        os << ',' << Full(c.median_lo[s]) << ',' << Full(c.median_hi[s]) << ','
           << Full(mc.request.ci_level) << ',' << convention << ','
           << (OracleInformed(c.contract) ? 1 : 0) << '\n';
      }
    }
  }
  if (!os) return absl::DataLossError("curves CSV: write failed");
  return absl::OkStatus();
}

absl::Status WriteCurvesJson(std::ostream& os, const Experiment& e,
                             const std::vector<MetricCurves>& curves) {
  // ordered_json keeps the fields in the order written: experiment first, curves last.
  using json = nlohmann::ordered_json;
  auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  auto nums = [&](const std::vector<double>& v) {
    json a = json::array();
    for (double x : v) a.push_back(num(x));
    return a;
  };
  json doc;
  doc["experiment"] = e.spec().name();
  doc["description"] = e.spec().description();
  doc["horizon"] = e.horizon();
  doc["trials"] = e.trials();
  doc["seed"] = e.seed();
  doc["n"] = e.n();
  doc["m"] = e.m();
  doc["convention"] = ConventionName(e.convention());
  doc["convention_formula"] = ConventionFormula(e.convention());
  doc["regret_definitions"] = {
      {"regret_path", "cum cost - cum cost of K* (or the tracking oracle) on the same x_0, w"},
      {"regret_avg", "cum cost - k J*"}};
  doc["non_finite"] =
      "null is +inf: failed trials rank +inf from their failure step on, so a quantile past "
      "the share of failed trials is +inf; J_star is null when A_t varies";
  json algs = json::array();
  for (int a = 0; a < static_cast<int>(e.algorithms().size()); ++a) {
    const AlgorithmSlot& slot = e.algorithms()[a];
    const v1::InformationContract& k = slot.contract;
    const Counts counts = CountsOf(curves, slot.label);
    const Dynamics& d = e.dynamics_of(a);
    algs.push_back({
        {"label", slot.label},
        {"contract",
         {{"knows_B", k.knows_b()},
          {"knows_noise_scale", k.knows_noise_scale()},
          {"knows_cost", k.knows_cost()},
          {"knows_K_init", k.knows_k_init()},
          {"knows_A", k.knows_a()},
          {"knows_true_error", k.knows_true_error()}}},
        {"contract_summary", ContractSummary(k)},
        {"oracle_informed", OracleInformed(k)},
        {"time_varying", d.time_varying()},
        {"J_star", d.time_varying() ? json(nullptr) : num(d.J_star())},
        {"trials", counts.trials},
        {"outcomes",
         {{"OK", counts.outcomes.ok},
          {"DIVERGED", counts.outcomes.diverged},
          {"ALGORITHM_FAILED", counts.outcomes.algorithm_failed}}},
    });
  }
  doc["algorithms"] = std::move(algs);
  json metrics = json::array();
  for (const MetricCurves& mc : curves) {
    json m;
    m["metric"] = MetricName(mc.request.metric);
    m["quantiles"] = mc.request.quantiles;
    m["ci_level"] = mc.request.ci_level;
    m["ci_method"] = "binomial order statistics (distribution-free)";
    json cs = json::array();
    for (const AlgorithmCurve& c : mc.curves) {
      json q = json::object();
      for (size_t i = 0; i < mc.request.quantiles.size(); ++i)
        q[QuantileColumn(mc.request.quantiles[i])] = nums(c.quantiles[i]);
      cs.push_back({{"algorithm", c.label},
                    {"trials", c.trials},
                    {"steps", c.steps},
                    {"quantiles", std::move(q)},
                    {"median_lo", nums(c.median_lo)},
                    {"median_hi", nums(c.median_hi)}});
    }
    m["curves"] = std::move(cs);
    metrics.push_back(std::move(m));
  }
  doc["metrics"] = std::move(metrics);
  os << doc.dump(1) << '\n';
  if (!os) return absl::DataLossError("curves JSON: write failed");
  return absl::OkStatus();
}

absl::Status RenderFigure(const Experiment& e, const std::vector<MetricCurves>& curves,
                          const FigureOptions& options) {
  namespace fs = std::filesystem;
  const fs::path out(options.output);
  std::string ext = out.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) {
    return static_cast<char>(std::tolower(c));
  });
  if (ext != ".png" && ext != ".svg") {
    return absl::InvalidArgumentError(absl::StrCat(
        "output: '", options.output, "' must end in .png or .svg"));
  }
  if (options.width < 100 || options.height < 100 || options.width > 20000 ||
      options.height > 20000) {
    return absl::InvalidArgumentError("figure size: width and height must be in [100, 20000]");
  }

  // The panels: the regret metric, then ||x||_2, each when present with a median.
  std::vector<const MetricCurves*> panels;
  std::vector<Metric> wanted = {options.regret};
  if (options.regret != Metric::kStateNorm2) wanted.push_back(Metric::kStateNorm2);  // not twice
  for (Metric want : wanted) {
    for (const MetricCurves& mc : curves) {
      if (mc.request.metric == want && QuantileIndex(mc.request, 0.5) >= 0) {
        panels.push_back(&mc);
        break;
      }
    }
  }
  if (panels.empty()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "curves: none for ", MetricName(options.regret), " or state_norm2 with a median"));
  }

  fs::path stem = out;
  stem.replace_extension();
  const std::string script_path = stem.string() + ".gp";
  const std::string data_path = stem.string() + ".dat";

  // Data: one gnuplot index per (panel, algorithm): step, median, band low, band high.
  // Non-finite values are written as NaN, which gnuplot skips.
  std::ofstream data(data_path);
  if (!data) return absl::InvalidArgumentError(absl::StrCat(data_path, ": cannot write"));
  bool any_nonfinite = false;
  auto gp_num = [&](double v) {
    if (std::isfinite(v)) return Full(v);
    any_nonfinite = true;
    return std::string("NaN");
  };
  int64_t min_trials = std::numeric_limits<int64_t>::max(), max_trials = 0;
  // A log y axis needs positive data: gnuplot refuses a panel with no positive value.
  std::vector<bool> positive(panels.size(), true);
  for (size_t p = 0; p < panels.size(); ++p) {
    const MetricCurves& mc = *panels[p];
    const auto [lo_it, hi_it] =
        std::minmax_element(mc.request.quantiles.begin(), mc.request.quantiles.end());
    const int qm = QuantileIndex(mc.request, 0.5);
    const int ql = static_cast<int>(lo_it - mc.request.quantiles.begin());
    const int qh = static_cast<int>(hi_it - mc.request.quantiles.begin());
    for (const AlgorithmCurve& c : mc.curves) {
      min_trials = std::min(min_trials, c.trials);
      max_trials = std::max(max_trials, c.trials);
      data << "# " << MetricName(mc.request.metric) << " " << c.label
           << ": step median q" << mc.request.quantiles[ql] << " q" << mc.request.quantiles[qh]
           << "\n";
      for (size_t s = 0; s < c.steps.size(); ++s) {
        for (int q : {qm, ql, qh}) {
          const double v = c.quantiles[q][s];
          if (std::isfinite(v) && v <= 0.0) positive[p] = false;
        }
        data << c.steps[s] << ' ' << gp_num(c.quantiles[qm][s]) << ' '
             << gp_num(c.quantiles[ql][s]) << ' ' << gp_num(c.quantiles[qh][s]) << '\n';
      }
      data << "\n\n";
    }
  }
  data.close();
  if (!data) return absl::DataLossError(absl::StrCat(data_path, ": write failed"));

  const std::string& name = e.spec().name();
  const std::string trials =
      min_trials == max_trials ? absl::StrCat(max_trials, " trials")
                               : absl::StrCat(min_trials, "-", max_trials, " trials");
  std::ostringstream gp;
  gp << "# Written by alicebench (client/report.cc); rerun with: gnuplot " << script_path
     << "\n";
  gp << "set encoding utf8\n";
  if (ext == ".svg") {
    gp << "set terminal svg size " << options.width << "," << options.height
       << " dynamic noenhanced font 'sans,12' background '#ffffff'\n";
  } else {
    // pngcairo (antialiased, transparency) when this gnuplot has it, the libgd png otherwise.
    gp << "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) {\n"
       << "  set terminal pngcairo size " << options.width << "," << options.height
       << " noenhanced font 'sans,11' background '#ffffff'\n"
       << "} else {\n"
       << "  set terminal png size " << options.width << "," << options.height
       << " noenhanced background '#ffffff'\n"
       << "}\n";
  }
  gp << "set output " << GpQuote(options.output) << "\n";
  gp << "set datafile missing 'NaN'\n";
  gp << "set key top left opaque box\n";
  gp << "set grid lc rgb '#dddddd'\n";
  gp << "set border lc rgb '#444444'\n";
  gp << "set xlabel 'step k'\n";
  if (options.log_x) gp << "set logscale x\n";
  // The axis spans the checkpoints exactly (gnuplot would round a log axis up to a decade).
  int64_t first_step = std::numeric_limits<int64_t>::max(), last_step = 0;
  for (const MetricCurves* mc : panels) {
    for (const AlgorithmCurve& c : mc->curves) {
      if (c.steps.empty()) continue;
      first_step = std::min(first_step, c.steps.front());
      last_step = std::max(last_step, c.steps.back());
    }
  }
  if (last_step > first_step) gp << "set xrange [" << first_step << ":" << last_step << "]\n";
  const auto& band = panels[0]->request.quantiles;
  const double band_lo = *std::min_element(band.begin(), band.end());
  const double band_hi = *std::max_element(band.begin(), band.end());
  char band_text[64];
  std::snprintf(band_text, sizeof band_text, "median, band %g-%g%% across trials",
                100 * band_lo, 100 * band_hi);
  const std::string title = absl::StrCat(name.empty() ? "alicebench" : name, ": ", trials,
                                         ", T = ", e.horizon(), ", ",
                                         ConventionName(e.convention()), " cost; ", band_text);
  if (any_nonfinite) {
    gp << "set label 1 'Where a line or band stops, that quantile is +inf: failed trials rank "
          "worst from their failure step on.' at screen 0.01, screen 0.015 font ',9'\n";
    gp << "set bmargin 4\n";
  }
  if (panels.size() > 1) {
    gp << "set multiplot layout 1," << panels.size() << " title " << GpQuote(title) << "\n";
  } else {
    gp << "set title " << GpQuote(title) << "\n";
  }
  int index = 0;
  for (size_t p = 0; p < panels.size(); ++p) {
    const MetricCurves* mc = panels[p];
    const bool log_y = options.log_y && positive[p];
    if (options.log_y) gp << (log_y ? "set logscale y\n" : "unset logscale y\n");
    gp << "set ylabel "
       << GpQuote(absl::StrCat(MetricAxisLabel(mc->request.metric, e.convention()),
                               options.log_y && !log_y ? "  (linear: values <= 0)" : ""))
       << "\n";
    gp << "plot ";
    std::vector<std::string> parts;
    for (size_t a = 0; a < mc->curves.size(); ++a, ++index) {
      const std::string colour = kPalette[a % std::size(kPalette)];
      parts.push_back(absl::StrCat(GpQuote(data_path), " index ", index,
                                   " using 1:3:4 with filledcurves fs transparent solid 0.2 "
                                   "noborder lc rgb '", colour, "' notitle"));
      parts.push_back(absl::StrCat("'' index ", index, " using 1:2 with lines lw 2 lc rgb '",
                                   colour, "' title ", GpQuote(KeyTitle(mc->curves[a]))));
    }
    gp << absl::StrJoin(parts, ", \\\n     ") << "\n";
  }
  if (panels.size() > 1) gp << "unset multiplot\n";
  {
    std::ofstream script(script_path);
    if (!script) return absl::InvalidArgumentError(absl::StrCat(script_path, ": cannot write"));
    script << gp.str();
    script.close();
    if (!script) return absl::DataLossError(absl::StrCat(script_path, ": write failed"));
  }

  std::error_code ec;
  fs::remove(out, ec);  // so a stale figure is never mistaken for a fresh one
  const std::string err_path = stem.string() + ".gnuplot.log";
  absl::StatusOr<int> rc = Spawn(options.gnuplot, script_path, err_path);
  std::string err;
  (void)ReadAll(err_path, &err).ok();
  fs::remove(err_path, ec);
  if (!rc.ok()) return rc.status();
  if (*rc == 127) {
    return absl::FailedPreconditionError(
        absl::StrCat("gnuplot: '", options.gnuplot, "' could not be run (exit 127)"));
  }
  if (err.size() > kMaxStderrInMessage) err = err.substr(err.size() - kMaxStderrInMessage);
  if (*rc != 0) {
    return absl::InternalError(absl::StrCat("gnuplot failed (exit ", *rc, ") on ", script_path,
                                            ": ", err));
  }
  if (!fs::exists(out, ec) || fs::file_size(out, ec) == 0) {
    return absl::InternalError(absl::StrCat("gnuplot wrote no figure to ", options.output,
                                            err.empty() ? "" : ": ", err));
  }
  return absl::OkStatus();
}

void WriteTrialCsv(std::ostream& os, const std::vector<StepRecord>& steps) {
  const size_t n = steps.empty() ? 0 : steps.front().x.size();
  const size_t m = steps.empty() ? 0 : steps.front().u.size();
  const size_t nw = steps.empty() ? 0 : steps.front().w.size();
  os << 't';
  for (size_t i = 1; i <= n; ++i) os << ",x_" << i;
  for (size_t i = 1; i <= m; ++i) os << ",u_" << i;
  for (size_t i = 1; i <= nw; ++i) os << ",w_" << i;
  os << ",cost,comparator_cost\n";
  for (const StepRecord& r : steps) {
    os << r.t;
    // A record shorter than the first is padded with empty cells so columns stay aligned.
    for (size_t i = 0; i < n; ++i) os << ',' << (i < r.x.size() ? Full(r.x[i]) : "");
    for (size_t i = 0; i < m; ++i) os << ',' << (i < r.u.size() ? Full(r.u[i]) : "");
    for (size_t i = 0; i < nw; ++i) os << ',' << (i < r.w.size() ? Full(r.w[i]) : "");
    os << ',' << Full(r.cost) << ',' << Full(r.comparator_cost) << '\n';
  }
}

void WriteDesignLogCsv(std::ostream& os, const Controller::DesignLog& log) {
  for (size_t i = 0; i < log.columns.size(); ++i) os << (i ? "," : "") << CsvField(log.columns[i]);
  os << '\n';
  for (const std::vector<std::string>& row : log.rows) {
    for (size_t i = 0; i < row.size(); ++i) os << (i ? "," : "") << CsvField(row[i]);
    os << '\n';
  }
}

}  // namespace alicebench
