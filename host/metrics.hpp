// The server's Prometheus metrics (GET /metrics): requests by path and status, errors by
// kind, stage latencies as histograms, and the gauges the server reads at scrape time.
#pragma once

#include <cstdint>
#include <map>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "runtime/sequence.hpp"

namespace jaguar {

/// A request path as a metric label: ids folded, unknown paths "other" (bounded label values).
std::string pathLabel(const std::string& path);

/// Thread-safe.
class ServerMetrics {
 public:
  /// One answered request; `error_kind` empty for a success.
  void countRequest(const std::string& path, int status, const std::string& error_kind);
  /// A recognition's stage times (ms).
  void observeStages(const std::vector<StageTime>& times);

  /// What the server knows at scrape time.
  struct Gauges {
    int queue_depth = 0, pipelines_busy = 0;
    bool ready = false;
    uint64_t device_pipelines_created = 0;
    int connections = 0;          ///< HTTP connections open
    std::string backend, device;  ///< for jaguar_build_info
  };
  /// The text exposition format.
  std::string text(const Gauges& gauges) const;

 private:
  struct Histogram {
    std::vector<uint64_t> buckets;  // per bucket bound (cumulative when printed)
    double sum = 0;
    uint64_t count = 0;
  };
  mutable std::mutex mutex_;
  std::map<std::pair<std::string, int>, uint64_t> requests_;  // (path, status)
  std::map<std::string, uint64_t> errors_;                    // by kind
  std::map<std::string, Histogram> stages_;
};

}  // namespace jaguar
