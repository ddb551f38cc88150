#include "server/compacted.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "server/errors.h"
#include "worker/common/fnv.h"

namespace alicebench {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// "ABCV" (curve) and "ABCT" (cell values), then a format version.
constexpr uint32_t kCurveMagic = 0x56434241;
constexpr uint32_t kCellMagic = 0x54434241;
constexpr uint32_t kFormatVersion = 1;
// A corrupt length must not ask for a huge allocation: no experiment has more checkpoints than
// the spec's horizon cap, nor more quantile levels than GetCurves accepts.
constexpr uint64_t kMaxLength = uint64_t{1} << 28;

void PutU64(std::string* out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<char>((v >> (8 * i)) & 0xff));
}
void PutF64(std::string* out, double v) { PutU64(out, std::bit_cast<uint64_t>(v)); }
void PutDoubles(std::string* out, const std::vector<double>& v) {
  for (double x : v) PutF64(out, x);
}

// The checksum trails the blob: FNV-1a over every byte before it.
void Seal(std::string* out) { PutU64(out, FnvBytes(*out)); }

class Reader {
 public:
  // Checks the checksum and the magic; `what` prefixes every error.
  Reader(std::string_view blob, uint32_t magic, const char* what) : what_(what) {
    if (blob.size() < 24) {
      error_ = "too short";
      return;
    }
    const std::string_view body = blob.substr(0, blob.size() - 8);
    data_ = blob.substr(blob.size() - 8);
    if (U64() != FnvBytes(body)) {
      error_ = "checksum mismatch";
      return;
    }
    data_ = body;
    const uint64_t head = U64();
    if (static_cast<uint32_t>(head) != magic) error_ = "bad magic";
    if ((head >> 32) != kFormatVersion) error_ = absl::StrCat("unknown version ", head >> 32);
  }
  uint64_t U64() {
    if (data_.size() < 8) {
      if (error_.empty()) error_ = "truncated";
      data_ = {};
      return 0;
    }
    uint64_t v = 0;
    for (int i = 0; i < 8; ++i) v |= uint64_t{static_cast<unsigned char>(data_[i])} << (8 * i);
    data_.remove_prefix(8);
    return v;
  }
  double F64() { return std::bit_cast<double>(U64()); }
  // A length, refused past kMaxLength or past what is left (8 bytes per element at least).
  uint64_t Length() {
    const uint64_t n = U64();
    if (n > kMaxLength || n > data_.size() / 8) {
      if (error_.empty()) error_ = absl::StrCat("bad length ", n);
      data_ = {};
      return 0;
    }
    return n;
  }
  std::vector<double> Doubles(uint64_t n) {
    std::vector<double> v;
    if (n > data_.size() / 8) {
      if (error_.empty()) error_ = "truncated";
      return v;
    }
    v.reserve(n);
    for (uint64_t i = 0; i < n; ++i) v.push_back(F64());
    return v;
  }
  absl::Status Finish() {
    if (error_.empty() && !data_.empty()) error_ = "trailing bytes";
    if (error_.empty()) return absl::OkStatus();
    return absl::DataLossError(absl::StrCat(what_, ": ", error_));
  }
  bool ok() const { return error_.empty(); }

 private:
  const char* what_;
  std::string_view data_;
  std::string error_;
};

absl::Status NotCovered(const std::string& field, const std::string& what) {
  return WithField(
      WithReason(absl::FailedPreconditionError(absl::StrCat(field, ": ", what)), kReasonCompacted),
      field);
}

}  // namespace

CurveRequest MaterialisedCurveRequest() { return CurveRequest{}; }

std::string EncodeCurve(const AlgorithmCurve& c, const CurveRequest& req) {
  std::string out;
  PutU64(&out, uint64_t{kFormatVersion} << 32 | kCurveMagic);
  PutU64(&out, req.quantiles.size());
  PutDoubles(&out, req.quantiles);
  PutF64(&out, req.ci_level);
  PutU64(&out, c.median_lo.size());  // the checkpoints (the steps are the Experiment's)
  PutU64(&out, static_cast<uint64_t>(c.trials));
  PutU64(&out, static_cast<uint64_t>(c.outcomes.ok));
  PutU64(&out, static_cast<uint64_t>(c.outcomes.diverged));
  PutU64(&out, static_cast<uint64_t>(c.outcomes.algorithm_failed));
  for (const std::vector<double>& q : c.quantiles) PutDoubles(&out, q);
  PutDoubles(&out, c.median_lo);
  PutDoubles(&out, c.median_hi);
  Seal(&out);
  return out;
}

absl::StatusOr<StoredCurve> DecodeCurve(std::string_view blob) {
  Reader r(blob, kCurveMagic, "compacted curve");
  StoredCurve s;
  if (r.ok()) {
    s.levels = r.Doubles(r.Length());
    s.ci_level = r.F64();
    const uint64_t k = r.Length();
    s.curve.trials = static_cast<int64_t>(r.U64());
    s.curve.outcomes.ok = static_cast<int64_t>(r.U64());
    s.curve.outcomes.diverged = static_cast<int64_t>(r.U64());
    s.curve.outcomes.algorithm_failed = static_cast<int64_t>(r.U64());
    for (size_t q = 0; q < s.levels.size() && r.ok(); ++q) {
      s.curve.quantiles.push_back(r.Doubles(k));
    }
    s.curve.median_lo = r.Doubles(k);
    s.curve.median_hi = r.Doubles(k);
  }
  if (absl::Status st = r.Finish(); !st.ok()) return st;
  return s;
}

absl::StatusOr<AlgorithmCurve> CurveFromStored(const Experiment& e, int algorithm,
                                               const StoredCurve& stored, const CurveRequest& req) {
  const std::vector<int64_t>& grid = e.checkpoints();
  // DecodeCurve read every series with the same length: that of the median's CI.
  if (stored.curve.median_lo.size() != grid.size()) {
    return absl::DataLossError(absl::StrCat("compacted curve: ", stored.curve.median_lo.size(),
                                            " checkpoints, the job has ", grid.size()));
  }
  auto levels = [&] {
    std::vector<std::string> s;
    for (double q : stored.levels) s.push_back(absl::StrCat(q));
    return absl::StrJoin(s, ", ");
  };
  if (std::bit_cast<uint64_t>(req.ci_level) != std::bit_cast<uint64_t>(stored.ci_level)) {
    return NotCovered("ci_level", absl::StrCat("the job is compacted (retention): its curves are "
                                               "materialised at ci_level ",
                                               stored.ci_level, " only, not ", req.ci_level));
  }
  std::vector<size_t> level_of;  // the stored level of each requested quantile
  for (size_t q = 0; q < req.quantiles.size(); ++q) {
    const auto it = std::find_if(stored.levels.begin(), stored.levels.end(), [&](double l) {
      return std::bit_cast<uint64_t>(l) == std::bit_cast<uint64_t>(req.quantiles[q]);
    });
    if (it == stored.levels.end()) {
      return NotCovered(absl::StrCat("quantiles[", q, "]"),
                        absl::StrCat("the job is compacted (retention): its curves are "
                                     "materialised at the quantiles ",
                                     levels(), " only, not ", req.quantiles[q]));
    }
    level_of.push_back(static_cast<size_t>(it - stored.levels.begin()));
  }
  std::vector<size_t> columns;  // as ComputeCurves resolves req.at (it has checked the steps)
  if (req.at.empty()) {
    for (size_t i = 0; i < grid.size(); ++i) columns.push_back(i);
  } else {
    for (int64_t step : req.at) {
      columns.push_back(
          static_cast<size_t>(std::lower_bound(grid.begin(), grid.end(), step) - grid.begin()));
    }
  }
  AlgorithmCurve c;
  c.label = e.algorithms()[algorithm].label;
  c.contract = e.algorithms()[algorithm].contract;
  c.trials = stored.curve.trials;
  c.outcomes = stored.curve.outcomes;
  c.quantiles.assign(level_of.size(), {});
  for (size_t i : columns) {
    c.steps.push_back(grid[i]);
    for (size_t q = 0; q < level_of.size(); ++q) {
      c.quantiles[q].push_back(stored.curve.quantiles[level_of[q]][i]);
    }
    c.median_lo.push_back(stored.curve.median_lo[i]);
    c.median_hi.push_back(stored.curve.median_hi[i]);
  }
  return c;
}

CellValues CellValuesOf(const std::vector<TrialResult>& trials, int64_t column) {
  CellValues v;
  v.column = column;
  const size_t i = static_cast<size_t>(column);
  for (const TrialResult& r : trials) {
    auto at = [i](const std::vector<double>& s) { return i < s.size() ? s[i] : kNaN; };
    v.trials.push_back({r.trial,
                        {at(r.cum_cost), at(r.cum_comparator_cost), at(r.x_norm2), at(r.x_norminf),
                         at(r.u_norm2)}});
  }
  return v;
}

std::string EncodeCellValues(const CellValues& v) {
  std::string out;
  PutU64(&out, uint64_t{kFormatVersion} << 32 | kCellMagic);
  PutU64(&out, static_cast<uint64_t>(v.column));
  PutU64(&out, v.trials.size());
  for (const auto& [trial, values] : v.trials) {
    PutU64(&out, static_cast<uint64_t>(trial));
    for (double x : values) PutF64(&out, x);
  }
  Seal(&out);
  return out;
}

absl::StatusOr<CellValues> DecodeCellValues(std::string_view blob) {
  Reader r(blob, kCellMagic, "compacted cell values");
  CellValues v;
  if (r.ok()) {
    v.column = static_cast<int64_t>(r.U64());
    const uint64_t n = r.Length();
    for (uint64_t t = 0; t < n && r.ok(); ++t) {
      const int64_t trial = static_cast<int64_t>(r.U64());
      std::array<double, 5> values;
      for (double& x : values) x = r.F64();
      v.trials.push_back({trial, values});
    }
  }
  if (absl::Status st = r.Finish(); !st.ok()) return st;
  if (v.column < 0 || v.column >= static_cast<int64_t>(kMaxLength)) {
    return absl::DataLossError(absl::StrCat("compacted cell values: bad column ", v.column));
  }
  return v;
}

absl::StatusOr<std::vector<TrialResult>> TrialsAtCell(int algorithm, const CellValues& v,
                                                      const std::vector<TrialSummary>& rows) {
  std::map<int64_t, const std::array<double, 5>*> by_trial;
  for (const auto& [trial, values] : v.trials) by_trial[trial] = &values;
  const size_t length = static_cast<size_t>(v.column) + 1;
  std::vector<TrialResult> out;
  out.reserve(rows.size());
  for (const TrialSummary& row : rows) {
    const auto it = by_trial.find(row.trial);
    if (it == by_trial.end()) {
      return absl::DataLossError(absl::StrCat("compacted cell values: no value of trial ",
                                              row.trial, " at column ", v.column));
    }
    TrialResult& r = out.emplace_back();
    r.algorithm = algorithm;
    r.trial = row.trial;
    r.outcome = row.outcome;
    r.failure_step = row.failure_step;
    r.digest = row.digest;
    std::vector<double>* series[] = {&r.cum_cost, &r.cum_comparator_cost, &r.x_norm2, &r.x_norminf,
                                     &r.u_norm2};
    for (size_t s = 0; s < 5; ++s) {
      series[s]->assign(length, 0.0);
      series[s]->back() = (*it->second)[s];
    }
  }
  return out;
}

}  // namespace alicebench
