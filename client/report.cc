#include "client/report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "nlohmann/json.hpp"

namespace alicebench {
namespace {

// Table candidates: the 1-2-5 series from 10 on, then T. Six rows fit a terminal next to
// three metrics and still show early, middle and final behaviour.
constexpr int kSummaryRows = 6;
constexpr int64_t kFirstSummaryStep = 10;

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

const char* MetricTitle(v1::Metric m) {
  switch (m) {
    case v1::REGRET_AVG:
      return "R_avg";
    case v1::CUM_COST:
      return "cum cost";
    case v1::STATE_NORM2:
      return "||x||_2";
    case v1::STATE_NORM_INF:
      return "||x||_inf";
    case v1::INPUT_NORM2:
      return "||u||_2";
    default:
      return "R_path";
  }
}

std::string JStarText(const v1::AlgorithmReportInfo& a) {
  return a.time_varying() ? "undefined (A_t varies)" : Short(a.j_star());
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

const v1::AlgorithmCurve* FindCurve(const v1::GetCurvesResponse& r, const std::string& label) {
  for (const v1::AlgorithmCurve& c : r.curves())
    if (c.label() == label) return &c;
  return nullptr;
}

struct Counts {
  int64_t trials = 0;
  v1::OutcomeCounts outcomes;
};

Counts CountsOf(const std::vector<v1::GetCurvesResponse>& curves, const std::string& label) {
  for (const v1::GetCurvesResponse& r : curves) {
    if (const v1::AlgorithmCurve* c = FindCurve(r, label)) return {c->trials(), c->outcomes()};
  }
  return {};
}

std::string OutcomeText(const v1::OutcomeCounts& o) {
  return absl::StrCat(o.ok(), " OK, ", o.diverged(), " DIVERGED, ", o.algorithm_failed(),
                      " ALGORITHM_FAILED");
}

}  // namespace

const char* MetricName(v1::Metric m) {
  switch (m) {
    case v1::REGRET_AVG:
      return "regret_avg";
    case v1::CUM_COST:
      return "cum_cost";
    case v1::STATE_NORM2:
      return "state_norm2";
    case v1::STATE_NORM_INF:
      return "state_norminf";
    case v1::INPUT_NORM2:
      return "input_norm2";
    default:
      return "regret_path";
  }
}

bool ParseMetric(const std::string& s, v1::Metric* m) {
  for (v1::Metric c : {v1::REGRET_PATH, v1::REGRET_AVG, v1::CUM_COST, v1::STATE_NORM2,
                       v1::STATE_NORM_INF, v1::INPUT_NORM2}) {
    if (s == MetricName(c)) {
      *m = c;
      return true;
    }
  }
  return false;
}

std::vector<v1::Metric> ReportMetrics(const v1::ReportInfo& info) {
  std::vector<v1::Metric> out = {v1::REGRET_PATH};
  bool any_varying = false;
  for (const v1::AlgorithmReportInfo& a : info.algorithms())
    any_varying = any_varying || a.time_varying();
  if (!any_varying) out.push_back(v1::REGRET_AVG);
  out.push_back(v1::STATE_NORM2);
  return out;
}

std::vector<int64_t> SummarySteps(const v1::ReportInfo& info) {
  const std::vector<int64_t> grid(info.checkpoints().begin(), info.checkpoints().end());
  if (grid.empty()) return {};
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

const char* ConventionName(v1::Cost::Convention c) {
  return c == v1::Cost::ALICE ? "ALICE" : "DEAN";
}

const char* ConventionFormula(v1::Cost::Convention c) {
  // SPEC section 2; ALICE is Eq. (3) [ft].
  return c == v1::Cost::ALICE ? "f_t = 1/2 x_t'Q x_t + 1/2 u_{t-1}'R u_{t-1}, summed over t = 1..T"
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

std::vector<double> CurveQuantiles(const v1::GetCurvesResponse& r) {
  std::vector<double> out;
  if (r.curves_size() == 0) return out;
  for (const v1::QuantileSeries& q : r.curves(0).quantiles()) out.push_back(q.q());
  return out;
}

int QuantileIndex(const v1::GetCurvesResponse& r, double p) {
  const std::vector<double> qs = CurveQuantiles(r);
  for (size_t q = 0; q < qs.size(); ++q)
    if (qs[q] == p) return static_cast<int>(q);
  return -1;
}

std::string FullNumber(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char buf[32];
  for (int digits = 15; digits <= 17; ++digits) {
    std::snprintf(buf, sizeof buf, "%.*g", digits, v);
    if (std::strtod(buf, nullptr) == v) break;
  }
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

void PrintSummaryTable(std::ostream& os, const v1::ReportInfo& info,
                       const std::vector<v1::GetCurvesResponse>& curves) {
  const std::string& name = info.name();
  os << (name.empty() ? "(unnamed experiment)" : name) << ": " << info.trials()
     << " trials, T = " << info.horizon() << ", n = " << info.n() << ", m = " << info.m()
     << ", seed " << info.seed() << '\n';
  os << "cost convention: " << ConventionName(info.convention()) << "  ("
     << ConventionFormula(info.convention()) << ")\n";
  os << "regret: R_path = cum cost - cum cost of K* on the same x_0 and w";
  if (std::any_of(curves.begin(), curves.end(),
                  [](const v1::GetCurvesResponse& r) { return r.metric() == v1::REGRET_AVG; }))
    os << ";  R_avg = cum cost - k J*";
  os << '\n';
  os << "cells: median [q25, q75] across trials; a failed trial counts +inf from its failure "
        "step on\n";

  const std::vector<int64_t> steps = SummarySteps(info);
  for (const v1::AlgorithmReportInfo& alg : info.algorithms()) {
    const Counts counts = CountsOf(curves, alg.label());
    os << '\n'
       << alg.label() << "  (" << counts.trials << " of " << info.trials()
       << " trials: " << OutcomeText(counts.outcomes) << ")\n";
    os << "  knows: " << ContractSummary(alg.contract())
       << (OracleInformed(alg.contract()) ? "  [oracle-informed baseline]" : "") << '\n';
    os << "  J* = " << JStarText(alg) << (alg.own_schedule() ? "  (its own A_t schedule)" : "")
       << '\n';

    TextTable table;
    std::vector<std::string> group = {""}, head = {"step"};
    for (const v1::GetCurvesResponse& r : curves) {
      group.insert(group.end(), {MetricTitle(r.metric()), "", ""});
      head.insert(head.end(), {"median", "[q25", "q75]"});
    }
    // The group title sits over its median column.
    table.AddRow(group);
    table.AddRow(head);
    for (int64_t k : steps) {
      std::vector<std::string> row = {std::to_string(k)};
      bool any = false;
      for (const v1::GetCurvesResponse& r : curves) {
        const v1::AlgorithmCurve* c = FindCurve(r, alg.label());
        const auto it = c != nullptr ? std::find(c->steps().begin(), c->steps().end(), k)
                                     : google::protobuf::RepeatedField<int64_t>::const_iterator();
        if (c == nullptr || it == c->steps().end()) {
          row.insert(row.end(), {"-", "-", "-"});
          continue;
        }
        any = true;
        const int s = static_cast<int>(it - c->steps().begin());
        auto cell = [&](double p) {
          const int q = QuantileIndex(r, p);
          return q < 0 ? std::string("-") : Short(c->quantiles(q).values(s));
        };
        row.insert(row.end(), {cell(0.5), absl::StrCat("[", cell(0.25), ","), cell(0.75) + "]"});
      }
      if (any) table.AddRow(std::move(row));
    }
    table.Print(os, "  ");
  }
}

absl::Status WriteCurvesCsv(std::ostream& os, const v1::ReportInfo& info,
                            const std::vector<v1::GetCurvesResponse>& curves) {
  // One column per distinct quantile over all metrics, ascending.
  std::vector<double> ps;
  for (const v1::GetCurvesResponse& r : curves) {
    const std::vector<double> qs = CurveQuantiles(r);
    ps.insert(ps.end(), qs.begin(), qs.end());
  }
  std::sort(ps.begin(), ps.end());
  ps.erase(std::unique(ps.begin(), ps.end()), ps.end());
  os << "algorithm,metric,step,trials";
  for (double p : ps) os << ',' << QuantileColumn(p);
  // Every row says its cost convention and whether the algorithm was told the true A or the
  // true estimation error, so an oracle-informed baseline cannot pass for an honest one even
  // in a file cut down to a few rows (the JSON and the table give the whole contract).
  os << ",median_lo,median_hi,ci_level,convention,oracle_informed\n";
  const char* convention = ConventionName(info.convention());
  for (const v1::GetCurvesResponse& r : curves) {
    std::vector<int> index;
    for (double p : ps) index.push_back(QuantileIndex(r, p));
    for (const v1::AlgorithmCurve& c : r.curves()) {
      for (int s = 0; s < c.steps_size(); ++s) {
        os << CsvField(c.label()) << ',' << MetricName(r.metric()) << ',' << c.steps(s) << ','
           << c.trials();
        for (int q : index) os << ',' << (q < 0 ? "" : FullNumber(c.quantiles(q).values(s)));
        os << ',' << FullNumber(c.median_lo(s)) << ',' << FullNumber(c.median_hi(s)) << ','
           << FullNumber(r.ci_level()) << ',' << convention << ','
           << (OracleInformed(c.contract()) ? 1 : 0) << '\n';
      }
    }
  }
  if (!os) return absl::DataLossError("curves CSV: write failed");
  return absl::OkStatus();
}

absl::Status WriteCurvesJson(std::ostream& os, const v1::ReportInfo& info,
                             const std::vector<v1::GetCurvesResponse>& curves) {
  // ordered_json keeps the fields in the order written: experiment first, curves last.
  using json = nlohmann::ordered_json;
  auto num = [](double v) { return std::isfinite(v) ? json(v) : json(nullptr); };
  auto nums = [&](const google::protobuf::RepeatedField<double>& v) {
    json a = json::array();
    for (double x : v) a.push_back(num(x));
    return a;
  };
  json doc;
  doc["experiment"] = info.name();
  doc["description"] = info.description();
  doc["horizon"] = info.horizon();
  doc["trials"] = info.trials();
  doc["seed"] = info.seed();
  doc["n"] = info.n();
  doc["m"] = info.m();
  doc["convention"] = ConventionName(info.convention());
  doc["convention_formula"] = ConventionFormula(info.convention());
  doc["regret_definitions"] = {
      {"regret_path", "cum cost - cum cost of K* (or the tracking oracle) on the same x_0, w"},
      {"regret_avg", "cum cost - k J*"}};
  doc["non_finite"] =
      "null is +inf: failed trials rank +inf from their failure step on, so a quantile past "
      "the share of failed trials is +inf; J_star is null when A_t varies";
  json algs = json::array();
  for (const v1::AlgorithmReportInfo& alg : info.algorithms()) {
    const v1::InformationContract& k = alg.contract();
    const Counts counts = CountsOf(curves, alg.label());
    algs.push_back({
        {"label", alg.label()},
        {"contract",
         {{"knows_B", k.knows_b()},
          {"knows_noise_scale", k.knows_noise_scale()},
          {"knows_cost", k.knows_cost()},
          {"knows_K_init", k.knows_k_init()},
          {"knows_A", k.knows_a()},
          {"knows_true_error", k.knows_true_error()}}},
        {"contract_summary", ContractSummary(k)},
        {"oracle_informed", OracleInformed(k)},
        {"time_varying", alg.time_varying()},
        {"J_star", alg.time_varying() ? json(nullptr) : num(alg.j_star())},
        {"trials", counts.trials},
        {"outcomes",
         {{"OK", counts.outcomes.ok()},
          {"DIVERGED", counts.outcomes.diverged()},
          {"ALGORITHM_FAILED", counts.outcomes.algorithm_failed()}}},
    });
  }
  doc["algorithms"] = std::move(algs);
  json metrics = json::array();
  for (const v1::GetCurvesResponse& r : curves) {
    const std::vector<double> qs = CurveQuantiles(r);
    json m;
    m["metric"] = MetricName(r.metric());
    m["quantiles"] = qs;
    m["ci_level"] = r.ci_level();
    m["ci_method"] = "binomial order statistics (distribution-free)";
    json cs = json::array();
    for (const v1::AlgorithmCurve& c : r.curves()) {
      json q = json::object();
      for (size_t i = 0; i < qs.size(); ++i)
        q[QuantileColumn(qs[i])] = nums(c.quantiles(static_cast<int>(i)).values());
      cs.push_back({{"algorithm", c.label()},
                    {"trials", c.trials()},
                    {"steps", std::vector<int64_t>(c.steps().begin(), c.steps().end())},
                    {"quantiles", std::move(q)},
                    {"median_lo", nums(c.median_lo())},
                    {"median_hi", nums(c.median_hi())}});
    }
    m["curves"] = std::move(cs);
    metrics.push_back(std::move(m));
  }
  doc["metrics"] = std::move(metrics);
  os << doc.dump(1) << '\n';
  if (!os) return absl::DataLossError("curves JSON: write failed");
  return absl::OkStatus();
}

}  // namespace alicebench
