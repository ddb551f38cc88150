#include "client/service_commands.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/time/time.h"
#include "alicebench/v1/job_state.h"
#include "client/algorithm_select.h"
#include "client/command_common.h"
#include "client/exit_codes.h"
#include "client/figure.h"
#include "client/progress.h"
#include "client/report.h"
#include "google/protobuf/util/time_util.h"

namespace alicebench {
namespace {

// CreateJob is retried on UNAVAILABLE with the same request_id (AIP-155 makes that safe).
constexpr int kCreateAttempts = 3;
constexpr auto kCreateBackoff = std::chrono::milliseconds(500);

int RpcError(const std::string& cmd, const absl::Status& s) { return ReportRpcError(cmd, s); }

std::string Num(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  return absl::StrFormat("%.6g", v);
}
std::string Full(double v) {
  if (std::isnan(v)) return "nan";
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  return absl::StrFormat("%.17g", v);
}

std::string Time(const google::protobuf::Timestamp& t) {
  return google::protobuf::util::TimeUtil::ToString(t);
}

std::string Labels(const v1::Job& j) {
  std::vector<std::string> kv;
  for (const auto& [k, v] : j.labels()) kv.push_back(absl::StrCat(k, "=", v));
  std::sort(kv.begin(), kv.end());
  return absl::StrJoin(kv, ",");
}

bool ParseDoubles(const std::string& text, std::vector<double>* out) {
  out->clear();
  for (absl::string_view part : absl::StrSplit(text, ',', absl::SkipWhitespace())) {
    double v;
    if (!absl::SimpleAtod(part, &v)) return false;
    out->push_back(v);
  }
  return true;
}

bool ParseSteps(const std::string& text, std::vector<int64_t>* out) {
  out->clear();
  for (absl::string_view part : absl::StrSplit(text, ',', absl::SkipWhitespace())) {
    int64_t v;
    if (!absl::SimpleAtoi(part, &v)) return false;
    out->push_back(v);
  }
  return true;
}

const char* StateName(v1::Job::State s) { return v1::Job::State_Name(s).c_str(); }

// ---- submit --------------------------------------------------------------------------------

struct SubmitFlags {
  Common common;
  std::string spec;
  bool watch = false;
  bool quiet = false;
  bool validate_only = false;
  std::string request_id;
  std::vector<std::string> labels;
};

int Submit(const SubmitFlags& f, const SpecFileReader& read_spec) {
  absl::StatusOr<v1::ExperimentSpec> spec = read_spec(f.spec);
  if (!spec.ok()) return InputError("submit", absl::StrCat(f.spec, ": ", spec.status().message()));
  v1::CreateJobRequest req;
  *req.mutable_spec() = std::move(*spec);
  req.set_request_id(f.request_id.empty() ? NewRequestId() : f.request_id);
  req.set_validate_only(f.validate_only);
  for (const std::string& l : f.labels) {
    const size_t eq = l.find('=');
    if (eq == std::string::npos || eq == 0) {
      return InputError("submit", absl::StrCat("--label \"", l, "\": expected KEY=VALUE"));
    }
    (*req.mutable_labels())[l.substr(0, eq)] = l.substr(eq + 1);
  }
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("submit", std::string(client.status().message()));
  absl::StatusOr<v1::Job> job;
  for (int attempt = 1;; ++attempt) {
    job = (*client)->CreateJob(req);
    if (job.ok() || job.status().code() != absl::StatusCode::kUnavailable ||
        attempt == kCreateAttempts) {
      break;
    }
    std::this_thread::sleep_for(kCreateBackoff * attempt);
  }
  if (!job.ok()) return RpcError("submit", job.status());
  if (f.validate_only) {
    std::cerr << "valid: " << job->progress().trials_total() << " trials, spec hash "
              << job->spec_hash() << "\n";
    return kExitOk;
  }
  std::cout << job->name() << "\n";
  std::cout.flush();
  if (!f.watch) return kExitOk;
  absl::StatusOr<v1::JobProgress> last = WatchWithProgress(**client, job->name(), f.quiet);
  if (!last.ok()) return RpcError("submit", last.status());
  std::cerr << job->name() << ": " << StateName(last->state()) << "\n";
  return last->state() == v1::Job::SUCCEEDED ? kExitOk : kExitJobUnsuccessful;
}

// ---- jobs ----------------------------------------------------------------------------------

struct JobsFlags {
  Common common;
  std::string job;
  std::string state, label, has_label, page_token, output = "table";
  int page_size = 0;
  bool all = false;
  bool spec = false;
  bool quiet = false;
  double timeout = 60;
};

void PrintJobTable(const v1::Job& j) {
  std::cout << "name:          " << j.name() << "\n"
            << "display_name:  " << j.display_name() << "\n"
            << "state:         " << StateName(j.state())
            << (j.cancel_requested() && !IsTerminal(j.state()) ? " (cancel requested)" : "")
            << "\n"
            << "progress:      " << j.progress().trials_done() << "/"
            << j.progress().trials_total() << " trials";
  if (!IsTerminal(j.state()) && j.progress().trials_per_second() > 0) {
    std::cout << absl::StrFormat(", %.1f/s, ETA %.0f s", j.progress().trials_per_second(),
                                 j.progress().eta_seconds());
  }
  std::cout << "\n";
  for (const auto& a : j.progress().algorithms()) {
    std::cout << "  " << a.label() << ": " << a.trials_done() << "/" << a.trials_total() << "\n";
  }
  std::cout << "labels:        " << Labels(j) << "\n"
            << "spec_hash:     " << j.spec_hash() << "\n"
            << "code_version:  " << j.code_version() << "\n"
            << "request_id:    " << j.request_id() << "\n"
            << "created:       " << Time(j.create_time()) << "\n"
            << "updated:       " << Time(j.update_time()) << "\n";
  if (j.nondeterministic()) std::cout << "nondeterministic: true (a result's digest changed)\n";
  if (j.has_error()) std::cout << "error:         " << j.error().message() << "\n";
}

int JobsList(const JobsFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("jobs list", std::string(client.status().message()));
  v1::ListJobsRequest req;
  std::vector<std::string> terms;
  if (!f.state.empty()) terms.push_back(absl::StrCat("state = ", f.state));
  if (!f.label.empty()) {
    const size_t eq = f.label.find('=');
    if (eq == std::string::npos || eq == 0) {
      return InputError("jobs list", absl::StrCat("--label \"", f.label, "\": expected KEY=VALUE"));
    }
    std::string value = f.label.substr(eq + 1);
    std::string quoted;
    for (char c : value) {
      if (c == '"' || c == '\\') quoted.push_back('\\');
      quoted.push_back(c);
    }
    terms.push_back(absl::StrCat("labels.", f.label.substr(0, eq), " = \"", quoted, "\""));
  }
  if (!f.has_label.empty()) terms.push_back(absl::StrCat("labels.", f.has_label, ":*"));
  req.set_filter(absl::StrJoin(terms, " AND "));
  req.set_page_size(f.page_size);
  req.set_page_token(f.page_token);
  v1::ListJobsResponse all;
  for (;;) {
    absl::StatusOr<v1::ListJobsResponse> page = (*client)->ListJobs(req);
    if (!page.ok()) return RpcError("jobs list", page.status());
    for (const v1::Job& j : page->jobs()) *all.add_jobs() = j;
    all.set_next_page_token(page->next_page_token());
    if (!f.all || page->next_page_token().empty()) break;
    req.set_page_token(page->next_page_token());
  }
  if (f.output == "json") {
    std::cout << Json(all) << "\n";
  } else {
    std::cout << absl::StrFormat("%-26s %-10s %15s  %-24s %s\n", "NAME", "STATE", "TRIALS",
                                 "CREATED", "DISPLAY_NAME  LABELS");
    for (const v1::Job& j : all.jobs()) {
      std::cout << absl::StrFormat("%-26s %-10s %15s  %-24s %s  %s\n", j.name(),
                                   StateName(j.state()),
                                   absl::StrCat(j.progress().trials_done(), "/",
                                                j.progress().trials_total()),
                                   Time(j.create_time()), j.display_name(), Labels(j));
    }
  }
  if (!all.next_page_token().empty()) {
    std::cerr << "more jobs: --page-token " << all.next_page_token() << "\n";
  }
  return kExitOk;
}

int JobsGet(const JobsFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("jobs get", std::string(client.status().message()));
  absl::StatusOr<v1::Job> job = (*client)->GetJob(f.job, f.spec ? v1::FULL : v1::BASIC);
  if (!job.ok()) return RpcError("jobs get", job.status());
  if (f.output == "json") {
    std::cout << Json(*job) << "\n";
  } else {
    PrintJobTable(*job);
  }
  return kExitOk;
}

int JobsCancel(const JobsFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("jobs cancel", std::string(client.status().message()));
  absl::StatusOr<v1::Job> job = (*client)->CancelJob(f.job);
  if (!job.ok()) return RpcError("jobs cancel", job.status());
  std::cout << job->name() << " " << StateName(job->state())
            << (job->cancel_requested() && !IsTerminal(job->state()) ? " (cancel requested)" : "")
            << " " << job->progress().trials_done() << "/" << job->progress().trials_total()
            << "\n";
  return kExitOk;
}

int JobsDelete(const JobsFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("jobs delete", std::string(client.status().message()));
  const std::string name = absl::StartsWith(f.job, "jobs/") ? f.job : "jobs/" + f.job;
  if (absl::Status s = (*client)->DeleteJob(name); !s.ok()) return RpcError("jobs delete", s);
  std::cout << name << " deleted\n";
  return kExitOk;
}

int JobsResume(const JobsFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("jobs resume", std::string(client.status().message()));
  absl::StatusOr<v1::Job> job = (*client)->ResumeJob(f.job);
  if (!job.ok()) return RpcError("jobs resume", job.status());
  std::cout << job->name() << " " << StateName(job->state()) << " "
            << job->progress().trials_done() << "/" << job->progress().trials_total() << "\n";
  return kExitOk;
}

int JobsWait(const JobsFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("jobs wait", std::string(client.status().message()));
  absl::StatusOr<v1::Job> job = (*client)->WaitJob(f.job, absl::Seconds(f.timeout));
  if (!job.ok()) return RpcError("jobs wait", job.status());
  std::cout << job->name() << " " << StateName(job->state()) << " "
            << job->progress().trials_done() << "/" << job->progress().trials_total() << "\n";
  if (!IsTerminal(job->state())) return kExitOk;
  return job->state() == v1::Job::SUCCEEDED ? kExitOk : kExitJobUnsuccessful;
}

int JobsWatch(const JobsFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("jobs watch", std::string(client.status().message()));
  absl::StatusOr<v1::JobProgress> last = WatchWithProgress(**client, f.job, f.quiet);
  if (!last.ok()) return RpcError("jobs watch", last.status());
  std::cout << last->job() << " " << StateName(last->state()) << " " << last->trials_done()
            << "/" << last->trials_total() << "\n";
  return last->state() == v1::Job::SUCCEEDED ? kExitOk : kExitJobUnsuccessful;
}

// ---- curves --------------------------------------------------------------------------------

// --algorithms of curves and plot (client/algorithm_select.h).
constexpr char kAlgorithmsHelp[] =
    "Comma-separated labels or glob patterns (default: all): * matches any characters, ? one, "
    "every other character itself ([ and ] are literal, so alice[gamma=*] selects a sweep); "
    "commas inside [...] belong to the label; a pattern matching nothing is an error";

struct CurvesFlags {
  Common common;
  std::string job;
  std::string metric = "regret_path";
  std::string quantiles = "0.25,0.5,0.75";
  std::string at;
  std::string algorithms;
  std::string output = "table";
  double ci_level = 0.95;
};

// `data_loss`: per label, the stored trials left out because they are damaged (GetCurves'
// outcomes.data_loss), shown beside the other outcomes when there are any.
void PrintCurvesTable(std::ostream& os, const v1::ReportInfo& info, const v1::GetCurvesResponse& r,
                      const std::map<std::string, int64_t>& data_loss) {
  os << "metric " << MetricName(r.metric()) << ", " << ConventionName(info.convention())
     << " cost (" << ConventionFormula(info.convention()) << "), median CI "
     << Num(100 * r.ci_level()) << "%\n";
  for (const v1::AlgorithmCurve& c : r.curves()) {
    auto lost = data_loss.find(c.label());
    os << "\n"
       << c.label() << ": " << c.trials() << " trials (ok " << c.outcomes().ok() << ", diverged "
       << c.outcomes().diverged() << ", failed " << c.outcomes().algorithm_failed()
       << (lost == data_loss.end()
               ? ""
               : absl::StrCat("; ", lost->second, " damaged, left out (DATA_LOSS)"))
       << "); given " << ContractSummary(c.contract()) << "\n";
    os << absl::StrFormat("%10s", "step");
    for (double q : CurveQuantiles(r)) {
      os << absl::StrFormat(" %14s", q == 0.5 ? std::string("median") : absl::StrCat("q", Num(q)));
    }
    os << absl::StrFormat(" %14s %14s\n", "median_lo", "median_hi");
    for (int s = 0; s < c.steps_size(); ++s) {
      os << absl::StrFormat("%10d", c.steps(s));
      for (const v1::QuantileSeries& q : c.quantiles()) {
        os << absl::StrFormat(" %14s", Num(q.values(s)));
      }
      os << absl::StrFormat(" %14s %14s\n", Num(c.median_lo(s)), Num(c.median_hi(s)));
    }
  }
}

int Curves(const CurvesFlags& f) {
  v1::Metric metric;
  if (!ParseMetric(f.metric, &metric)) {
    return InputError("curves", absl::StrCat("--metric \"", f.metric,
                                             "\": one of regret_path, regret_avg, cum_cost, "
                                             "state_norm2, state_norminf, input_norm2"));
  }
  std::vector<double> quantiles;
  if (!ParseDoubles(f.quantiles, &quantiles) || quantiles.empty()) {
    return InputError("curves", "--quantiles: a comma-separated list of numbers in [0, 1]");
  }
  std::vector<int64_t> at;
  if (!ParseSteps(f.at, &at)) return InputError("curves", "--at: a comma-separated list of steps");
  if (f.output != "table" && f.output != "csv" && f.output != "json") {
    return InputError("curves", "-o: table, csv or json");
  }
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("curves", std::string(client.status().message()));
  absl::StatusOr<v1::ReportInfo> info = FetchReportInfo(**client, f.job);
  if (!info.ok()) return RpcError("curves", info.status());
  // A table of every checkpoint would be thousands of rows: a few summary steps by default.
  if (at.empty() && f.output == "table") at = SummarySteps(*info);
  v1::GetCurvesRequest req;
  req.set_job(f.job);
  req.set_metric(metric);
  for (double q : quantiles) req.add_quantiles(q);
  for (int64_t k : at) req.add_at(k);
  req.set_ci_level(f.ci_level);
  absl::StatusOr<std::vector<std::string>> algorithms = SelectAlgorithms(*info, f.algorithms);
  if (!algorithms.ok()) return InputError("curves", std::string(algorithms.status().message()));
  for (const std::string& a : *algorithms) req.add_algorithms(a);
  absl::StatusOr<v1::GetCurvesResponse> resp = (*client)->GetCurves(req);
  if (!resp.ok()) return RpcError("curves", resp.status());
  if (resp->job_state() != v1::Job::SUCCEEDED) {
    std::cerr << "note: " << resp->job() << " is " << StateName(resp->job_state())
              << ": the curves cover the trials stored so far\n";
  }
  for (const std::string& w : resp->warnings()) std::cerr << "warning: " << w << "\n";
  if (f.output == "csv") {
    if (absl::Status s = WriteCurvesCsv(std::cout, *info, {*resp}); !s.ok()) {
      return InputError("curves", std::string(s.message()));
    }
  } else if (f.output == "json") {
    if (absl::Status s = WriteCurvesJson(std::cout, *info, {*resp}); !s.ok()) {
      return InputError("curves", std::string(s.message()));
    }
  } else {
    std::map<std::string, int64_t> data_loss;
    for (const v1::AlgorithmCurve& c : resp->curves()) {
      if (c.outcomes().data_loss() > 0) data_loss[c.label()] = c.outcomes().data_loss();
    }
    PrintCurvesTable(std::cout, *info, *resp, data_loss);
  }
  return kExitOk;
}

// ---- compare -------------------------------------------------------------------------------

struct CompareFlags {
  Common common;
  std::string job, a, b;
  std::string metric = "regret_path";
  int64_t at = 0;
  double ci_level = 0.95;
  int resamples = 2000;
  uint64_t seed = 1;
  std::string output = "table";
};

int CompareCmd(const CompareFlags& f) {
  v1::Metric metric;
  if (!ParseMetric(f.metric, &metric)) {
    return InputError("compare", absl::StrCat("--metric \"", f.metric, "\": unknown metric"));
  }
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("compare", std::string(client.status().message()));
  v1::CompareRequest req;
  req.set_job(f.job);
  req.set_algorithm_a(f.a);
  req.set_algorithm_b(f.b);
  req.set_metric(metric);
  req.set_at(f.at);
  req.set_ci_level(f.ci_level);
  req.set_resamples(f.resamples);
  req.set_bootstrap_seed(f.seed);
  absl::StatusOr<v1::CompareResponse> r = (*client)->Compare(req);
  if (!r.ok()) return RpcError("compare", r.status());
  for (const std::string& w : r->warnings()) std::cerr << "warning: " << w << "\n";
  if (f.output == "json") {
    std::cout << Json(*r) << "\n";
    return kExitOk;
  }
  // The two medians' values in one column, however long the labels (a sweep point's are).
  const int width =
      static_cast<int>(std::max<size_t>({20, r->algorithm_a().size(), r->algorithm_b().size()}));
  std::cout << r->job() << ": " << r->algorithm_a() << " vs " << r->algorithm_b() << ", "
            << MetricName(metric) << " at k = " << r->at() << ", paired over " << r->pairs()
            << " common trials\n"
            << absl::StrFormat("  median %-*s %s\n", width, r->algorithm_a(), Num(r->median_a()))
            << absl::StrFormat("  median %-*s %s\n", width, r->algorithm_b(), Num(r->median_b()))
            << absl::StrFormat(
                   "  median difference (a - b)   %s  [%s%% bootstrap CI %s, %s; %d resamples, "
                   "seed %d]\n",
                   Num(r->median_difference()), Num(100 * r->ci_level()), Num(r->ci_lo()),
                   Num(r->ci_hi()), r->resamples(), r->bootstrap_seed())
            << absl::StrFormat("  Wilcoxon signed-rank        W = %s, p = %s (%d non-zero pairs)\n",
                               Num(r->wilcoxon_statistic()), Num(r->p_value()), r->nonzero_pairs())
            << absl::StrFormat("  %s lower in %d pairs, %s lower in %d\n", r->algorithm_a(),
                               r->a_lower(), r->algorithm_b(), r->b_lower());
  return kExitOk;
}

// ---- trials --------------------------------------------------------------------------------

struct TrialsFlags {
  Common common;
  std::string job, algorithm, output = "table";
  int page_size = 0;
  int64_t limit = 0;
};

int Trials(const TrialsFlags& f) {
  if (f.output != "table" && f.output != "csv" && f.output != "json") {
    return InputError("trials", "-o: table, csv or json");
  }
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("trials", std::string(client.status().message()));
  v1::ListTrialsRequest req;
  req.set_job(f.job);
  req.set_algorithm(f.algorithm);
  req.set_page_size(f.page_size);
  v1::ListTrialsResponse all;
  for (;;) {
    absl::StatusOr<v1::ListTrialsResponse> page = (*client)->ListTrials(req);
    if (!page.ok()) return RpcError("trials", page.status());
    for (const v1::TrialSummary& t : page->trials()) {
      if (f.limit > 0 && all.trials_size() >= f.limit) break;
      *all.add_trials() = t;
    }
    if (page->next_page_token().empty() || (f.limit > 0 && all.trials_size() >= f.limit)) break;
    req.set_page_token(page->next_page_token());
  }
  if (f.output == "json") {
    std::cout << Json(all) << "\n";
    return kExitOk;
  }
  const bool csv = f.output == "csv";
  if (csv) {
    std::cout << "algorithm,trial,job_seed,outcome,failure_step,final_cum_cost,"
                 "final_regret_path,final_regret_avg,final_x_norm2,digest\n";
  }
  // The label column as wide as the longest label (a sweep point's can be long), at least 16.
  size_t label_width = 16;
  for (const v1::TrialSummary& t : all.trials())
    label_width = std::max(label_width, t.algorithm().size());
  const int lw = static_cast<int>(label_width);
  if (!csv) {
    std::cout << absl::StrFormat("%-*s %7s %-16s %8s %14s %14s %14s %12s %s\n", lw, "ALGORITHM",
                                 "TRIAL", "OUTCOME", "FAIL_AT", "CUM_COST", "REGRET_PATH",
                                 "REGRET_AVG", "X_NORM2", "DIGEST");
  }
  for (const v1::TrialSummary& t : all.trials()) {
    const std::string outcome = v1::Outcome_Name(t.outcome());
    if (csv) {
      // A sweep point's label holds commas ("alice[gamma=1.2,t_w=5]"): quoted as RFC 4180 says.
      std::cout << CsvField(t.algorithm()) << "," << t.trial() << "," << t.job_seed() << ","
                << outcome
                << "," << t.failure_step() << "," << Full(t.final_cum_cost()) << ","
                << Full(t.final_regret_path()) << "," << Full(t.final_regret_avg()) << ","
                << Full(t.final_x_norm2()) << "," << t.digest() << "\n";
    } else {
      std::cout << absl::StrFormat(
          "%-*s %7d %-16s %8s %14s %14s %14s %12s %s\n", lw, t.algorithm(), t.trial(), outcome,
          t.failure_step() < 0 ? std::string("-") : absl::StrCat(t.failure_step()),
          Num(t.final_cum_cost()), Num(t.final_regret_path()), Num(t.final_regret_avg()),
          Num(t.final_x_norm2()), t.digest());
    }
    if (!t.problem().empty()) {
      std::cerr << "warning: " << t.algorithm() << " trial " << t.trial() << ": " << t.problem()
                << " (alicebench admin repair " << f.job << " recomputes it)\n";
    }
  }
  return kExitOk;
}

// ---- plot ----------------------------------------------------------------------------------

struct PlotFlags {
  Common common;
  std::string job, output;
  std::string metric = "regret_path";
  std::string band = "0.25,0.75";
  std::string algorithms;
  bool log_x = false, log_y = false;
  std::string gnuplot = "gnuplot";
};

int Plot(const PlotFlags& f) {
  v1::Metric metric;
  if (!ParseMetric(f.metric, &metric)) {
    return InputError("plot", absl::StrCat("--metric \"", f.metric, "\": unknown metric"));
  }
  std::vector<double> band;
  if (!ParseDoubles(f.band, &band) || band.size() != 2 || !(band[0] >= 0 && band[0] < 0.5) ||
      !(band[1] > 0.5 && band[1] <= 1)) {
    return InputError("plot", "--band LO,HI: two quantiles, LO < 0.5 < HI");
  }
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("plot", std::string(client.status().message()));
  const std::string job_name = absl::StartsWith(f.job, "jobs/") ? f.job : "jobs/" + f.job;
  absl::StatusOr<v1::ReportInfo> info = FetchReportInfo(**client, f.job);
  if (!info.ok()) return RpcError("plot", info.status());
  info->set_name(absl::StrCat(info->name(), " (", job_name, ")"));  // the title names the job
  absl::StatusOr<std::vector<std::string>> algorithms = SelectAlgorithms(*info, f.algorithms);
  if (!algorithms.ok()) return InputError("plot", std::string(algorithms.status().message()));
  std::vector<v1::Metric> metrics = {metric};
  if (metric != v1::STATE_NORM2) metrics.push_back(v1::STATE_NORM2);
  absl::StatusOr<std::vector<v1::GetCurvesResponse>> curves =
      FetchCurves(**client, f.job, metrics, {band[0], 0.5, band[1]}, {}, 0.95, *algorithms);
  if (!curves.ok()) return RpcError("plot", curves.status());
  FigureOptions opts;
  opts.output = f.output;
  opts.regret = metric;
  opts.log_x = f.log_x;
  opts.log_y = f.log_y;  // per panel: one with values <= 0 (regret can be negative) stays linear
  opts.gnuplot = f.gnuplot;
  if (absl::Status s = RenderFigure(*info, *curves, opts); !s.ok()) {
    return InputError("plot", std::string(s.message()));
  }
  std::cerr << "wrote " << f.output << "\n";
  return kExitOk;
}

// ---- admin ---------------------------------------------------------------------------------

struct AdminFlags {
  Common common;
  std::string destination;
  std::string job;  // check: only this job's results; repair: the job
  bool validate_only = false;
  bool no_wait = false;
  double timeout = 0.0;  // repair: how long to wait for the recomputed trials (0: no limit)
  std::string suite;     // compact: only this suite's runs
  bool dry_run = false;  // compact
  int keep_runs = -1;    // compact: < 0 is the server's regress.keep_runs
};

// `admin check` reads every stored result on the server: on a large file that takes minutes
// (docs/storage.md measures it), far past the 30 s default of other calls.
constexpr double kCheckDeadlineSeconds = 3600.0;
// `admin repair` waits for the job in WaitJob calls of this length (the server caps each).
constexpr absl::Duration kRepairWaitSlice = absl::Seconds(60);

int AdminBackup(const AdminFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("admin backup", std::string(client.status().message()));
  // A file name: the server writes it into its backup directory (server.backup_dir) and
  // refuses a path.
  absl::StatusOr<v1::BackupResponse> r = (*client)->Backup(f.destination);
  if (!r.ok()) return RpcError("admin backup", r.status());
  std::cout << r->destination() << " " << r->bytes() << " bytes\n";
  return kExitOk;
}

int AdminCheck(const AdminFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("admin check", std::string(client.status().message()));
  absl::StatusOr<v1::CheckResponse> r = (*client)->Check(f.job);
  if (!r.ok()) return RpcError("admin check", r.status());
  std::cerr << r->blobs_checked() << " stored results (" << r->blob_bytes()
            << " bytes) verified in " << absl::StrFormat("%.3f", r->seconds()) << " s\n";
  if (r->ok()) {
    std::cout << "ok (" << r->database_bytes() << " bytes)\n";
    return kExitOk;
  }
  for (const std::string& p : r->problems()) std::cout << p << "\n";
  if (r->damaged_total() > 0) {
    std::set<std::string> jobs;
    for (const v1::DamagedTrial& d : r->damaged()) jobs.insert(d.job());
    for (const std::string& j : jobs) {
      std::cerr << "to recompute the damaged trials: alicebench admin repair " << j << "\n";
    }
  }
  return kExitJobUnsuccessful;
}

int AdminRepair(const AdminFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("admin repair", std::string(client.status().message()));
  absl::StatusOr<v1::RepairJobResponse> r = (*client)->RepairJob(f.job, f.validate_only);
  if (!r.ok()) return RpcError("admin repair", r.status());
  for (const v1::DamagedTrial& d : r->repaired()) {
    std::cout << (f.validate_only ? "damaged " : "recomputing ") << d.job() << " algorithm "
              << d.algorithm() << " trial " << d.trial() << ": " << d.problem() << "\n";
  }
  if (r->repaired_size() == 0) {
    std::cout << r->job().name() << ": no damaged trial\n";
    return kExitOk;
  }
  if (r->damaged_total() > r->repaired_size()) {
    std::cerr << r->damaged_total() - r->repaired_size()
              << " more damaged trials: run the repair again once this one is done\n";
  }
  if (f.validate_only || f.no_wait) return kExitOk;
  // Until the job has ended: then it is back in its earlier state with every trial stored.
  const auto start = std::chrono::steady_clock::now();
  for (;;) {
    absl::StatusOr<v1::Job> job = (*client)->WaitJob(r->job().name(), kRepairWaitSlice);
    if (!job.ok()) return RpcError("admin repair", job.status());
    if (IsTerminal(job->state())) {
      std::cout << job->name() << " " << StateName(job->state()) << " "
                << job->progress().trials_done() << "/" << job->progress().trials_total()
                << "\n";
      return kExitOk;
    }
    const double waited =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (f.timeout > 0.0 && waited >= f.timeout) {
      std::cout << job->name() << " " << StateName(job->state()) << " "
                << job->progress().trials_done() << "/" << job->progress().trials_total()
                << " (still repairing)\n";
      return kExitOk;
    }
  }
}

// `admin compact` prints each run as the server decides it:
//   runs/ID  SUITE  SLOT  ACTION  BYTES_BEFORE -> BYTES_AFTER
// then the totals and the database file's size before and after.
int AdminCompact(const AdminFlags& f) {
  absl::StatusOr<std::unique_ptr<ServiceClient>> client = Connect(f.common);
  if (!client.ok()) return InputError("admin compact", std::string(client.status().message()));
  v1::CompactRequest req;
  req.set_suite(f.suite);
  req.set_dry_run(f.dry_run);
  if (f.keep_runs >= 0) req.set_keep_runs(f.keep_runs);
  absl::StatusOr<v1::CompactProgress> r = (*client)->Compact(req, [](const v1::RunCompaction& run) {
    std::cout << absl::StrFormat("%s  %s  %s  %s  %d -> %d bytes", run.run(), run.suite(),
                                 run.slot(), run.action(), run.bytes_before(), run.bytes_after())
              << std::endl;
    for (const std::string& why : run.skipped()) std::cout << "  left whole: " << why << "\n";
  });
  if (!r.ok()) return RpcError("admin compact", r.status());
  std::cout << absl::StrFormat("total%s: %d -> %d bytes (keep_runs %d)\n",
                               f.dry_run ? " (dry run)" : "", r->bytes_before(), r->bytes_after(),
                               r->keep_runs());
  std::cout << absl::StrFormat(
      "database: %d -> %d bytes (%d bytes free for later writes, %d given back), %.3f s\n",
      r->database_bytes_before(), r->database_bytes_after(), r->free_bytes_after(),
      r->reclaimed_bytes(), r->seconds());
  return kExitOk;
}

}  // namespace

int ReportRpcError(const std::string& cmd, const absl::Status& s) {
  std::cerr << "alicebench " << cmd << ": " << DescribeRpcError(s) << "\n";
  const std::string field = ErrorField(s);
  if (!field.empty()) std::cerr << "  field: " << field << "\n";
  return kExitRpc;
}

std::string NewRequestId() {
  std::random_device rd;
  return absl::StrFormat("cli-%08x%08x", rd(), rd());
}

absl::StatusOr<v1::ReportInfo> FetchReportInfo(ServiceClient& client, const std::string& job) {
  absl::StatusOr<v1::Job> j = client.GetJob(job, v1::REPORT);
  if (!j.ok()) return j.status();
  return j->report();
}

absl::StatusOr<std::vector<v1::GetCurvesResponse>> FetchCurves(
    ServiceClient& client, const std::string& job, const std::vector<v1::Metric>& metrics,
    const std::vector<double>& quantiles, const std::vector<int64_t>& at, double ci_level,
    const std::vector<std::string>& algorithms) {
  std::vector<v1::GetCurvesResponse> out;
  for (v1::Metric metric : metrics) {
    v1::GetCurvesRequest req;
    req.set_job(job);
    req.set_metric(metric);
    for (double q : quantiles) req.add_quantiles(q);
    for (int64_t k : at) req.add_at(k);
    req.set_ci_level(ci_level);
    for (const std::string& a : algorithms) req.add_algorithms(a);
    absl::StatusOr<v1::GetCurvesResponse> resp = client.GetCurves(req);
    if (!resp.ok()) return resp.status();
    if (out.empty()) {  // the same trials are left out of every metric: say it once
      for (const std::string& w : resp->warnings()) std::cerr << "warning: " << w << "\n";
    }
    out.push_back(*std::move(resp));
  }
  return out;
}

absl::StatusOr<v1::JobProgress> WatchWithProgress(ServiceClient& client, const std::string& job,
                                                  bool quiet) {
  ProgressPrinter printer("trials");
  absl::StatusOr<v1::JobProgress> last =
      client.WatchJob(job, [&](const v1::JobProgress& p) {
        if (!quiet) printer.Update(p.trials_done(), p.trials_total());
      });
  if (last.ok() && !quiet) printer.Finish(last->trials_done(), last->trials_total());
  return last;
}

void RegisterServiceCommands(CLI::App& app, int* exit_code, SpecFileReader read_spec) {
  {
    auto f = std::make_shared<SubmitFlags>();
    CLI::App* cmd = app.add_subcommand("submit", "Submit an experiment to a server");
    cmd->add_option("spec", f->spec, "Experiment spec (.toml or .json)")->required();
    cmd->add_flag("--watch", f->watch, "Watch the job to its end (progress on stderr)");
    cmd->add_flag("-q,--quiet", f->quiet, "No progress on stderr");
    cmd->add_option("--request-id", f->request_id,
                    "Idempotency key: a retry with the same id returns the same job "
                    "(default: a fresh one per invocation)");
    cmd->add_option("--label", f->labels, "KEY=VALUE (repeatable)");
    cmd->add_flag("--validate-only", f->validate_only, "Validate on the server, store nothing");
    AddCommon(cmd, &f->common);
    cmd->callback([f, exit_code, read_spec] { *exit_code = Submit(*f, read_spec); });
  }
  {
    CLI::App* jobs =
        app.add_subcommand("jobs", "List, inspect, wait for, watch, cancel, resume or delete jobs");
    jobs->require_subcommand(1);
    {
      auto f = std::make_shared<JobsFlags>();
      CLI::App* cmd = jobs->add_subcommand("list", "Jobs, newest first");
      cmd->add_option("--state", f->state, "QUEUED, RUNNING, SUCCEEDED, FAILED or CANCELLED");
      cmd->add_option("--label", f->label, "KEY=VALUE");
      cmd->add_option("--has-label", f->has_label, "KEY: jobs with a label KEY, any value");
      cmd->add_option("--page-size", f->page_size, "Jobs per page")->check(CLI::NonNegativeNumber);
      cmd->add_option("--page-token", f->page_token, "From a previous page");
      cmd->add_flag("--all", f->all, "Follow every page");
      cmd->add_option("-o,--output", f->output, "table or json")->check(CLI::IsMember({"table", "json"}));
      AddCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = JobsList(*f); });
    }
    {
      auto f = std::make_shared<JobsFlags>();
      CLI::App* cmd = jobs->add_subcommand("get", "One job");
      cmd->add_option("job", f->job, "jobs/ID or ID")->required();
      cmd->add_flag("--spec", f->spec, "Include the stored spec (with -o json)");
      cmd->add_option("-o,--output", f->output, "table or json")->check(CLI::IsMember({"table", "json"}));
      AddCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = JobsGet(*f); });
    }
    {
      auto f = std::make_shared<JobsFlags>();
      CLI::App* cmd = jobs->add_subcommand("cancel", "Cancel a job (best effort, idempotent)");
      cmd->add_option("job", f->job, "jobs/ID or ID")->required();
      AddCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = JobsCancel(*f); });
    }
    {
      auto f = std::make_shared<JobsFlags>();
      CLI::App* cmd = jobs->add_subcommand(
          "delete", "Delete a finished job and its results (not undoable)");
      cmd->add_option("job", f->job, "jobs/ID or ID")->required();
      AddCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = JobsDelete(*f); });
    }
    {
      auto f = std::make_shared<JobsFlags>();
      CLI::App* cmd = jobs->add_subcommand(
          "resume", "Run a FAILED job's missing trials again (e.g. after a full disk)");
      cmd->add_option("job", f->job, "jobs/ID or ID")->required();
      AddCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = JobsResume(*f); });
    }
    {
      auto f = std::make_shared<JobsFlags>();
      CLI::App* cmd = jobs->add_subcommand("wait", "Wait for a job to end (bounded)");
      cmd->add_option("job", f->job, "jobs/ID or ID")->required();
      cmd->add_option("--timeout", f->timeout, "Seconds (the server caps it)")
          ->check(CLI::PositiveNumber)
          ->capture_default_str();
      AddCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = JobsWait(*f); });
    }
    {
      auto f = std::make_shared<JobsFlags>();
      CLI::App* cmd = jobs->add_subcommand("watch", "Follow a job's progress to its end");
      cmd->add_option("job", f->job, "jobs/ID or ID")->required();
      cmd->add_flag("-q,--quiet", f->quiet, "No progress on stderr");
      AddCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = JobsWatch(*f); });
    }
  }
  {
    auto f = std::make_shared<CurvesFlags>();
    CLI::App* cmd = app.add_subcommand("curves", "Quantile curves of a job's metric");
    cmd->add_option("job", f->job, "jobs/ID or ID")->required();
    cmd->add_option("--metric", f->metric,
                    "regret_path, regret_avg, cum_cost, state_norm2, state_norminf, input_norm2")
        ->capture_default_str();
    cmd->add_option("--quantiles", f->quantiles, "Comma-separated, in [0, 1]")->capture_default_str();
    cmd->add_option("--at", f->at, "Comma-separated checkpoint steps (default: a few for a "
                                   "table, every checkpoint for csv/json)");
    cmd->add_option("--algorithms", f->algorithms, kAlgorithmsHelp);
    cmd->add_option("--ci-level", f->ci_level, "Of the median's CI")->capture_default_str();
    cmd->add_option("-o,--output", f->output, "table, csv or json")
        ->check(CLI::IsMember({"table", "csv", "json"}))
        ->capture_default_str();
    AddCommon(cmd, &f->common);
    cmd->callback([f, exit_code] { *exit_code = Curves(*f); });
  }
  {
    auto f = std::make_shared<CompareFlags>();
    CLI::App* cmd = app.add_subcommand(
        "compare", "Paired comparison of two algorithms of a job (Wilcoxon, bootstrap CI)");
    cmd->add_option("job", f->job, "jobs/ID or ID")->required();
    cmd->add_option("alg_a", f->a, "Algorithm label")->required();
    cmd->add_option("alg_b", f->b, "Algorithm label")->required();
    cmd->add_option("--metric", f->metric, "As for curves")->capture_default_str();
    cmd->add_option("--at", f->at, "Checkpoint step (default: the horizon)");
    cmd->add_option("--ci-level", f->ci_level, "Bootstrap CI level")->capture_default_str();
    cmd->add_option("--resamples", f->resamples, "Bootstrap resamples")->capture_default_str();
    cmd->add_option("--seed", f->seed, "Bootstrap seed")->capture_default_str();
    cmd->add_option("-o,--output", f->output, "table or json")->check(CLI::IsMember({"table", "json"}));
    AddCommon(cmd, &f->common);
    cmd->callback([f, exit_code] { *exit_code = CompareCmd(*f); });
  }
  {
    auto f = std::make_shared<TrialsFlags>();
    CLI::App* cmd = app.add_subcommand("trials", "Per-trial outcomes, final values and digests");
    cmd->add_option("job", f->job, "jobs/ID or ID")->required();
    cmd->add_option("--algorithm", f->algorithm, "One algorithm's trials only");
    cmd->add_option("--page-size", f->page_size, "Trials per call")->check(CLI::NonNegativeNumber);
    cmd->add_option("--limit", f->limit, "At most this many rows")->check(CLI::NonNegativeNumber);
    cmd->add_option("-o,--output", f->output, "table, csv or json")
        ->check(CLI::IsMember({"table", "csv", "json"}));
    AddCommon(cmd, &f->common);
    cmd->callback([f, exit_code] { *exit_code = Trials(*f); });
  }
  {
    auto f = std::make_shared<PlotFlags>();
    CLI::App* cmd = app.add_subcommand(
        "plot", "Median curves with quantile bands (gnuplot), one colour per algorithm");
    cmd->add_option("job", f->job, "jobs/ID or ID")->required();
    cmd->add_option("-o,--output", f->output, "FIG.svg or FIG.png")->required();
    cmd->add_option("--metric", f->metric, "Left panel (the right one is state_norm2)")
        ->capture_default_str();
    cmd->add_option("--band", f->band, "LO,HI quantiles of the band")->capture_default_str();
    cmd->add_option("--algorithms", f->algorithms, kAlgorithmsHelp);
    cmd->add_flag("--logx", f->log_x, "Logarithmic step axis");
    cmd->add_flag("--logy", f->log_y, "Logarithmic value axis");
    cmd->add_option("--gnuplot", f->gnuplot, "The gnuplot program")->capture_default_str();
    AddCommon(cmd, &f->common);
    cmd->callback([f, exit_code] { *exit_code = Plot(*f); });
  }
  {
    CLI::App* admin = app.add_subcommand("admin", "Database maintenance on the server");
    admin->require_subcommand(1);
    {
      auto f = std::make_shared<AdminFlags>();
      CLI::App* cmd = admin->add_subcommand("backup", "Online backup of the database");
      cmd->add_option("name", f->destination,
                      "File name of the new backup, in the server's backup directory")
          ->required();
      AddCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = AdminBackup(*f); });
    }
    {
      auto f = std::make_shared<AdminFlags>();
      f->common.deadline = kCheckDeadlineSeconds;
      CLI::App* cmd = admin->add_subcommand(
          "check", "PRAGMA integrity_check, then every stored result's checksum");
      cmd->add_option("--job", f->job, "Verify only this job's results (no integrity_check)");
      AddCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = AdminCheck(*f); });
    }
    {
      auto f = std::make_shared<AdminFlags>();
      f->common.deadline = kCheckDeadlineSeconds;  // the repair verifies the job's results first
      CLI::App* cmd = admin->add_subcommand(
          "repair", "Recompute a finished job's damaged trials (deleted and run again)");
      cmd->add_option("job", f->job, "jobs/ID or ID")->required();
      cmd->add_flag("--validate-only", f->validate_only,
                    "List the damaged trials, change nothing");
      cmd->add_flag("--no-wait", f->no_wait, "Return once the trials are queued");
      cmd->add_option("--timeout", f->timeout, "Wait at most this long, seconds (0: no limit)")
          ->check(CLI::NonNegativeNumber);
      AddCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = AdminRepair(*f); });
    }
    {
      auto f = std::make_shared<AdminFlags>();
      f->common.deadline = kCheckDeadlineSeconds;  // it reads every old run's series
      CLI::App* cmd = admin->add_subcommand(
          "compact",
          "Retention: compact the jobs of every suite's runs older than the newest keep_runs "
          "and not blessed (docs/regress.md); prints each run's bytes before and after");
      cmd->add_option("--suite", f->suite, "Only this suite's runs (suites/NAME or NAME)");
      cmd->add_flag("--dry-run", f->dry_run, "Report what would be compacted, change nothing");
      cmd->add_option("--keep-runs", f->keep_runs,
                      "Runs kept whole per suite besides the blessed ones (default: the "
                      "server's regress.keep_runs)")
          ->check(CLI::NonNegativeNumber);
      AddCommon(cmd, &f->common);
      cmd->callback([f, exit_code] { *exit_code = AdminCompact(*f); });
    }
  }
}

}  // namespace alicebench
