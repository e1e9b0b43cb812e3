// SVG line plots (see svg_plot.h): ranges and ticks, then plain SVG elements written in order.
#include "svg_plot.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <sstream>

#include "nerfcl/util/error.h"

namespace nerfcl::app {

AxisMap::AxisMap(double lo, double hi, double pixel_lo, double pixel_hi, bool log)
    : lo_(log ? std::log10(lo) : lo),
      span_((log ? std::log10(hi) : hi) - lo_),
      pixel_lo_(pixel_lo),
      pixel_span_(pixel_hi - pixel_lo),
      log_(log) {
  require(!log || (lo > 0 && hi > 0), "a log axis needs a positive range");
  if (!(span_ > 0)) span_ = 1.0;  // a degenerate range maps everything to pixel_lo
}

double AxisMap::operator()(double value) const {
  const double v = log_ ? std::log10(value) : value;
  return pixel_lo_ + (v - lo_) / span_ * pixel_span_;
}

AxisTicks linear_ticks(double lo, double hi, int target_intervals) {
  require(std::isfinite(lo) && std::isfinite(hi) && lo <= hi, "linear_ticks needs a finite range lo <= hi");
  if (hi == lo) {
    const double pad = lo == 0.0 ? 1.0 : 0.1 * std::fabs(lo);
    lo -= pad;
    hi += pad;
  }
  const double raw = (hi - lo) / std::max(1, target_intervals);
  const double decade = std::pow(10.0, std::floor(std::log10(raw)));
  double step = 10.0 * decade;
  for (double m : {1.0, 2.0, 5.0})
    if (m * decade >= raw * (1 - 1e-9)) {
      step = m * decade;
      break;
    }
  // Whole steps outside the data; the 1e-9 keeps a value that is already on a step from growing a step.
  const double first = std::floor(lo / step + 1e-9), last = std::ceil(hi / step - 1e-9);
  AxisTicks ticks;
  ticks.lo = first * step;
  ticks.hi = last * step;
  for (double i = first; i <= last + 0.5; ++i) ticks.values.push_back(i * step == 0.0 ? 0.0 : i * step);
  return ticks;
}

namespace {

// 1, 2, 5 × 10^k (or only 10^k) covering [lo, hi] with one candidate to spare each side.
std::vector<double> log_candidates(double lo, double hi, bool decades_only) {
  std::vector<double> out;
  const int k0 = static_cast<int>(std::floor(std::log10(lo))) - 1, k1 = static_cast<int>(std::ceil(std::log10(hi))) + 1;
  for (int k = k0; k <= k1; ++k)
    for (double m : {1.0, 2.0, 5.0}) {
      if (decades_only && m != 1.0) continue;
      out.push_back(m * std::pow(10.0, k));
    }
  return out;
}

AxisTicks log_ticks_from(double lo, double hi, bool decades_only) {
  const std::vector<double> c = log_candidates(lo, hi, decades_only);
  const double tolerance = 1e-9;  // relative: a value on a tick keeps that tick as its end
  std::size_t a = 0, b = c.size() - 1;
  for (std::size_t i = 0; i < c.size(); ++i)
    if (c[i] <= lo * (1 + tolerance)) a = i;
  for (std::size_t i = c.size(); i-- > 0;)
    if (c[i] >= hi * (1 - tolerance)) b = i;
  if (a == b) {  // a single value on a tick: one tick each side
    a = a > 0 ? a - 1 : a;
    b = b + 1 < c.size() ? b + 1 : b;
  }
  AxisTicks ticks;
  ticks.lo = c[a];
  ticks.hi = c[b];
  ticks.values.assign(c.begin() + static_cast<std::ptrdiff_t>(a), c.begin() + static_cast<std::ptrdiff_t>(b) + 1);
  return ticks;
}

}  // namespace

AxisTicks log_ticks(double lo, double hi) {
  require(std::isfinite(lo) && std::isfinite(hi) && lo > 0 && lo <= hi, "log_ticks needs a range 0 < lo <= hi");
  // The data plus 4% of its span each side (at least 0.02 decades), so no marker sits on the frame.
  const double pad = std::pow(10.0, std::max(0.04 * std::log10(hi / lo), 0.02));
  const double a = lo / pad, b = hi * pad;
  const bool decades_only = std::log10(b / a) > 3.0;
  AxisTicks ticks;
  ticks.lo = a;
  ticks.hi = b;
  for (double c : log_candidates(a, b, decades_only))
    if (c >= a && c <= b) ticks.values.push_back(c);
  if (ticks.values.size() >= 2) return ticks;
  return log_ticks_from(a, b, decades_only);  // under a decade: widen to the 1-2-5 values around it
}

std::string format_tick(double value) {
  if (value == 0.0) return "0";
  char text[64];
  const double magnitude = std::fabs(value);
  if (magnitude < 1e-4 || magnitude >= 1e7) {
    std::snprintf(text, sizeof(text), "%g", value);
    return text;
  }
  for (int decimals = 0; decimals <= 10; ++decimals) {
    std::snprintf(text, sizeof(text), "%.*f", decimals, value);
    if (std::fabs(std::strtod(text, nullptr) - value) <= 1e-9 * magnitude) break;
  }
  return text;
}

std::string xml_escape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      case '\'':
        out += "&apos;";
        break;
      default:
        out += c;
    }
  return out;
}

namespace {

std::string px(double v) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.1f", v);
  return text;
}

// Four significant digits, for marker tooltips.
std::string short_number(double v) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.4g", v);
  return text;
}

// Tableau 10: distinguishable, and readable by most colour-blind viewers.
const char* series_colour(std::size_t i) {
  static const char* colours[] = {"#4e79a7", "#f28e2b", "#e15759", "#76b7b2", "#59a14f",
                                  "#edc948", "#b07aa1", "#ff9da7", "#9c755f", "#bab0ac"};
  return colours[i % (sizeof(colours) / sizeof(colours[0]))];
}

bool plottable(double v, bool log) { return std::isfinite(v) && (!log || v > 0); }

AxisTicks axis_ticks(const std::vector<double>& values, bool log) {
  if (values.empty()) return log ? log_ticks(1.0, 10.0) : linear_ticks(0.0, 1.0);
  const auto [lo, hi] = std::minmax_element(values.begin(), values.end());
  return log ? log_ticks(*lo, *hi) : linear_ticks(*lo, *hi);
}

}  // namespace

std::string render_svg(const Plot& plot) {
  // Points each axis can show, per series (the rest are left out of both ranges and lines).
  std::vector<std::vector<std::array<double, 2>>> shown(plot.series.size());
  std::vector<double> xs, ys;
  for (std::size_t s = 0; s < plot.series.size(); ++s)
    for (const auto& p : plot.series[s].points)
      if (plottable(p[0], plot.x.log) && plottable(p[1], plot.y.log)) {
        shown[s].push_back(p);
        xs.push_back(p[0]);
        ys.push_back(p[1]);
      }
  const AxisTicks xt = axis_ticks(xs, plot.x.log), yt = axis_ticks(ys, plot.y.log);

  std::size_t longest_label = 0;
  for (const PlotSeries& s : plot.series) longest_label = std::max(longest_label, s.label.size());
  const double legend_width = plot.series.empty() ? 0.0 : 44.0 + 7.0 * double(longest_label);
  const double left = 70, right = 20, top = 44, bottom = 56;
  const double total_width = plot.width + legend_width, height = plot.height;
  const double x0 = left, x1 = std::max(left + 50.0, plot.width - right);
  const double y1 = top, y0 = std::max(top + 50.0, height - bottom);  // y0: bottom of the axes
  const AxisMap mx(xt.lo, xt.hi, x0, x1, plot.x.log), my(yt.lo, yt.hi, y0, y1, plot.y.log);

  std::ostringstream svg;
  svg << "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"" << px(total_width) << "\" height=\"" << px(height)
      << "\" viewBox=\"0 0 " << px(total_width) << " " << px(height)
      << "\" font-family=\"DejaVu Sans, Helvetica, Arial, sans-serif\" font-size=\"12\">\n";
  svg << "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n";
  svg << "<text x=\"" << px((x0 + x1) / 2)
      << "\" y=\"24\" text-anchor=\"middle\" font-size=\"15\" font-weight=\"bold\">" << xml_escape(plot.title)
      << "</text>\n";
  // Grid and ticks.
  svg << "<g stroke=\"#dddddd\" stroke-width=\"1\">\n";
  for (double v : xt.values)
    svg << "<line x1=\"" << px(mx(v)) << "\" y1=\"" << px(y1) << "\" x2=\"" << px(mx(v)) << "\" y2=\"" << px(y0)
        << "\"/>\n";
  for (double v : yt.values)
    svg << "<line x1=\"" << px(x0) << "\" y1=\"" << px(my(v)) << "\" x2=\"" << px(x1) << "\" y2=\"" << px(my(v))
        << "\"/>\n";
  svg << "</g>\n<g stroke=\"#333333\" stroke-width=\"1\">\n";
  for (double v : xt.values)
    svg << "<line x1=\"" << px(mx(v)) << "\" y1=\"" << px(y0) << "\" x2=\"" << px(mx(v)) << "\" y2=\"" << px(y0 + 5)
        << "\"/>\n";
  for (double v : yt.values)
    svg << "<line x1=\"" << px(x0 - 5) << "\" y1=\"" << px(my(v)) << "\" x2=\"" << px(x0) << "\" y2=\"" << px(my(v))
        << "\"/>\n";
  svg << "</g>\n<rect x=\"" << px(x0) << "\" y=\"" << px(y1) << "\" width=\"" << px(x1 - x0) << "\" height=\""
      << px(y0 - y1) << "\" fill=\"none\" stroke=\"#333333\"/>\n";
  svg << "<g fill=\"#333333\" text-anchor=\"middle\">\n";
  for (double v : xt.values)
    svg << "<text x=\"" << px(mx(v)) << "\" y=\"" << px(y0 + 19) << "\">" << format_tick(v) << "</text>\n";
  svg << "</g>\n<g fill=\"#333333\" text-anchor=\"end\">\n";
  for (double v : yt.values)
    svg << "<text x=\"" << px(x0 - 8) << "\" y=\"" << px(my(v) + 4) << "\">" << format_tick(v) << "</text>\n";
  svg << "</g>\n";
  svg << "<text x=\"" << px((x0 + x1) / 2) << "\" y=\"" << px(y0 + 42) << "\" text-anchor=\"middle\">"
      << xml_escape(plot.x.label) << "</text>\n";
  svg << "<text transform=\"translate(18 " << px((y0 + y1) / 2) << ") rotate(-90)\" text-anchor=\"middle\">"
      << xml_escape(plot.y.label) << "</text>\n";
  // Series: the line, then its markers on top.
  for (std::size_t s = 0; s < plot.series.size(); ++s) {
    const char* colour = series_colour(s);
    svg << "<polyline fill=\"none\" stroke=\"" << colour << "\" stroke-width=\"2\" points=\"";
    for (std::size_t i = 0; i < shown[s].size(); ++i)
      svg << (i ? " " : "") << px(mx(shown[s][i][0])) << "," << px(my(shown[s][i][1]));
    svg << "\"/>\n<g fill=\"" << colour << "\">\n";
    for (const auto& p : shown[s])
      svg << "<circle cx=\"" << px(mx(p[0])) << "\" cy=\"" << px(my(p[1])) << "\" r=\"3.5\"><title>"
          << xml_escape(plot.series[s].label) << ": " << short_number(p[0]) << ", " << short_number(p[1])
          << "</title></circle>\n";
    svg << "</g>\n";
  }
  // Legend, right of the axes.
  for (std::size_t s = 0; s < plot.series.size(); ++s) {
    const double lx = plot.width + 4.0, ly = y1 + 12 + 20.0 * double(s);
    const char* colour = series_colour(s);
    svg << "<line x1=\"" << px(lx) << "\" y1=\"" << px(ly) << "\" x2=\"" << px(lx + 24) << "\" y2=\"" << px(ly)
        << "\" stroke=\"" << colour << "\" stroke-width=\"2\"/><circle cx=\"" << px(lx + 12) << "\" cy=\"" << px(ly)
        << "\" r=\"3.5\" fill=\"" << colour << "\"/><text x=\"" << px(lx + 30) << "\" y=\"" << px(ly + 4) << "\">"
        << xml_escape(plot.series[s].label) << "</text>\n";
  }
  svg << "</svg>\n";
  return svg.str();
}

}  // namespace nerfcl::app
