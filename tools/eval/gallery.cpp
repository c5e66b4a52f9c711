#include "tools/eval/gallery.hpp"

#include <algorithm>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <stdexcept>
#include <vector>

namespace jaguar::eval {
namespace {

constexpr int kLabelHeight = 34, kMargin = 8;

// `image` scaled into a cell of w x h (aspect kept, centred), or "none" on grey.
void drawCell(cv::Mat& canvas, cv::Rect cell, const cv::Mat& image, const std::string& label) {
  cv::Mat area = canvas(cv::Rect(cell.x, cell.y, cell.width, cell.height - kLabelHeight));
  if (image.empty()) {
    area.setTo(cv::Scalar(200, 200, 200));
    cv::putText(area, "none", {area.cols / 2 - 30, area.rows / 2}, cv::FONT_HERSHEY_SIMPLEX, 0.8,
                cv::Scalar(90, 90, 90), 2, cv::LINE_AA);
  } else {
    const double s = std::min(double(area.cols) / image.cols, double(area.rows) / image.rows);
    cv::Mat scaled;
    cv::resize(image, scaled, cv::Size(std::max(1, int(image.cols * s)), std::max(1, int(image.rows * s))), 0,
               0, cv::INTER_AREA);
    if (scaled.channels() == 1) cv::cvtColor(scaled, scaled, cv::COLOR_GRAY2BGR);
    scaled.copyTo(area(
        cv::Rect((area.cols - scaled.cols) / 2, (area.rows - scaled.rows) / 2, scaled.cols, scaled.rows)));
  }
  std::string text = label;
  const size_t max_chars = size_t(cell.width / 8);
  if (text.size() > max_chars) text = "..." + text.substr(text.size() - max_chars + 3);
  cv::putText(canvas, text, {cell.x + 2, cell.y + cell.height - 12}, cv::FONT_HERSHEY_SIMPLEX, 0.42,
              cv::Scalar(20, 20, 20), 1, cv::LINE_AA);
}

}  // namespace

void writeGallery(const std::string& path, const std::string& title, const std::vector<GalleryRow>& rows,
                  int cell_height) {
  std::vector<std::string> lines;  // the title's lines ('\n'-separated)
  for (size_t at = 0;;) {
    const size_t nl = title.find('\n', at);
    lines.push_back(title.substr(at, nl == std::string::npos ? std::string::npos : nl - at));
    if (nl == std::string::npos) break;
    at = nl + 1;
  }
  const int cell_w = cell_height * 3 / 4 + 40, title_h = 40 + 20 * int(lines.size());
  const int width = kMargin + 3 * (cell_w + kMargin);
  const int height = title_h + int(std::max<size_t>(rows.size(), 1)) * (cell_height + kMargin) + kMargin;
  cv::Mat canvas(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  for (size_t l = 0; l < lines.size(); ++l)
    cv::putText(canvas, lines[l], {kMargin, 22 + 20 * int(l)}, cv::FONT_HERSHEY_SIMPLEX, 0.5,
                cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  const char* heads[] = {"query", "answered with", "true reference"};
  for (int c = 0; c < 3; ++c)
    cv::putText(canvas, heads[c], {kMargin + c * (cell_w + kMargin), title_h - 10}, cv::FONT_HERSHEY_SIMPLEX,
                0.5, cv::Scalar(60, 60, 60), 1, cv::LINE_AA);
  if (rows.empty())
    cv::putText(canvas, "no failures", {kMargin, title_h + 40}, cv::FONT_HERSHEY_SIMPLEX, 0.7,
                cv::Scalar(0, 120, 0), 2, cv::LINE_AA);
  for (size_t r = 0; r < rows.size(); ++r) {
    const int y = title_h + int(r) * (cell_height + kMargin);
    const GalleryRow& g = rows[r];
    drawCell(canvas, {kMargin, y, cell_w, cell_height}, g.query, g.query_label);
    drawCell(canvas, {kMargin + cell_w + kMargin, y, cell_w, cell_height}, g.predicted, g.predicted_label);
    drawCell(canvas, {kMargin + 2 * (cell_w + kMargin), y, cell_w, cell_height}, g.truth, g.truth_label);
  }
  if (!cv::imwrite(path, canvas, {cv::IMWRITE_PNG_COMPRESSION, 9}))
    throw std::runtime_error("cannot write " + path);
}

}  // namespace jaguar::eval
