// Recognition's command-line options shared by jaguar-server, jaguar-eval, jaguar-recognize
// and jaguar-bench latency: the voting retries (RecognizeOptions::retry_scale,
// equalised_retry_scales, fisher_retry) and the verification's checks (guided_min_inliers,
// plausible_views, min_cells).
#pragma once

#include <CLI/CLI.hpp>
#include <algorithm>

#include "pipeline/recognizer.hpp"

namespace jaguar::tools {

namespace detail {

/// --retry-scale, --equalised-retry-scales and --fisher-retry.
inline void addRetryOptions(CLI::App& app, RecognizeOptions& options) {
  app.add_option("--retry-scale", options.retry_scale,
                 "voting: a frame without a match is tried again, downscaled by this factor (0: never)")
      ->capture_default_str();
  app.add_option(
         "--equalised-retry-scales", options.equalised_retry_scales,
         "voting: then, still without a match, contrast-equalised (CLAHE) at each of these scales in turn "
         "(comma-separated; 0: none)")
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--fisher-retry", options.fisher_retry,
                 "voting: last, still without a match, verify the paper's Fisher-vector shortlist of the "
                 "full-size frame's features (on/off)")
      ->type_name("{on,off}")
      ->default_str(options.fisher_retry ? "on"
                                         : "off");  // CLI11 reads on/off (and true/false, 1/0) as a bool
}

/// --guided-min, --plausible-views and --min-cells.
inline void addVerificationOptions(CLI::App& app, RecognizeOptions& options) {
  app.add_option("--guided-min", options.guided_min_inliers,
                 "verification: a candidate with at least this many RANSAC inliers, but short of confirming "
                 "itself, is matched again near its homography's projections (0: off)")
      ->capture_default_str();
  app.add_option("--plausible-views", options.plausible_views,
                 "verification: a homography must map the reference onto a convex, unmirrored view in front "
                 "of the camera (on/off)")
      ->type_name("{on,off}")
      ->default_str(options.plausible_views ? "on" : "off");
  app.add_option(
         "--min-cells", options.min_cells,
         "verification: a candidate short of confirming itself needs its inliers in at least this many "
         "cells of a 4x4 grid over the reference (0: off)")
      ->capture_default_str();
}

}  // namespace detail

/// Adds the retries', the verification's and the frame limit's options, writing into
/// `options`; call finishRecognizeOptions after parsing.
inline void addRecognizeOptions(CLI::App& app, RecognizeOptions& options) {
  detail::addRetryOptions(app, options);
  detail::addVerificationOptions(app, options);
  app.add_option("--max-frame-pixels", options.max_frame_pixels,
                 "frames of more pixels are downscaled to this many before feature extraction (the "
                 "answer's corners stay in the frame's pixels)")
      ->capture_default_str()
      ->check(CLI::Range(int64_t(4096), int64_t(4096) * 4096));
}

/// "--equalised-retry-scales 0" means none; then checks every field (std::invalid_argument).
inline void finishRecognizeOptions(RecognizeOptions& options) {
  std::erase(options.equalised_retry_scales, 0.0);
  options.check();
}

}  // namespace jaguar::tools
