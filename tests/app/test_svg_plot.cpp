// SVG plots (src/app/svg_plot.h): axis mapping against hand values, tick choice, escaping, and the
// picture's structure (one polyline per series, one marker per drawn point).
#include <catch2/catch.hpp>
#include <cmath>
#include <regex>
#include <string>
#include <vector>

#include "../../src/app/svg_plot.h"

using nerfcl::app::AxisMap;
using nerfcl::app::format_tick;
using nerfcl::app::linear_ticks;
using nerfcl::app::log_ticks;

namespace {

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + what.size())) ++n;
  return n;
}

// The points="..." attribute of every polyline, each as a list of (x, y).
std::vector<std::vector<std::array<double, 2>>> polylines(const std::string& svg) {
  std::vector<std::vector<std::array<double, 2>>> out;
  const std::regex line("<polyline[^>]*points=\"([^\"]*)\"");
  for (auto it = std::sregex_iterator(svg.begin(), svg.end(), line); it != std::sregex_iterator(); ++it) {
    out.emplace_back();
    const std::string points = (*it)[1];
    const std::regex pair("(-?[0-9.]+),(-?[0-9.]+)");
    for (auto p = std::sregex_iterator(points.begin(), points.end(), pair); p != std::sregex_iterator(); ++p)
      out.back().push_back({std::stod((*p)[1]), std::stod((*p)[2])});
  }
  return out;
}

}  // namespace

TEST_CASE("AxisMap maps log and linear ranges onto pixels", "[bench]") {
  const AxisMap log_x(10.0, 1000.0, 0.0, 200.0, true);
  CHECK(log_x(10.0) == Approx(0.0).margin(1e-12));
  CHECK(log_x(100.0) == Approx(100.0));
  CHECK(log_x(1000.0) == Approx(200.0));
  CHECK(log_x(std::sqrt(10.0) * 10.0) == Approx(50.0));   // 10^1.5: half a decade is a quarter of two
  CHECK(log_x(1.0) == Approx(-100.0));                    // outside the range extrapolates
  const AxisMap linear_y(0.0, 40.0, 400.0, 40.0, false);  // y grows upwards: pixels decrease
  CHECK(linear_y(0.0) == Approx(400.0));
  CHECK(linear_y(10.0) == Approx(310.0));
  CHECK(linear_y(40.0) == Approx(40.0));
  CHECK_THROWS(AxisMap(0.0, 10.0, 0.0, 1.0, true));
}

TEST_CASE("log ticks are decades with 2 and 5 subdivisions", "[bench]") {
  // 20..210 s spans log10(10.5) = 1.02 decades; 4% of that each side is a factor 1.099.
  auto ticks = log_ticks(20.0, 210.0);
  CHECK(ticks.lo == Approx(20.0 / std::pow(10.0, 0.04 * std::log10(10.5))));
  CHECK(ticks.hi == Approx(210.0 * std::pow(10.0, 0.04 * std::log10(10.5))));
  REQUIRE(ticks.values.size() == 4);
  const double expected[] = {20, 50, 100, 200};
  for (std::size_t i = 0; i < 4; ++i) CHECK(ticks.values[i] == Approx(expected[i]));

  ticks = log_ticks(0.3, 7.0);
  REQUIRE(ticks.values.size() == 4);
  CHECK(ticks.values.front() == Approx(0.5));
  CHECK(ticks.values.back() == Approx(5.0));

  ticks = log_ticks(2.3, 4.1);  // no 1-2-5 value inside: widened to those around the data
  CHECK(ticks.lo == Approx(2.0));
  CHECK(ticks.hi == Approx(5.0));
  CHECK(ticks.values.size() == 2);

  ticks = log_ticks(5.4, 10.3);  // one inside (10): widened too
  CHECK(ticks.lo == Approx(5.0));
  CHECK(ticks.hi == Approx(20.0));
  CHECK(ticks.values.size() == 3);

  ticks = log_ticks(10.0, 10.0);  // one value: a tick each side
  REQUIRE(ticks.values.size() == 3);
  CHECK(ticks.values[0] == Approx(5.0));
  CHECK(ticks.values[2] == Approx(20.0));

  ticks = log_ticks(3.0, 2e5);  // over 3 decades: decades only
  REQUIRE(ticks.values.size() == 5);
  for (std::size_t i = 0; i < 5; ++i) CHECK(ticks.values[i] == Approx(std::pow(10.0, double(i + 1))));
  CHECK(ticks.lo < 3.0);
  CHECK(ticks.hi > 2e5);

  CHECK_THROWS(log_ticks(0.0, 1.0));
  CHECK_THROWS(log_ticks(5.0, 1.0));
}

TEST_CASE("linear ticks use 1-2-5 steps over a range widened to whole steps", "[bench]") {
  auto ticks = linear_ticks(8.3, 21.7);  // (21.7 - 8.3) / 5 = 2.68 -> step 5
  CHECK(ticks.lo == Approx(5.0));
  CHECK(ticks.hi == Approx(25.0));
  CHECK(ticks.values.size() == 5);

  ticks = linear_ticks(0.0, 1.0);  // 0.2 exactly: no extra step at either end
  REQUIRE(ticks.values.size() == 6);
  CHECK(ticks.values.front() == 0.0);
  CHECK(ticks.values.back() == Approx(1.0));

  ticks = linear_ticks(-3.0, 14.0);  // 3.4 -> 5
  CHECK(ticks.lo == Approx(-5.0));
  CHECK(ticks.hi == Approx(15.0));
  CHECK(ticks.values[1] == 0.0);  // no "-0"

  ticks = linear_ticks(3.0, 3.0);  // 2.7..3.3, step 0.2
  CHECK(ticks.lo == Approx(2.6));
  CHECK(ticks.hi == Approx(3.4));
  CHECK(ticks.values.size() == 5);

  ticks = linear_ticks(10.0, 1010.0);  // 200
  CHECK(ticks.values.size() == 7);
  CHECK(ticks.values.back() == Approx(1200.0));
}

TEST_CASE("tick labels and escaping", "[bench]") {
  CHECK(format_tick(20.0) == "20");
  CHECK(format_tick(2.5) == "2.5");
  CHECK(format_tick(0.05) == "0.05");
  CHECK(format_tick(0.1 + 0.2) == "0.3");
  CHECK(format_tick(1200.0) == "1200");
  CHECK(format_tick(0.0) == "0");
  CHECK(format_tick(-5.0) == "-5");
  CHECK(format_tick(1e-6) == "1e-06");
  CHECK(nerfcl::app::xml_escape("a<b & \"c\" 'd'>") == "a&lt;b &amp; &quot;c&quot; &apos;d&apos;&gt;");
  CHECK(nerfcl::app::xml_escape("plain") == "plain");
}

TEST_CASE("render_svg draws one polyline per series with its points", "[bench]") {
  nerfcl::app::Plot plot;
  plot.title = "PSNR on <Device & Co>";
  plot.x = {"training time (s, log scale)", true};
  plot.y = {"PSNR (dB)", false};
  plot.series = {{"vanilla", {{20, 10.5}, {45, 12.0}, {100, 14.25}}},
                 {"hash <fast> & \"small\"", {{21, 11.0}, {0.0, 13.0}, {210, 20.0}}},  // x = 0: not on a log axis
                 {"empty", {}}};
  const std::string svg = nerfcl::app::render_svg(plot);
  CHECK(svg.rfind("<svg xmlns=\"http://www.w3.org/2000/svg\"", 0) == 0);
  CHECK(svg.find("</svg>") == svg.size() - 7);
  const auto lines = polylines(svg);
  REQUIRE(lines.size() == 3);
  CHECK(lines[0].size() == 3);
  CHECK(lines[1].size() == 2);
  CHECK(lines[2].empty());
  // x grows with time, y shrinks as PSNR grows (SVG's y axis points down).
  CHECK(lines[0][0][0] < lines[0][1][0]);
  CHECK(lines[0][1][0] < lines[0][2][0]);
  CHECK(lines[0][0][1] > lines[0][2][1]);
  // On the log axis pixel distances go as log ratios: 20 -> 100 s against 20 -> 45 s.
  const double x20 = lines[0][0][0], x45 = lines[0][1][0], x100 = lines[0][2][0];
  CHECK((x100 - x20) / (x45 - x20) == Approx(std::log10(5.0) / std::log10(2.25)).epsilon(0.02));
  // Markers: one per drawn point plus one per legend entry.
  CHECK(count(svg, "<circle") == 3 + 2 + 3);
  // Labels and title are escaped; ticks of the log axis are labelled.
  CHECK(svg.find("hash &lt;fast&gt; &amp; &quot;small&quot;") != std::string::npos);
  CHECK(svg.find("<fast>") == std::string::npos);
  CHECK(svg.find("PSNR on &lt;Device &amp; Co&gt;") != std::string::npos);
  for (const char* tick : {">20</text>", ">50</text>", ">100</text>", ">200</text>"})
    CHECK(svg.find(tick) != std::string::npos);
  CHECK(svg.find("training time (s, log scale)") != std::string::npos);
}
