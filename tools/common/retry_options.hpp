// The voting retries' command-line options (RecognizeOptions::retry_scale and
// equalised_retry_scales), shared by jaguar-server, jaguar-eval and jaguar-bench latency.
#pragma once

#include <CLI/CLI.hpp>
#include <algorithm>

#include "pipeline/recognizer.hpp"

namespace jaguar::tools {

/// Adds --retry-scale and --equalised-retry-scales, writing into `options`; call
/// finishRetryOptions after parsing.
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
}

/// "--equalised-retry-scales 0" means none; then checks every field (std::invalid_argument).
inline void finishRetryOptions(RecognizeOptions& options) {
  std::erase(options.equalised_retry_scales, 0.0);
  options.check();
}

}  // namespace jaguar::tools
