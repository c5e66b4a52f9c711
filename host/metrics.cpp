#include "host/metrics.hpp"

#include <cstdio>
#include <iterator>

namespace jaguar {
namespace {

// Upper bounds (ms) of the latency histogram buckets.
const double kLatencyBucketsMs[] = {1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000};

}  // namespace

std::string pathLabel(const std::string& path) {
  if (path == "/v1/recognize" || path == "/v1/images" || path == "/healthz" || path == "/readyz" ||
      path == "/metrics")
    return path;
  if (path.rfind("/v1/images/", 0) == 0) return "/v1/images/{id}";
  return "other";
}

void ServerMetrics::countRequest(const std::string& path, int status, const std::string& kind) {
  std::lock_guard lock(mutex_);
  ++requests_[{pathLabel(path), status}];
  if (!kind.empty()) ++errors_[kind];
}

void ServerMetrics::observeStages(const std::vector<StageTime>& times) {
  std::lock_guard lock(mutex_);
  for (const StageTime& t : times) {
    Histogram& h = stages_[t.label];
    h.buckets.resize(std::size(kLatencyBucketsMs), 0);
    for (size_t b = 0; b < std::size(kLatencyBucketsMs); ++b)
      if (t.ms <= kLatencyBucketsMs[b]) ++h.buckets[b];
    h.sum += t.ms;
    ++h.count;
  }
}

std::string ServerMetrics::text(const Gauges& g) const {
  std::lock_guard lock(mutex_);
  std::string out;
  auto line = [&](const std::string& s) { out += s + "\n"; };
  line("# HELP jaguar_requests_total Requests answered, by path and HTTP status.");
  line("# TYPE jaguar_requests_total counter");
  for (const auto& [key, n] : requests_)
    line("jaguar_requests_total{path=\"" + key.first + "\",status=\"" + std::to_string(key.second) + "\"} " +
         std::to_string(n));
  line("# HELP jaguar_errors_total Error answers, by kind.");
  line("# TYPE jaguar_errors_total counter");
  for (const auto& [kind, n] : errors_)
    line("jaguar_errors_total{kind=\"" + kind + "\"} " + std::to_string(n));
  line("# HELP jaguar_stage_latency_ms Time of each recognition stage, and the total, in ms.");
  line("# TYPE jaguar_stage_latency_ms histogram");
  for (const auto& [stage, h] : stages_) {
    for (size_t b = 0; b < h.buckets.size(); ++b) {
      char le[32];
      std::snprintf(le, sizeof le, "%g", kLatencyBucketsMs[b]);
      line("jaguar_stage_latency_ms_bucket{stage=\"" + stage + "\",le=\"" + le + "\"} " +
           std::to_string(h.buckets[b]));
    }
    line("jaguar_stage_latency_ms_bucket{stage=\"" + stage + "\",le=\"+Inf\"} " + std::to_string(h.count));
    char sum[64];
    std::snprintf(sum, sizeof sum, "%.3f", h.sum);
    line("jaguar_stage_latency_ms_sum{stage=\"" + stage + "\"} " + sum);
    line("jaguar_stage_latency_ms_count{stage=\"" + stage + "\"} " + std::to_string(h.count));
  }
  line("# HELP jaguar_queue_depth Recognition requests waiting for a pipeline.");
  line("# TYPE jaguar_queue_depth gauge");
  line("jaguar_queue_depth " + std::to_string(g.queue_depth));
  line("# HELP jaguar_pipelines_busy Recognition pipelines at work.");
  line("# TYPE jaguar_pipelines_busy gauge");
  line("jaguar_pipelines_busy " + std::to_string(g.pipelines_busy));
  line("# HELP jaguar_ready Whether the warm-up is done and recognitions are served (1) or not (0).");
  line("# TYPE jaguar_ready gauge");
  line(std::string("jaguar_ready ") + (g.ready ? "1" : "0"));
  line(
      "# HELP jaguar_device_pipelines_created_total Device kernels compiled since start (none after ready).");
  line("# TYPE jaguar_device_pipelines_created_total counter");
  line("jaguar_device_pipelines_created_total " + std::to_string(g.device_pipelines_created));
  return out;
}

}  // namespace jaguar
