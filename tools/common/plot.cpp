#include "tools/common/plot.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>

namespace jaguar::tools {
namespace {

// Tick step of about `target` ticks over `span`: 1, 2 or 5 times a power of ten.
double niceStep(double span, int target) {
  const double raw = span / target, p = std::pow(10.0, std::floor(std::log10(raw)));
  for (double m : {1.0, 2.0, 5.0, 10.0})
    if (raw <= m * p) return m * p;
  return 10 * p;
}

std::string label(double v, double step) {
  char s[32];
  std::snprintf(s, sizeof s, step >= 1 ? "%.0f" : step >= 0.1 ? "%.1f" : "%.2f", v);
  return s;
}

}  // namespace

void writeLinePlot(const std::string& path, const std::vector<Series>& series, const PlotOptions& o) {
  double x0 = o.x_min, x1 = o.x_max, y0 = o.y_min, y1 = o.y_max;
  if (x0 == x1 || y0 == y1) {
    double ax = 1e300, bx = -1e300, ay = 1e300, by = -1e300;
    for (const Series& s : series)
      for (size_t i = 0; i < s.x.size(); ++i) {
        ax = std::min(ax, s.x[i]), bx = std::max(bx, s.x[i]);
        ay = std::min(ay, s.y[i]), by = std::max(by, s.y[i]);
      }
    if (x0 == x1) x0 = ax, x1 = bx > ax ? bx : ax + 1;
    if (y0 == y1) y0 = std::min(0.0, ay), y1 = by > ay ? by * 1.05 : ay + 1;
  }
  const cv::Scalar black(0, 0, 0), grey(215, 215, 215);
  cv::Mat img(o.height, o.width, CV_8UC3, cv::Scalar(255, 255, 255));
  const int left = 100, right = 190, top = 45, bottom = 60;
  const cv::Rect area(left, top, o.width - left - right, o.height - top - bottom);
  auto px = [&](double x, double y) {
    return cv::Point(int(area.x + (x - x0) / (x1 - x0) * area.width),
                     int(area.y + area.height - (y - y0) / (y1 - y0) * area.height));
  };
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  const double xs = o.integer_x ? std::max(1.0, niceStep(x1 - x0, 8)) : niceStep(x1 - x0, 8);
  const double ys = niceStep(y1 - y0, 6);
  for (double x = std::ceil(x0 / xs) * xs; x <= x1 + 1e-9; x += xs) {
    cv::line(img, px(x, y0), px(x, y1), grey, 1);
    cv::putText(img, label(x, xs), px(x, y0) + cv::Point(-8, 20), font, 0.45, black, 1, cv::LINE_AA);
  }
  for (double y = std::ceil(y0 / ys) * ys; y <= y1 + 1e-9; y += ys) {
    cv::line(img, px(x0, y), px(x1, y), grey, 1);
    cv::putText(img, label(y, ys), px(x0, y) + cv::Point(-50, 5), font, 0.45, black, 1, cv::LINE_AA);
  }
  cv::rectangle(img, area, black, 1);
  // The title from the plot's left edge, moved left and then made smaller until it fits.
  double title_scale = 0.6;
  int baseline = 0;
  cv::Size title = cv::getTextSize(o.title, font, title_scale, 1, &baseline);
  while (title.width > o.width - 20 && title_scale > 0.3) {
    title_scale -= 0.05;
    title = cv::getTextSize(o.title, font, title_scale, 1, &baseline);
  }
  const int title_x = std::max(10, std::min(left, o.width - 10 - title.width));
  cv::putText(img, o.title, {title_x, 28}, font, title_scale, black, 1, cv::LINE_AA);
  cv::putText(img, o.x_label, {area.x + area.width / 2 - 40, o.height - 18}, font, 0.5, black, 1,
              cv::LINE_AA);
  cv::Mat ylabel(30, area.height, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(ylabel, o.y_label, {area.height / 2 - 60, 20}, font, 0.5, black, 1, cv::LINE_AA);
  cv::rotate(ylabel, ylabel, cv::ROTATE_90_COUNTERCLOCKWISE);
  ylabel.copyTo(img(cv::Rect(8, top, 30, area.height)));
  static const cv::Scalar colours[] = {{180, 119, 31},  {14, 127, 255}, {44, 160, 44},   {40, 39, 214},
                                       {189, 103, 148}, {75, 86, 140},  {194, 119, 227}, {127, 127, 127}};
  for (size_t s = 0; s < series.size(); ++s) {
    const cv::Scalar c = colours[s % std::size(colours)];
    for (size_t i = 0; i < series[s].x.size(); ++i) {
      const cv::Point p = px(series[s].x[i], series[s].y[i]);
      if (i > 0) cv::line(img, px(series[s].x[i - 1], series[s].y[i - 1]), p, c, 2, cv::LINE_AA);
      cv::circle(img, p, 4, c, cv::FILLED, cv::LINE_AA);
    }
    const cv::Point key(area.x + area.width + 15, top + 20 + int(s) * 24);
    cv::line(img, key, key + cv::Point(25, 0), c, 2, cv::LINE_AA);
    cv::putText(img, series[s].label, key + cv::Point(32, 5), font, 0.45, black, 1, cv::LINE_AA);
  }
  if (!cv::imwrite(path, img)) throw std::runtime_error("cannot write " + path);
}

}  // namespace jaguar::tools
