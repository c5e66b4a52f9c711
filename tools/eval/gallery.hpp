// The failure gallery of jaguar-eval: one row per failed query — the query photo, the
// reference it was answered with, and the reference it shows — as one PNG.
#pragma once

#include <opencv2/core.hpp>
#include <string>
#include <vector>

namespace jaguar::eval {

struct GalleryRow {
  cv::Mat query, predicted, truth;  ///< colour images; empty: a grey "none" cell
  std::string query_label, predicted_label, truth_label;
};

/// Draws the rows (cells `cell_height` px high, images scaled to fit, labels under them) under
/// a title (lines separated by '\n') and writes a PNG. Throws std::runtime_error when it cannot be written.
void writeGallery(const std::string& path, const std::string& title, const std::vector<GalleryRow>& rows,
                  int cell_height = 220);

}  // namespace jaguar::eval
