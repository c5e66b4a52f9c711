// Recognition's command-line options, declared once for jaguar-server and the programs that
// recognise as it does (jaguar-eval, jaguar-recognize, jaguar-bench latency): the voting
// retries (RecognizeOptions::retry_scale, equalised_retry_scales, fisher_retry), the
// verification's checks (guided_min_inliers, plausible_views, min_cells) and the frame limit.
#pragma once

#include <CLI/CLI.hpp>
#include <algorithm>
#include <sstream>
#include <stdexcept>
#include <string>

#include "recognition/recognizer.hpp"

namespace jaguar::cli {

namespace detail {

/// --retry-scale, --equalised-retry-scales and --fisher-retry.
inline void addRetryOptions(CLI::App& app, RecognizeOptions& options) {
  app.add_option("--retry-scale", options.retry.scale,
                 "voting: a frame without a match is tried again, downscaled by this factor (0: never)")
      ->capture_default_str();
  app.add_option(
         "--equalised-retry-scales", options.retry.equalised_scales,
         "voting: then, still without a match, contrast-equalised (CLAHE) at each of these scales in turn "
         "(comma-separated; 0: none)")
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--fisher-retry", options.retry.fisher,
                 "voting: last, still without a match, verify the paper's Fisher-vector shortlist of the "
                 "full-size frame's features (on/off)")
      ->type_name("{on,off}")
      ->default_str(options.retry.fisher ? "on"
                                         : "off");  // CLI11 reads on/off (and true/false, 1/0) as a bool
}

/// --guided-min, --plausible-views, --min-cells and --min-vote-score.
inline void addVerificationOptions(CLI::App& app, RecognizeOptions& options) {
  app.add_option("--guided-min", options.verify.guided_min_inliers,
                 "verification: a candidate with at least this many RANSAC inliers, but short of confirming "
                 "itself, is matched again near its homography's projections (0: off)")
      ->capture_default_str();
  app.add_option("--plausible-views", options.verify.plausible_views,
                 "verification: a homography must map the reference onto a convex, unmirrored view in front "
                 "of the camera (on/off)")
      ->type_name("{on,off}")
      ->default_str(options.verify.plausible_views ? "on" : "off");
  app.add_option(
         "--min-cells", options.verify.min_cells,
         "verification: a candidate short of confirming itself needs its inliers in at least this many "
         "cells of a 4x4 grid over the reference (0: off)")
      ->capture_default_str();
  app.add_option("--vote-matches", options.verify.vote_matches,
                 "verification: the first candidate is tried first on its checked votes (a homography from "
                 "them, confirmed by guided matching near it) and accepted with enough inliers, without 2-NN "
                 "matching (on/off)")
      ->type_name("{on,off}")
      ->default_str(options.verify.vote_matches ? "on" : "off");
  app.add_option("--min-vote-score", options.verify.min_vote_score,
                 "verification: a candidate whose votes (checked by the index's signatures) score below this "
                 "is not matched, sparing frames without a match most of their matching (0: every candidate)")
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
  app.add_option("--object-tiles", options.object_tiles,
                 "every object (objects=all): where the frame with the found objects greyed out gives no "
                 "more, try it in N x N overlapping tiles, each enlarged 1.5x, for small or flat objects "
                 "(0: off)")
      ->capture_default_str()
      ->check(CLI::IsMember({0, 2, 3, 4}));
}

/// "--equalised-retry-scales 0" means none; then checks every field (std::invalid_argument,
/// naming the flag where a flag set it).
inline void finishRecognizeOptions(RecognizeOptions& options) {
  std::erase(options.retry.equalised_scales, 0.0);
  const auto outside = [](const char* flag, double value, const char* range) {
    std::ostringstream m;
    m << flag << ": " << value << " is outside " << range;
    throw std::invalid_argument(m.str());
  };
  if (!(options.retry.scale >= 0 && options.retry.scale < 1))
    outside("--retry-scale", options.retry.scale, "[0, 1)");
  for (double s : options.retry.equalised_scales)
    if (!(s > 0 && s <= 1)) outside("--equalised-retry-scales", s, "(0, 1]");
  const int guided = options.verify.guided_min_inliers;
  if (guided < 0 || (guided > 0 && guided < 4))
    throw std::invalid_argument("--guided-min: " + std::to_string(guided) + " must be 0 (off) or at least 4");
  if (options.verify.min_cells < 0 || options.verify.min_cells > 16)
    outside("--min-cells", options.verify.min_cells, "0 .. 16");
  if (!(options.verify.min_vote_score >= 0))
    outside("--min-vote-score", options.verify.min_vote_score, "[0, inf)");
  options.check();
}

}  // namespace jaguar::cli
