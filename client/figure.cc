#include "client/figure.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <sstream>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "client/report.h"

extern char** environ;

namespace alicebench {
namespace {

// An error message quotes at most this much of gnuplot's stderr.
constexpr size_t kMaxStderrInMessage = 2000;

// Colour-blind-safe qualitative palette (Okabe and Ito 2008), then a few more distinct hues.
constexpr const char* kPalette[] = {"#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00",
                                    "#56B4E9", "#000000", "#F0E442", "#8C564B", "#7F7F7F"};

// Up to this many algorithms the key sits inside each panel (top left) and every median has its
// quantile band. Beyond it (a sweep: 12-64 curves) one key in columns fills a strip across the
// whole figure below the panels (a plot of its own, so its columns may use the full width), the
// figure grows by its height, and the bands are left out: a dozen overlapping translucent bands
// hide every line.
constexpr int kMaxInPanelKey = 8;
// gnuplot's predefined dash types 1 (solid) to 5: with the palette, 50 distinct colour and dash
// combinations, colour fastest (so neighbouring sweep points differ in colour).
constexpr int kDashTypes = 5;
// The key strip, in pixels at its font (',9', measured on pngcairo): a character's width (a bit
// more than measured, 7.4), one row's height (measured 13.7), a line sample with its gaps; and
// the room the multiplot title takes at the top and the note on +inf at the bottom.
constexpr double kKeyCharPixels = 7.5;
constexpr double kKeyRowPixels = 15.0;
constexpr double kKeySamplePixels = 90.0;
constexpr double kTitlePixels = 30.0;
constexpr double kNotePixels = 20.0;

// Algorithm a's line colour, and its dash type and colour as gnuplot options.
std::string Colour(int a) { return kPalette[static_cast<size_t>(a) % std::size(kPalette)]; }
std::string LineStyle(int a) {
  const size_t dash = static_cast<size_t>(a) / std::size(kPalette) % kDashTypes + 1;
  return absl::StrCat("dt ", dash, " lc rgb '", Colour(a), "'");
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

std::string MetricAxisLabel(v1::Metric m, v1::Cost::Convention c) {
  switch (m) {
    case v1::REGRET_AVG:
      return absl::StrCat("regret R_avg(k) = sum c_t - k J*  (", ConventionName(c), " cost)");
    case v1::CUM_COST:
      return absl::StrCat("cumulative cost  (", ConventionName(c), ")");
    case v1::STATE_NORM2:
      return "||x_k||_2";
    case v1::STATE_NORM_INF:
      return "||x_k||_inf";
    case v1::INPUT_NORM2:
      return "||u_{k-1}||_2";
    default:
      return absl::StrCat("pathwise regret R_path(k)  (", ConventionName(c), " cost)");
  }
}

// The key entry: the label, "[oracle]" when the algorithm was told the true A or the true
// estimation error (so it cannot pass for an honest one in a figure either), and how many
// trials failed when any did.
std::string KeyTitle(const v1::AlgorithmCurve& c) {
  const int64_t failed = c.outcomes().diverged() + c.outcomes().algorithm_failed();
  const std::string label = OracleInformed(c.contract()) ? c.label() + " [oracle]" : c.label();
  if (failed == 0) return label;
  return absl::StrCat(label, " (", failed, " of ", c.trials(), " failed)");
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
  std::vector<char*> argv = {const_cast<char*>(program.c_str()), const_cast<char*>(script.c_str()),
                             nullptr};
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, program.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    if (rc == ENOENT) {
      return absl::FailedPreconditionError(absl::StrCat(
          "gnuplot: '", program, "' not found on PATH (install gnuplot-nox to draw figures)"));
    }
    return absl::InternalError(
        absl::StrCat("gnuplot: cannot start '", program, "': ", std::strerror(rc)));
  }
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return absl::InternalError("gnuplot: waitpid failed");
  }
  if (WIFEXITED(status)) return WEXITSTATUS(status);
  return absl::InternalError(absl::StrCat("gnuplot: killed by signal ", WTERMSIG(status)));
}

}  // namespace

absl::Status RenderFigure(const v1::ReportInfo& info,
                          const std::vector<v1::GetCurvesResponse>& curves,
                          const FigureOptions& options) {
  namespace fs = std::filesystem;
  const fs::path out(options.output);
  std::string ext = out.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext != ".png" && ext != ".svg") {
    return absl::InvalidArgumentError(
        absl::StrCat("output: '", options.output, "' must end in .png or .svg"));
  }
  if (options.width < 100 || options.height < 100 || options.width > 20000 ||
      options.height > 20000) {
    return absl::InvalidArgumentError("figure size: width and height must be in [100, 20000]");
  }

  // The panels: the regret metric, then ||x||_2, each when present with a median.
  std::vector<const v1::GetCurvesResponse*> panels;
  std::vector<v1::Metric> wanted = {options.regret};
  if (options.regret != v1::STATE_NORM2) wanted.push_back(v1::STATE_NORM2);  // not twice
  for (v1::Metric want : wanted) {
    for (const v1::GetCurvesResponse& r : curves) {
      if (r.metric() == want && QuantileIndex(r, 0.5) >= 0) {
        panels.push_back(&r);
        break;
      }
    }
  }
  if (panels.empty()) {
    return absl::InvalidArgumentError(absl::StrCat("curves: none for ", MetricName(options.regret),
                                                   " or state_norm2 with a median"));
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
    if (std::isfinite(v)) return FullNumber(v);
    any_nonfinite = true;
    return std::string("NaN");
  };
  int64_t min_trials = std::numeric_limits<int64_t>::max(), max_trials = 0;
  // A log y axis needs positive data: gnuplot refuses a panel with no positive value.
  std::vector<bool> positive(panels.size(), true);
  for (size_t p = 0; p < panels.size(); ++p) {
    const v1::GetCurvesResponse& r = *panels[p];
    const std::vector<double> qs = CurveQuantiles(r);
    const auto [lo_it, hi_it] = std::minmax_element(qs.begin(), qs.end());
    const int qm = QuantileIndex(r, 0.5);
    const int ql = static_cast<int>(lo_it - qs.begin());
    const int qh = static_cast<int>(hi_it - qs.begin());
    for (const v1::AlgorithmCurve& c : r.curves()) {
      min_trials = std::min(min_trials, c.trials());
      max_trials = std::max(max_trials, c.trials());
      data << "# " << MetricName(r.metric()) << " " << c.label() << ": step median q" << qs[ql]
           << " q" << qs[qh] << "\n";
      for (int s = 0; s < c.steps_size(); ++s) {
        for (int q : {qm, ql, qh}) {
          const double v = c.quantiles(q).values(s);
          if (std::isfinite(v) && v <= 0.0) positive[p] = false;
        }
        data << c.steps(s) << ' ' << gp_num(c.quantiles(qm).values(s)) << ' '
             << gp_num(c.quantiles(ql).values(s)) << ' ' << gp_num(c.quantiles(qh).values(s))
             << '\n';
      }
      data << "\n\n";
    }
  }
  data.close();
  if (!data) return absl::DataLossError(absl::StrCat(data_path, ": write failed"));

  const std::string& name = info.name();
  const std::string trials = min_trials == max_trials
                                 ? absl::StrCat(max_trials, " trials")
                                 : absl::StrCat(min_trials, "-", max_trials, " trials");
  // Many algorithms: one key in columns below both panels (see kMaxInPanelKey).
  int algorithms = 0;
  size_t longest = 0;
  for (const v1::GetCurvesResponse* r : panels) {
    algorithms = std::max(algorithms, r->curves_size());
    for (const v1::AlgorithmCurve& c : r->curves()) longest = std::max(longest, KeyTitle(c).size());
  }
  const bool key_below = algorithms > kMaxInPanelKey;
  int height = options.height;
  // When key_below, as fractions of the height: the note's strip at the bottom (if any), the
  // key's strip above it, the panels above both, under the title.
  double note_size = 0.0, key_size = 0.0, title_size = 0.0;
  int key_columns = 1;
  if (key_below) {
    const double entry = kKeySamplePixels + kKeyCharPixels * static_cast<double>(longest);
    key_columns = std::clamp(static_cast<int>(0.95 * options.width / entry), 1, algorithms);
    const int rows = (algorithms + key_columns - 1) / key_columns;
    const double key_pixels = kKeyRowPixels * (rows + 1);
    const double note_pixels = any_nonfinite ? kNotePixels : 0.0;
    height = options.height + static_cast<int>(key_pixels + note_pixels);
    note_size = note_pixels / height;
    key_size = key_pixels / height;
    title_size = kTitlePixels / height;
  }
  std::ostringstream gp;
  gp << "# Written by alicebench (client/figure.cc); rerun with: gnuplot " << script_path << "\n";
  gp << "set encoding utf8\n";
  if (ext == ".svg") {
    gp << "set terminal svg size " << options.width << "," << height
       << " dynamic noenhanced font 'sans,12' background '#ffffff'\n";
  } else {
    // pngcairo (antialiased, transparency) when this gnuplot has it, the libgd png otherwise.
    gp << "if (strstrt(GPVAL_TERMINALS, 'pngcairo') > 0) {\n"
       << "  set terminal pngcairo size " << options.width << "," << height
       << " noenhanced font 'sans,11' background '#ffffff'\n"
       << "} else {\n"
       << "  set terminal png size " << options.width << "," << height
       << " noenhanced background '#ffffff'\n"
       << "}\n";
  }
  gp << "set output " << GpQuote(options.output) << "\n";
  gp << "set datafile missing 'NaN'\n";
  // With key_below the panels have none: the strip below draws the one key.
  gp << (key_below ? "unset key\n" : "set key top left opaque box\n");
  gp << "set grid lc rgb '#dddddd'\n";
  gp << "set border lc rgb '#444444'\n";
  gp << "set xlabel 'step k'\n";
  if (options.log_x) gp << "set logscale x\n";
  // The axis spans the checkpoints exactly (gnuplot would round a log axis up to a decade).
  int64_t first_step = std::numeric_limits<int64_t>::max(), last_step = 0;
  for (const v1::GetCurvesResponse* r : panels) {
    for (const v1::AlgorithmCurve& c : r->curves()) {
      if (c.steps().empty()) continue;
      first_step = std::min(first_step, c.steps(0));
      last_step = std::max(last_step, c.steps(c.steps_size() - 1));
    }
  }
  if (last_step > first_step) gp << "set xrange [" << first_step << ":" << last_step << "]\n";
  const std::vector<double> band = CurveQuantiles(*panels[0]);
  const double band_lo = *std::min_element(band.begin(), band.end());
  const double band_hi = *std::max_element(band.begin(), band.end());
  char band_text[96];
  if (key_below) {
    std::snprintf(band_text, sizeof band_text, "median across trials (%d algorithms: no bands)",
                  algorithms);
  } else {
    std::snprintf(band_text, sizeof band_text, "median, band %g-%g%% across trials", 100 * band_lo,
                  100 * band_hi);
  }
  const std::string title =
      absl::StrCat(name.empty() ? "alicebench" : name, ": ", trials, ", T = ", info.horizon(), ", ",
                   ConventionName(info.convention()), " cost; ", band_text);
  if (any_nonfinite) {
    gp << "set label 1 'Where a line or band stops, that quantile is +inf: failed trials rank "
          "worst from their failure step on.' at screen 0.01, screen "
       << (key_below ? 0.3 * note_size : 0.015) << " font ',9'\n";
    if (!key_below) gp << "set bmargin 4\n";
  }
  if (key_below) {
    // Placed by hand: the panels side by side above the key's strip.
    gp << "set multiplot title " << GpQuote(title) << "\n";
  } else if (panels.size() > 1) {
    gp << "set multiplot layout 1," << panels.size() << " title " << GpQuote(title) << "\n";
  } else {
    gp << "set title " << GpQuote(title) << "\n";
  }
  int index = 0;
  for (size_t p = 0; p < panels.size(); ++p) {
    const v1::GetCurvesResponse* r = panels[p];
    const bool log_y = options.log_y && positive[p];
    if (options.log_y) gp << (log_y ? "set logscale y\n" : "unset logscale y\n");
    gp << "set ylabel "
       << GpQuote(absl::StrCat(MetricAxisLabel(r->metric(), info.convention()),
                               options.log_y && !log_y ? "  (linear: values <= 0)" : ""))
       << "\n";
    if (key_below) {
      const double w = 1.0 / static_cast<double>(panels.size());
      gp << "set origin " << w * static_cast<double>(p) << ", " << note_size + key_size << "\n"
         << "set size " << w << ", " << 1.0 - note_size - key_size - title_size << "\n";
    }
    gp << "plot ";
    std::vector<std::string> parts;
    for (int a = 0; a < r->curves_size(); ++a, ++index) {
      if (!key_below) {
        parts.push_back(absl::StrCat(GpQuote(data_path), " index ", index,
                                     " using 1:3:4 with filledcurves fs transparent solid 0.2 "
                                     "noborder lc rgb '",
                                     Colour(a), "' notitle"));
      }
      parts.push_back(absl::StrCat(parts.empty() ? GpQuote(data_path) : std::string("''"),
                                   " index ", index, " using 1:2 with lines lw ",
                                   key_below ? "1.5 " : "2 ", LineStyle(a), " title ",
                                   GpQuote(KeyTitle(r->curves(a)))));
    }
    gp << absl::StrJoin(parts, ", \\\n     ") << "\n";
  }
  if (key_below) {
    // The key's strip: a plot of nothing whose entries are the panels' lines.
    gp << "set origin 0, " << note_size << "\nset size 1, " << key_size << "\n"
       << "unset title\nunset xlabel\nunset ylabel\nunset border\nunset tics\nunset grid\n"
       << "unset logscale\nunset label\nset xrange [0:1]\nset yrange [0:1]\n"
       << "set lmargin 0\nset rmargin 0\nset tmargin 0\nset bmargin 0\n"
       << "set key center center horizontal Left reverse maxcols " << key_columns
       << " samplen 3 spacing 1 font ',9' box\n";
    std::vector<std::string> parts;
    for (int a = 0; a < panels[0]->curves_size(); ++a) {
      parts.push_back(absl::StrCat("NaN with lines lw 1.5 ", LineStyle(a), " title ",
                                   GpQuote(KeyTitle(panels[0]->curves(a)))));
    }
    gp << "plot " << absl::StrJoin(parts, ", \\\n     ") << "\n";
  }
  if (key_below || panels.size() > 1) gp << "unset multiplot\n";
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
    return absl::InternalError(
        absl::StrCat("gnuplot failed (exit ", *rc, ") on ", script_path, ": ", err));
  }
  if (!fs::exists(out, ec) || fs::file_size(out, ec) == 0) {
    return absl::InternalError(
        absl::StrCat("gnuplot wrote no figure to ", options.output, err.empty() ? "" : ": ", err));
  }
  return absl::OkStatus();
}

}  // namespace alicebench
