// Line plots as standalone SVG text (no dependencies): series of (x, y) points drawn as polylines
// with markers, a linear or log10 axis each way with "nice" ticks, grid, legend and title. Used by
// `nerfcl bench quality` (PSNR against log seconds) and by any bench that wants a picture.
#pragma once

#include <array>
#include <string>
#include <vector>

namespace nerfcl::app {

struct PlotSeries {
  std::string label;                          // legend text (escaped when written)
  std::vector<std::array<double, 2>> points;  // (x, y) in data units, joined in this order
};

struct PlotAxis {
  std::string label;  // e.g. "training time (s, log scale)": written as given
  bool log = false;   // log10 scale; points with a value <= 0 on a log axis are left out
};

struct Plot {
  std::string title;
  PlotAxis x, y;
  std::vector<PlotSeries> series;
  int width = 720;   // pixels of the axes area plus its tick-label margins; the legend adds its own width
  int height = 460;  // pixels of the whole picture
};

// Data interval [lo, hi] -> pixel interval [pixel_lo, pixel_hi] (give pixel_hi < pixel_lo for a y
// axis that grows upwards). Log axes map log10(value) linearly; lo, hi (and values) must be > 0.
class AxisMap {
 public:
  AxisMap(double lo, double hi, double pixel_lo, double pixel_hi, bool log);
  double operator()(double value) const;

 private:
  double lo_, span_, pixel_lo_, pixel_span_;
  bool log_;
};

// An axis range widened to tick values, and the ticks (ascending, ends included).
struct AxisTicks {
  double lo = 0.0, hi = 1.0;
  std::vector<double> values;
};

// Linear: the step is the smallest 1, 2 or 5 × 10^k at least (hi - lo) / target_intervals; the range
// is widened to whole steps. lo == hi is first widened by 10% of |lo| (or by 1 at 0).
AxisTicks linear_ticks(double lo, double hi, int target_intervals = 5);
// Log: the range is [lo, hi] widened by 4% of its span in log10 each side (at least 0.02 decades);
// ticks at the 1, 2 and 5 × 10^k inside it, only the decades 10^k over more than 3 decades. When
// fewer than two fall inside, the range is widened to the nearest 1-2-5 values around it. Needs
// 0 < lo <= hi.
AxisTicks log_ticks(double lo, double hi);

// Shortest fixed-point text that gives the value back to 1e-9 relative ("20", "2.5", "0.05"); %g
// beyond [1e-4, 1e7).
std::string format_tick(double value);

// Text safe inside SVG/XML elements and attribute values (& < > " ').
std::string xml_escape(const std::string& text);

// The whole picture: <svg> with one <polyline> per series (in order, even when empty) and one
// <circle> marker per drawn point.
std::string render_svg(const Plot& plot);

}  // namespace nerfcl::app
