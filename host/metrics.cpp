#include "host/metrics.hpp"

#include <cstdio>
#include <iterator>

namespace jaguar {
namespace {

// Upper bounds (seconds) of the latency histogram buckets.
const double kLatencyBuckets[] = {0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10};

// A label value in the exposition format: backslash, quote and newline escaped.
std::string labelValue(const std::string& v) {
  std::string out;
  for (char c : v) {
    if (c == '\\')
      out += "\\\\";
    else if (c == '"')
      out += "\\\"";
    else if (c == '\n')
      out += "\\n";
    else
      out += c;
  }
  return out;
}

}  // namespace

std::string pathLabel(const std::string& path) {
  if (path == "/v1/recognize" || path == "/v1/images" || path == "/healthz" || path == "/readyz" ||
      path == "/metrics" || path == "/" || path == "/demo/sample.jpg" || path == "/openapi.json")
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
    const double seconds = t.ms / 1000;
    h.buckets.resize(std::size(kLatencyBuckets), 0);
    for (size_t b = 0; b < std::size(kLatencyBuckets); ++b)
      if (seconds <= kLatencyBuckets[b]) ++h.buckets[b];
    h.sum += seconds;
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
  line("# HELP jaguar_stage_duration_seconds Time of each recognition stage, and the total.");
  line("# TYPE jaguar_stage_duration_seconds histogram");
  for (const auto& [stage, h] : stages_) {
    for (size_t b = 0; b < h.buckets.size(); ++b) {
      char le[32];
      std::snprintf(le, sizeof le, "%g", kLatencyBuckets[b]);
      line("jaguar_stage_duration_seconds_bucket{stage=\"" + stage + "\",le=\"" + le + "\"} " +
           std::to_string(h.buckets[b]));
    }
    line("jaguar_stage_duration_seconds_bucket{stage=\"" + stage + "\",le=\"+Inf\"} " + std::to_string(h.count));
    char sum[64];
    std::snprintf(sum, sizeof sum, "%.6f", h.sum);
    line("jaguar_stage_duration_seconds_sum{stage=\"" + stage + "\"} " + sum);
    line("jaguar_stage_duration_seconds_count{stage=\"" + stage + "\"} " + std::to_string(h.count));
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
  line("# HELP jaguar_http_connections HTTP connections open.");
  line("# TYPE jaguar_http_connections gauge");
  line("jaguar_http_connections " + std::to_string(g.connections));
  line("# HELP jaguar_build_info The server's version, backend and device (always 1).");
  line("# TYPE jaguar_build_info gauge");
  line("jaguar_build_info{version=\"" JAGUAR_VERSION "\",backend=\"" + labelValue(g.backend) + "\",device=\"" +
       labelValue(g.device) + "\"} 1");
  return out;
}

}  // namespace jaguar
