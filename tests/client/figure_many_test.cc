// RenderFigure with many algorithms (a sweep): every line its own colour and dash combination,
// one key in columns in a strip below the panels, no bands; with few algorithms the key stays
// in the panels with the bands. Checks the gnuplot script, and the PNG's height when gnuplot is
// installed.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/figure.h"

namespace alicebench {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using ::testing::Not;

bool HasGnuplot() {
  const char* path = std::getenv("PATH");
  std::istringstream dirs(path ? path : "");
  std::string d;
  while (std::getline(dirs, d, ':')) {
    if (!d.empty() && ::access((fs::path(d) / "gnuplot").c_str(), X_OK) == 0) return true;
  }
  return false;
}

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

size_t Count(const std::string& s, const std::string& what) {
  size_t n = 0;
  for (size_t at = s.find(what); at != std::string::npos; at = s.find(what, at + 1)) ++n;
  return n;
}

// `algorithms` labelled like the points of a sweep, with curves of regret_path and
// state_norm2 (quartiles and median at 50 steps).
void Curves(int algorithms, v1::ReportInfo* info, std::vector<v1::GetCurvesResponse>* out) {
  info->set_name("many");
  info->set_horizon(50);
  info->set_trials(4);
  for (int a = 0; a < algorithms; ++a) {
    info->add_algorithms()->set_label(absl::StrCat("alice[gamma=", 1.1 + 0.05 * a, "]"));
  }
  for (v1::Metric m : {v1::REGRET_PATH, v1::STATE_NORM2}) {
    v1::GetCurvesResponse r;
    r.set_metric(m);
    for (int a = 0; a < algorithms; ++a) {
      v1::AlgorithmCurve* c = r.add_curves();
      c->set_label(info->algorithms(a).label());
      c->set_trials(4);
      c->mutable_outcomes()->set_ok(4);
      for (double q : {0.25, 0.5, 0.75}) {
        v1::QuantileSeries* s = c->add_quantiles();
        s->set_q(q);
        for (int k = 1; k <= 50; ++k) s->add_values((1 + 0.1 * a) * k * (0.5 + q));
      }
      for (int k = 1; k <= 50; ++k) c->add_steps(k);
    }
    out->push_back(r);
  }
}

class FigureManyTest : public ::testing::Test {
 protected:
  void SetUp() override {
    std::random_device rd;
    dir_ = fs::temp_directory_path() / absl::StrCat("alicebench-figure-", getpid(), "-", rd());
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  fs::path dir_;
};

TEST_F(FigureManyTest, ThirtyAlgorithmsGetDistinctStylesAndOneKeyBelowThePanels) {
  if (!HasGnuplot()) GTEST_SKIP() << "gnuplot is not installed";
  v1::ReportInfo info;
  std::vector<v1::GetCurvesResponse> curves;
  Curves(30, &info, &curves);
  FigureOptions opt;
  opt.output = (dir_ / "many.png").string();
  const absl::Status st = RenderFigure(info, curves, opt);
  ASSERT_TRUE(st.ok()) << st;
  const std::string gp = Slurp(dir_ / "many.gp");
  EXPECT_THAT(gp, Not(HasSubstr("filledcurves")));
  EXPECT_THAT(gp, HasSubstr("no bands"));
  EXPECT_EQ(Count(gp, "set key center center horizontal"), 1u);
  // The strip's plot: one entry per algorithm, each style once.
  const size_t strip = gp.find("plot NaN");
  ASSERT_NE(strip, std::string::npos);
  EXPECT_EQ(Count(gp.substr(strip), "NaN with lines"), 30u);
  std::set<std::string> styles;
  for (size_t at = gp.find(" dt ", strip); at != std::string::npos; at = gp.find(" dt ", at + 1)) {
    styles.insert(gp.substr(at, gp.find(" title", at) - at));
  }
  EXPECT_EQ(styles.size(), 30u);
  for (int a = 0; a < 30; ++a) EXPECT_THAT(gp, HasSubstr(info.algorithms(a).label()));
  // The figure grew by the key's strip: the PNG's height (IHDR, big-endian at byte 20).
  const std::string png = Slurp(opt.output);
  ASSERT_GT(png.size(), 24u);
  const uint32_t height = (static_cast<uint8_t>(png[20]) << 24) |
                          (static_cast<uint8_t>(png[21]) << 16) |
                          (static_cast<uint8_t>(png[22]) << 8) | static_cast<uint8_t>(png[23]);
  EXPECT_GT(height, static_cast<uint32_t>(opt.height));
}

TEST_F(FigureManyTest, FewAlgorithmsKeepTheKeyInThePanelsAndTheBands) {
  if (!HasGnuplot()) GTEST_SKIP() << "gnuplot is not installed";
  v1::ReportInfo info;
  std::vector<v1::GetCurvesResponse> curves;
  Curves(8, &info, &curves);
  FigureOptions opt;
  opt.output = (dir_ / "few.png").string();
  const absl::Status st = RenderFigure(info, curves, opt);
  ASSERT_TRUE(st.ok()) << st;
  const std::string gp = Slurp(dir_ / "few.gp");
  EXPECT_THAT(gp, HasSubstr("set key top left"));
  EXPECT_EQ(Count(gp, "filledcurves"), 16u);  // a band per algorithm and panel
  EXPECT_THAT(gp, Not(HasSubstr("plot NaN")));
}

}  // namespace
}  // namespace alicebench
