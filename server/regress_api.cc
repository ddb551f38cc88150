#include "server/regress_api.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <set>
#include <utility>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "alicebench/v1/regress.grpc.pb.h"
#include "grpcpp/grpcpp.h"
#include "server/errors.h"
#include "server/job_api.h"
#include "server/regress_compare.h"
#include "server/results_api.h"
#include "worker/common/status_macros.h"
#include "worker/experiment/experiment.h"
#include "worker/model/spec_io.h"
#include "worker/model/sweep.h"
#include "worker/regress/changepoint.h"

namespace alicebench {
namespace {

// A suite's default reference arm: the LQR gain of the true system, in every preset.
constexpr char kDefaultReferenceArm[] = "optimal";
// GetCellHistory's runs: default and most.
constexpr int kDefaultHistoryRuns = 100;
constexpr int kMaxHistoryRuns = 1000;
// The CI level of a history point's median.
constexpr double kHistoryCiLevel = 0.95;
// CompareRuns lists at most this many changed trial indices per cell (all are counted): enough
// to find them with `trials`, bounded for a cell where every trial changed.
constexpr size_t kMaxListedChangedTrials = 100;

std::string Hex16(uint64_t v) { return absl::StrFormat("%016x", v); }

// [a-z0-9_-]{1,max}
bool IsSimpleName(const std::string& s, size_t max) {
  if (s.empty() || s.size() > max) return false;
  for (unsigned char c : s) {
    if (!std::islower(c) && !std::isdigit(c) && c != '_' && c != '-') return false;
  }
  return true;
}

absl::Status CheckSimpleName(const std::string& s, const std::string& field) {
  if (!IsSimpleName(s, kMaxSuiteNameLength)) {
    return InvalidRequestField(field, absl::StrCat("\"", s, "\": 1 to ", kMaxSuiteNameLength,
                                                   " characters of a-z, 0-9, '_' and '-'"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::string> FromName(const std::string& name, const std::string& collection,
                                     const std::string& field) {
  std::string id = name;
  if (absl::StartsWith(id, collection + "/")) id = id.substr(collection.size() + 1);
  if (id.empty() || id.size() > kMaxJobIdBytes || id.find('/') != std::string::npos) {
    return InvalidRequestField(
        field, absl::StrCat("\"", name, "\": expected \"", collection, "/ID\" or \"ID\""));
  }
  for (unsigned char c : id) {
    if (!std::isalnum(c) && c != '_' && c != '-' && c != '.') {
      return InvalidRequestField(field, absl::StrCat("\"", name, "\": unexpected character"));
    }
  }
  return id;
}

// A printable, non-empty string of at most `max` bytes.
absl::Status CheckText(const std::string& s, size_t max, const std::string& field) {
  if (s.empty()) return InvalidRequestField(field, "required");
  if (s.size() > max) {
    return InvalidRequestField(field, absl::StrCat(s.size(), " bytes; at most ", max));
  }
  for (unsigned char c : s) {
    if (c < 0x20 || c == 0x7f) return InvalidRequestField(field, "contains a control character");
  }
  return absl::OkStatus();
}

absl::Status CheckSlot(const std::string& slot) {
  if (slot.empty()) return absl::OkStatus();
  if (slot.size() > kMaxSlotLength) {
    return InvalidRequestField("slot",
                               absl::StrCat(slot.size(), " characters; at most ", kMaxSlotLength));
  }
  for (unsigned char c : slot) {
    if (!std::isalnum(c) && std::string_view("._:@+-").find(c) == std::string_view::npos) {
      return InvalidRequestField(
          "slot", absl::StrCat("\"", slot, "\": only letters, digits and . _ : @ + - are allowed"));
    }
  }
  return absl::OkStatus();
}

// NotFound errors of the store name the request's field.
absl::Status NotFoundIn(absl::Status s, const std::string& field) {
  if (s.code() != absl::StatusCode::kNotFound) return s;
  return WithField(WithReason(s, kReasonNotFound), field);
}

v1::Cell ApiCell(const CellRecord& c) {
  v1::Cell out;
  out.set_spec(c.spec);
  out.set_algorithm(c.algorithm);
  out.set_metric(MetricToProto(c.metric));
  out.set_checkpoint(c.checkpoint);
  out.set_delta(c.delta);
  out.set_alpha(c.alpha);
  out.set_key(CellKey(c));
  return out;
}

v1::Suite ApiSuite(const SuiteRecord& s, const std::string& baseline) {
  v1::Suite out;
  out.set_name(absl::StrCat("suites/", s.name));
  out.set_description(s.description);
  for (const SuiteSpecRecord& spec : s.specs) {
    v1::SuiteSpec* o = out.add_specs();
    o->set_name(spec.name);
    if (!spec.spec_bytes.empty()) o->mutable_spec()->ParseFromString(spec.spec_bytes);
    o->set_spec_hash(Hex16(spec.spec_hash));
  }
  for (const CellRecord& c : s.cells) *out.add_cells() = ApiCell(c);
  for (const std::string& arm : s.reference_arms) out.add_reference_arms(arm);
  out.set_digest(Hex16(s.digest));
  *out.mutable_create_time() = TimestampMs(s.create_time_ms);
  if (!baseline.empty()) out.set_baseline(absl::StrCat("runs/", baseline));
  return out;
}

v1::Blessing ApiBlessing(const BlessingRecord& b) {
  v1::Blessing out;
  out.set_run(absl::StrCat("runs/", b.run_id));
  out.set_reason(b.reason);
  out.set_who(b.who);
  *out.mutable_bless_time() = TimestampMs(b.time_ms);
  return out;
}

v1::Run ApiRun(const RunInfo& info) {
  const RunRecord& r = info.record;
  v1::Run out;
  out.set_name(absl::StrCat("runs/", r.id));
  out.set_suite(absl::StrCat("suites/", r.suite));
  out.set_slot(r.slot);
  out.set_code_version(r.code_version);
  for (const auto& [k, v] : r.platform) (*out.mutable_platform())[k] = v;
  out.set_platform_digest(Hex16(r.platform_digest));
  for (const RunJobInfo& j : info.jobs) {
    v1::RunJob* o = out.add_jobs();
    o->set_spec(j.spec);
    if (!j.job_id.empty()) o->set_job(JobName(j.job_id));
    if (j.state) o->set_state(ApiState(*j.state));
  }
  out.set_state(ApiState(info.state));
  *out.mutable_create_time() = TimestampMs(r.create_time_ms);
  for (const BlessingRecord& b : info.blessings) *out.add_blessings() = ApiBlessing(b);
  return out;
}

// What CreateSuite needs of a validated spec: its algorithm labels and stored checkpoints.
struct SpecFacts {
  std::set<std::string> labels;
  std::vector<int64_t> checkpoints;
  int64_t horizon = 0;
};

}  // namespace

absl::StatusOr<std::string> SuiteFromName(const std::string& name, const std::string& field) {
  AB_ASSIGN_OR_RETURN(std::string id, FromName(name, "suites", field));
  AB_RETURN_IF_ERROR(CheckSimpleName(id, field));
  return id;
}

absl::StatusOr<std::string> RunFromName(const std::string& name, const std::string& field) {
  return FromName(name, "runs", field);
}

std::string CellKey(const CellRecord& c) {
  return absl::StrCat(c.spec, "/", c.algorithm, "/", v1::Metric_Name(MetricToProto(c.metric)), "@",
                      c.checkpoint);
}

namespace regress_api {

absl::StatusOr<v1::Suite> RegressApi::CreateSuite(const v1::CreateSuiteRequest& req) {
  const v1::Suite& in = req.suite();
  SuiteRecord suite;
  AB_ASSIGN_OR_RETURN(suite.name, SuiteFromName(in.name(), "suite.name"));
  if (in.description().size() > kMaxSuiteDescriptionBytes) {
    return InvalidRequestField(
        "suite.description",
        absl::StrCat(in.description().size(), " bytes; at most ", kMaxSuiteDescriptionBytes));
  }
  suite.description = in.description();
  if (in.specs().empty()) return InvalidRequestField("suite.specs", "at least one spec");
  if (in.specs_size() > kMaxSuiteSpecs) {
    return InvalidRequestField("suite.specs",
                               absl::StrCat(in.specs_size(), " specs; at most ", kMaxSuiteSpecs));
  }
  std::map<std::string, SpecFacts> facts;
  for (int i = 0; i < in.specs_size(); ++i) {
    const v1::SuiteSpec& s = in.specs(i);
    const std::string field = absl::StrCat("suite.specs[", i, "]");
    AB_RETURN_IF_ERROR(CheckSimpleName(s.name(), field + ".name"));
    if (facts.count(s.name()) > 0) {
      return InvalidRequestField(field + ".name", absl::StrCat("\"", s.name(), "\" repeated"));
    }
    if (!s.has_spec()) return InvalidRequestField(field + ".spec", "required");
    // The one validation of a job (limits included), without storing anything.
    JobSubmission sub;
    sub.spec = s.spec();
    sub.field_prefix = field + ".spec.";
    sub.validate_only = true;
    AB_RETURN_IF_ERROR(CheckSpecStrings(sub.spec, sub.field_prefix));
    AB_RETURN_IF_ERROR(jobs_->CreateJob(sub).status());
    // Validated: its labels and checkpoints, as a job of it will have them.
    AB_ASSIGN_OR_RETURN(SweepExpansion swept, ExpandSweeps(s.spec()));
    AB_ASSIGN_OR_RETURN(std::shared_ptr<const Experiment> e,
                        Experiment::Create(swept.spec, /*prepare=*/false));
    SpecFacts f;
    for (const auto& slot : e->algorithms()) f.labels.insert(slot.label);
    f.checkpoints = e->checkpoints();
    f.horizon = e->horizon();
    facts[s.name()] = std::move(f);
    suite.specs.push_back(SuiteSpecRecord{s.name(), CanonicalBytes(s.spec()), SpecHash(s.spec())});
  }
  if (in.cells().empty()) return InvalidRequestField("suite.cells", "at least one cell");
  if (in.cells_size() > kMaxSuiteCells) {
    return InvalidRequestField("suite.cells",
                               absl::StrCat(in.cells_size(), " cells; at most ", kMaxSuiteCells));
  }
  std::set<std::string> keys;
  for (int i = 0; i < in.cells_size(); ++i) {
    const v1::Cell& c = in.cells(i);
    const std::string field = absl::StrCat("suite.cells[", i, "]");
    auto f = facts.find(c.spec());
    if (f == facts.end()) {
      return InvalidRequestField(field + ".spec",
                                 absl::StrCat("\"", c.spec(), "\" is not a spec of the suite"));
    }
    if (f->second.labels.count(c.algorithm()) == 0) {
      return InvalidRequestField(
          field + ".algorithm",
          absl::StrCat("\"", c.algorithm(), "\" is not an algorithm of ", c.spec()));
    }
    if (!v1::Metric_IsValid(c.metric())) {
      return InvalidRequestField(field + ".metric", absl::StrCat("unknown metric ", c.metric()));
    }
    CellRecord cell;
    cell.spec = c.spec();
    cell.algorithm = c.algorithm();
    cell.metric = MetricFromProto(c.metric());
    cell.checkpoint = c.checkpoint() == 0 ? f->second.horizon : c.checkpoint();
    const std::vector<int64_t>& cps = f->second.checkpoints;
    if (!std::binary_search(cps.begin(), cps.end(), cell.checkpoint)) {
      return InvalidRequestField(field + ".checkpoint",
                                 absl::StrCat(c.checkpoint(), " is not a stored step of ", c.spec(),
                                              " (0 is its horizon, ", f->second.horizon, ")"));
    }
    // NaN fails both comparisons.
    if (!(c.delta() > 0.0 && c.delta() < 1.0)) {
      return InvalidRequestField(field + ".delta", absl::StrCat(c.delta(), " is not in (0, 1)"));
    }
    if (!(c.alpha() > 0.0 && c.alpha() < 0.5)) {
      return InvalidRequestField(field + ".alpha", absl::StrCat(c.alpha(), " is not in (0, 0.5)"));
    }
    cell.delta = c.delta();
    cell.alpha = c.alpha();
    if (!keys.insert(CellKey(cell)).second) {
      return InvalidRequestField(field, absl::StrCat(CellKey(cell), " repeated"));
    }
    suite.cells.push_back(std::move(cell));
  }
  for (int i = 0; i < in.reference_arms_size(); ++i) {
    const std::string& arm = in.reference_arms(i);
    const bool known = std::any_of(facts.begin(), facts.end(),
                                   [&](const auto& f) { return f.second.labels.count(arm) > 0; });
    if (!known) {
      return InvalidRequestField(absl::StrCat("suite.reference_arms[", i, "]"),
                                 absl::StrCat("\"", arm, "\" is an algorithm of no spec"));
    }
    suite.reference_arms.push_back(arm);
  }
  if (suite.reference_arms.empty()) suite.reference_arms.push_back(kDefaultReferenceArm);
  AB_ASSIGN_OR_RETURN(const SuiteRecord stored, store_.CreateSuite(suite));
  AB_ASSIGN_OR_RETURN(const std::string baseline, store_.LatestBlessedRun(stored.name));
  return ApiSuite(stored, baseline);
}

absl::StatusOr<v1::Suite> RegressApi::GetSuite(const v1::GetSuiteRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string name, SuiteFromName(req.name(), "name"));
  absl::StatusOr<SuiteRecord> s = store_.GetSuite(name);
  if (!s.ok()) return NotFoundIn(s.status(), "name");
  AB_ASSIGN_OR_RETURN(const std::string baseline, store_.LatestBlessedRun(name));
  return ApiSuite(*s, baseline);
}

absl::StatusOr<v1::ListSuitesResponse> RegressApi::ListSuites(const v1::ListSuitesRequest& req) {
  absl::StatusOr<SuitePage> page = store_.ListSuites(req.page_size(), req.page_token());
  if (!page.ok()) return page.status();  // page_size, page_token: named by the store
  v1::ListSuitesResponse out;
  for (const SuiteRecord& s : page->suites) {
    AB_ASSIGN_OR_RETURN(const std::string baseline, store_.LatestBlessedRun(s.name));
    *out.add_suites() = ApiSuite(s, baseline);
  }
  out.set_next_page_token(page->next_page_token);
  return out;
}

absl::StatusOr<v1::Run> RegressApi::StartRun(const v1::StartRunRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string suite, SuiteFromName(req.suite(), "suite"));
  AB_RETURN_IF_ERROR(CheckSlot(req.slot()));
  absl::StatusOr<RunInfo> run = runs_.StartRun(suite, req.slot());
  if (!run.ok()) return NotFoundIn(run.status(), "suite");
  return ApiRun(*run);
}

absl::StatusOr<v1::Run> RegressApi::GetRun(const v1::GetRunRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string id, RunFromName(req.name(), "name"));
  absl::StatusOr<RunInfo> run = runs_.GetRun(id);
  if (!run.ok()) return NotFoundIn(run.status(), "name");
  return ApiRun(*run);
}

absl::StatusOr<v1::ListRunsResponse> RegressApi::ListRuns(const v1::ListRunsRequest& req) {
  std::string suite;
  if (!req.suite().empty()) {
    AB_ASSIGN_OR_RETURN(suite, SuiteFromName(req.suite(), "suite"));
  }
  absl::StatusOr<RunPage> page = store_.ListRuns(suite, req.page_size(), req.page_token());
  if (!page.ok()) return NotFoundIn(page.status(), "suite");  // or page_size, page_token
  v1::ListRunsResponse out;
  for (const RunRecord& r : page->runs) {
    AB_ASSIGN_OR_RETURN(const RunInfo info, runs_.GetRun(r.id));
    *out.add_runs() = ApiRun(info);
  }
  out.set_next_page_token(page->next_page_token);
  return out;
}

absl::StatusOr<v1::Blessing> RegressApi::BlessRun(const v1::BlessRunRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string id, RunFromName(req.name(), "name"));
  AB_RETURN_IF_ERROR(CheckText(req.reason(), kMaxBlessReasonBytes, "reason"));
  AB_RETURN_IF_ERROR(CheckText(req.who(), kMaxBlessWhoBytes, "who"));
  absl::StatusOr<RunInfo> run = runs_.GetRun(id);
  if (!run.ok()) return NotFoundIn(run.status(), "name");
  if (run->state != JobState::kSucceeded) {
    return WithReason(absl::FailedPreconditionError(
                          absl::StrCat("run ", id, " is ", JobStateName(run->state),
                                       "; only a run whose every job succeeded can be a baseline")),
                      kReasonFailedPrecondition, {{"run", absl::StrCat("runs/", id)}});
  }
  AB_ASSIGN_OR_RETURN(const BlessingRecord b,
                      store_.Bless(BlessingRecord{id, req.reason(), req.who(), 0}));
  return ApiBlessing(b);
}

namespace {

// The level changes of one quantity along a history (worker/regress/changepoint.h, default
// options): `use` picks the points fitted, `value` reads the quantity, `mark` writes each
// point's flag (true on the first point of a segment after the first) and level (its segment's
// median; points left out get false and 0).
template <typename Use, typename Value, typename Mark>
absl::Status MarkLevels(v1::GetCellHistoryResponse* h, Use use, Value value, Mark mark) {
  std::vector<int> index;
  std::vector<double> series;
  for (int i = 0; i < h->points_size(); ++i) {
    mark(h->mutable_points(i), false, 0.0);
    if (!use(h->points(i))) continue;
    index.push_back(i);
    series.push_back(value(h->points(i)));
  }
  if (series.empty()) return absl::OkStatus();
  AB_ASSIGN_OR_RETURN(const regress::ChangePoints fit, regress::DetectChangePoints(series));
  for (size_t s = 0; s < fit.segments.size(); ++s) {
    for (int64_t k = fit.segments[s].begin; k < fit.segments[s].end; ++k) {
      mark(h->mutable_points(index[static_cast<size_t>(k)]), s > 0 && k == fit.segments[s].begin,
           fit.segments[s].level);
    }
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<v1::GetCellHistoryResponse> RegressApi::GetCellHistory(
    const v1::GetCellHistoryRequest& req) {
  AB_ASSIGN_OR_RETURN(const std::string name, SuiteFromName(req.suite(), "suite"));
  if (req.max_runs() < 0) return InvalidRequestField("max_runs", "negative");
  const int max_runs =
      req.max_runs() == 0 ? kDefaultHistoryRuns : std::min(req.max_runs(), kMaxHistoryRuns);
  absl::StatusOr<SuiteRecord> suite = store_.GetSuite(name);
  if (!suite.ok()) return NotFoundIn(suite.status(), "suite");
  const CellRecord* cell = nullptr;
  for (const CellRecord& c : suite->cells) {
    if (CellKey(c) == req.cell()) cell = &c;
  }
  if (cell == nullptr) {
    std::string known;
    for (const CellRecord& c : suite->cells)
      absl::StrAppend(&known, known.empty() ? "" : ", ", CellKey(c));
    return InvalidRequestField(
        "cell", absl::StrCat("\"", req.cell(), "\" is not a cell of ", name, " (", known, ")"));
  }
  size_t spec_index = 0;
  while (suite->specs[spec_index].name != cell->spec) ++spec_index;  // CreateSuite checked it

  v1::GetCellHistoryResponse out;
  out.set_suite(absl::StrCat("suites/", name));
  *out.mutable_cell() = ApiCell(*cell);
  AB_ASSIGN_OR_RETURN(const std::vector<RunRecord> recent, store_.RecentRuns(name, max_runs));
  for (const RunRecord& r : recent) {
    AB_ASSIGN_OR_RETURN(const RunInfo info, runs_.GetRun(r.id));
    const RunJobInfo& job = info.jobs[spec_index];
    if (job.state != JobState::kSucceeded) continue;
    AB_ASSIGN_OR_RETURN(const JobResults results, results_.Open(job.job_id));
    AB_ASSIGN_OR_RETURN(const int algorithm, results.Algorithm(cell->algorithm, "cell"));
    CurvesQuery q;
    q.algorithms = {algorithm};
    q.curve.metric = cell->metric;
    q.curve.quantiles = {0.5};
    q.curve.at = {cell->checkpoint};
    q.curve.ci_level = kHistoryCiLevel;
    AB_ASSIGN_OR_RETURN(const CurvesResult curves, results_.Curves(results, q));
    const AlgorithmCurve& curve = curves.curves.at(0).curve;
    v1::CellHistoryPoint* p = out.add_points();
    p->set_run(absl::StrCat("runs/", r.id));
    p->set_slot(r.slot);
    p->set_code_version(r.code_version);
    p->set_platform_digest(Hex16(r.platform_digest));
    *p->mutable_create_time() = TimestampMs(r.create_time_ms);
    p->set_blessed(!info.blessings.empty());
    p->set_trials(curve.trials);
    p->set_median(curve.quantiles.at(0).at(0));
    p->set_median_lo(curve.median_lo.at(0));
    p->set_median_hi(curve.median_hi.at(0));
    AB_ASSIGN_OR_RETURN(
        const std::optional<double> ratio,
        RunSpeedRatio(db_, *suite, *cell, job.job_id, *results.experiment, algorithm));
    p->set_speed_ratio(ratio.value_or(0.0));
  }
  AB_RETURN_IF_ERROR(MarkLevels(
      &out, [](const v1::CellHistoryPoint& p) { return std::isfinite(p.median()); },
      [](const v1::CellHistoryPoint& p) { return p.median(); },
      [](v1::CellHistoryPoint* p, bool change, double level) {
        p->set_median_level_change(change);
        p->set_median_level(level);
      }));
  AB_RETURN_IF_ERROR(MarkLevels(
      &out, [](const v1::CellHistoryPoint& p) { return p.speed_ratio() > 0; },
      [](const v1::CellHistoryPoint& p) { return p.speed_ratio(); },
      [](v1::CellHistoryPoint* p, bool change, double level) {
        p->set_speed_level_change(change);
        p->set_speed_level(level);
      }));
  return out;
}

namespace {

v1::SpeedVerdict ApiSpeed(const CellSpeed& s) {
  v1::SpeedVerdict out;
  out.set_reference_arm(s.reference_arm);
  if (!s.comparison) {
    out.set_verdict(v1::SpeedVerdict::UNMEASURED);
    out.set_reason(s.unmeasured);
    return out;
  }
  const regress::SpeedComparison& c = *s.comparison;
  switch (c.verdict) {
    case regress::SpeedVerdict::kSame:
      out.set_verdict(v1::SpeedVerdict::SAME);
      break;
    case regress::SpeedVerdict::kFaster:
      out.set_verdict(v1::SpeedVerdict::FASTER);
      break;
    case regress::SpeedVerdict::kSlower:
      out.set_verdict(v1::SpeedVerdict::SLOWER);
      break;
  }
  out.set_reason(c.reason);
  out.set_factor(c.factor);
  out.set_factor_lo(c.factor_lo);
  out.set_factor_hi(c.factor_hi);
  out.set_p_value(c.p_value);
  out.set_threshold(c.threshold);
  out.set_alpha(c.alpha);
  out.set_baseline_blocks(c.baseline_blocks);
  out.set_candidate_blocks(c.candidate_blocks);
  return out;
}

}  // namespace

absl::StatusOr<v1::CompareRunsResponse> RegressApi::CompareRuns(const v1::CompareRunsRequest& req) {
  RunCompareQuery q;
  AB_ASSIGN_OR_RETURN(q.run, RunFromName(req.run(), "run"));
  if (!req.baseline().empty()) {
    AB_ASSIGN_OR_RETURN(q.baseline, RunFromName(req.baseline(), "baseline"));
  }
  if (!req.baseline_code_version().empty() && !req.baseline().empty()) {
    return InvalidRequestField("baseline_code_version",
                               "give a baseline run or a baseline code version, not both");
  }
  q.baseline_code_version = req.baseline_code_version();
  if (req.resamples() < 0 || req.resamples() > ResultQueries::kMaxResamples) {
    return InvalidRequestField("resamples", absl::StrCat(req.resamples(), " is outside [0, ",
                                                         ResultQueries::kMaxResamples, "]"));
  }
  if (req.resamples() != 0) q.resamples = req.resamples();
  if (req.bootstrap_seed() != 0) q.bootstrap_seed = req.bootstrap_seed();
  AB_ASSIGN_OR_RETURN(const RunComparison compared,
                      CompareRunCells(db_, &store_, &runs_, &results_, q));
  const RunComparison* c = &compared;
  v1::CompareRunsResponse out;
  out.set_run(absl::StrCat("runs/", c->run.record.id));
  out.set_baseline(absl::StrCat("runs/", c->baseline.record.id));
  out.set_run_code_version(c->run.record.code_version);
  out.set_baseline_code_version(c->baseline.record.code_version);
  out.set_same_platform(c->run.record.platform_digest == c->baseline.record.platform_digest);
  out.set_resamples(q.resamples);
  out.set_bootstrap_seed(q.bootstrap_seed);
  for (size_t i = 0; i < c->cells.size(); ++i) {
    const regress::CellComparison& r = c->cells[i];
    v1::CellVerdict* v = out.add_cells();
    *v->mutable_cell() = ApiCell(c->suite.cells[i]);
    v1::CellVerdict::Verdict verdict = v1::CellVerdict::VERDICT_UNSPECIFIED;
    (void)v1::CellVerdict::Verdict_Parse(regress::VerdictName(r.verdict), &verdict);
    v->set_verdict(verdict);
    v->set_reason(c->damaged_trials[i] == 0 ? r.reason
                                            : absl::StrCat(r.reason, " (", c->damaged_trials[i],
                                                           " damaged stored trials left out)"));
    v->set_common_trials(r.common_trials);
    v->set_identical_trials(r.identical_trials);
    v->set_changed_trials(static_cast<int64_t>(r.changed_trials.size()));
    for (size_t k = 0; k < r.changed_trials.size() && k < kMaxListedChangedTrials; ++k) {
      v->add_first_changed_trials(r.changed_trials[k]);
    }
    v->set_only_baseline(r.only_baseline);
    v->set_only_candidate(r.only_candidate);
    if (r.first_difference) {
      v->set_localised(true);
      v->set_first_difference_trial(r.first_difference->trial);
      v->set_first_difference_step(r.first_difference->step);
      v->set_first_difference_series(r.first_difference->series);
    }
    v->set_baseline_median(r.baseline_median);
    v->set_candidate_median(r.candidate_median);
    v->set_median_difference(r.median_difference);
    v->set_ci_lo(r.ci_lo);
    v->set_ci_hi(r.ci_hi);
    v->set_margin(r.margin);
    v->set_wilcoxon_p(r.wilcoxon_p);
    v->set_q_value(r.q_value);
    v->set_tost_p(r.tost_p);
    v->set_baseline_failed(r.baseline_failed);
    v->set_candidate_failed(r.candidate_failed);
    v->set_fisher_p(r.fisher_p);
    v->set_fisher_q(r.fisher_q);
    v->set_trials_to_resolve(r.trials_to_resolve);
    *v->mutable_speed() = ApiSpeed(c->speed[i]);
  }
  return out;
}

namespace {

class RegressService final : public v1::Regress::Service {
 public:
  RegressService(Store* store, JobManager* jobs) : api_(store, jobs) {}

  grpc::Status CreateSuite(grpc::ServerContext*, const v1::CreateSuiteRequest* req,
                           v1::Suite* resp) override {
    return Reply(api_.CreateSuite(*req), resp);
  }
  grpc::Status GetSuite(grpc::ServerContext*, const v1::GetSuiteRequest* req,
                        v1::Suite* resp) override {
    return Reply(api_.GetSuite(*req), resp);
  }
  grpc::Status ListSuites(grpc::ServerContext*, const v1::ListSuitesRequest* req,
                          v1::ListSuitesResponse* resp) override {
    return Reply(api_.ListSuites(*req), resp);
  }
  grpc::Status StartRun(grpc::ServerContext*, const v1::StartRunRequest* req,
                        v1::Run* resp) override {
    return Reply(api_.StartRun(*req), resp);
  }
  grpc::Status GetRun(grpc::ServerContext*, const v1::GetRunRequest* req, v1::Run* resp) override {
    return Reply(api_.GetRun(*req), resp);
  }
  grpc::Status ListRuns(grpc::ServerContext*, const v1::ListRunsRequest* req,
                        v1::ListRunsResponse* resp) override {
    return Reply(api_.ListRuns(*req), resp);
  }
  grpc::Status BlessRun(grpc::ServerContext*, const v1::BlessRunRequest* req,
                        v1::Blessing* resp) override {
    return Reply(api_.BlessRun(*req), resp);
  }
  grpc::Status GetCellHistory(grpc::ServerContext*, const v1::GetCellHistoryRequest* req,
                              v1::GetCellHistoryResponse* resp) override {
    return Reply(api_.GetCellHistory(*req), resp);
  }
  grpc::Status CompareRuns(grpc::ServerContext*, const v1::CompareRunsRequest* req,
                           v1::CompareRunsResponse* resp) override {
    return Reply(api_.CompareRuns(*req), resp);
  }

 private:
  template <typename T>
  static grpc::Status Reply(absl::StatusOr<T> r, T* resp) {
    if (!r.ok()) return ToGrpcStatus(r.status());
    *resp = std::move(*r);
    return grpc::Status::OK;
  }
  RegressApi api_;
};

}  // namespace

std::unique_ptr<grpc::Service> MakeService(Store* store, JobManager* jobs) {
  return std::make_unique<RegressService>(store, jobs);
}

}  // namespace regress_api
}  // namespace alicebench
