// The two-panel figure of a job's curves, drawn by gnuplot: per algorithm a median line and a
// quantile band, one colour each; the title and the key state the cost convention and which
// algorithms are oracle-informed (SPEC section 2).
#ifndef ALICEBENCH_CLIENT_FIGURE_H_
#define ALICEBENCH_CLIENT_FIGURE_H_

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "alicebench/v1/service.pb.h"

namespace alicebench {

struct FigureOptions {
  std::string output;                   // ends in .png or .svg
  v1::Metric regret = v1::REGRET_PATH;  // left panel; the right one is state_norm2
  bool log_x = false;
  bool log_y = false;  // on each panel whose plotted values are all > 0 (others stay linear)
  int width = 1400, height = 560;   // pixels
  std::string gnuplot = "gnuplot";  // the program, looked up on PATH
};

// Writes <output stem>.gp (a gnuplot script) and <output stem>.dat (its data) next to
// `output` and runs gnuplot on them: per algorithm a median line and a band between the
// lowest and highest quantile requested (the quartiles by default), one colour each, for the
// regret metric and for ||x_k||_2 when `curves` has them (the paper's Figs. 1-2). The title
// names `info`'s experiment, horizon and convention.
// FailedPrecondition when gnuplot is missing, Internal when it fails (its stderr included),
// InvalidArgument for an unknown extension or when no curve can be drawn.
absl::Status RenderFigure(const v1::ReportInfo& info,
                          const std::vector<v1::GetCurvesResponse>& curves,
                          const FigureOptions& options);

}  // namespace alicebench

#endif  // ALICEBENCH_CLIENT_FIGURE_H_
