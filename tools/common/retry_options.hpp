// The voting retries' command-line options (RecognizeOptions::retry_scale,
// equalised_retry_scales and fisher_retry), shared by jaguar-server, jaguar-eval,
// jaguar-recognize and jaguar-bench latency.
#pragma once

#include <CLI/CLI.hpp>
#include <algorithm>

#include "pipeline/recognizer.hpp"

namespace jaguar::tools {

/// Adds --retry-scale, --equalised-retry-scales and --fisher-retry, writing into `options`;
/// call finishRetryOptions after parsing.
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
      ->default_str("on");  // CLI11 reads on/off (and true/false, 1/0) as a bool
}

/// "--equalised-retry-scales 0" means none; then checks every field (std::invalid_argument).
inline void finishRetryOptions(RecognizeOptions& options) {
  std::erase(options.equalised_retry_scales, 0.0);
  options.check();
}

}  // namespace jaguar::tools
