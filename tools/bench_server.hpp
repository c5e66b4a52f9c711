// What the benchmarks that drive jaguar-server share: summary statistics of latency samples, and
// the server as a separate process (tools/bench_server.cpp).
#pragma once

#include <sys/types.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

namespace jaguar::bench {

/// Nearest-rank percentile of a sorted sample (0 if empty).
inline double percentile(const std::vector<double>& sorted, double p) {
  if (sorted.empty()) return 0;
  const size_t rank = size_t(std::ceil(p / 100.0 * double(sorted.size())));
  return sorted[std::min(sorted.size() - 1, rank == 0 ? 0 : rank - 1)];
}

inline double mean(const std::vector<double>& v) {
  double s = 0;
  for (double x : v) s += x;
  return v.empty() ? 0 : s / double(v.size());
}

/// Sample standard deviation (0 for fewer than two values).
inline double stddev(const std::vector<double>& v) {
  if (v.size() < 2) return 0;
  const double m = mean(v);
  double s = 0;
  for (double x : v) s += (x - m) * (x - m);
  return std::sqrt(s / double(v.size() - 1));
}

/// A jaguar-server process on an ephemeral port (give it --port 0): started, its port read
/// from its log, stopped with SIGTERM (and waited for) when destroyed.
class ServerProcess {
 public:
  /// Starts `program` with `args`; returns once it listens (throws std::runtime_error when it
  /// fails or does not within `timeout_s`). `clean_driver_cache_env`: the child starts without
  /// MESA_SHADER_CACHE_DIR and MESA_SHADER_CACHE_DISABLE, so that its --pipeline-cache alone
  /// says where compiled kernels persist.
  ServerProcess(const std::string& program, const std::vector<std::string>& args, double timeout_s = 60,
                bool clean_driver_cache_env = false);
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  int port() const { return port_; }
  /// Polls GET /readyz until it answers 200; returns the seconds from the process's start to
  /// then. Throws std::runtime_error after `timeout_s`, or when the server logged an error.
  double waitReady(double timeout_s = 300);
  /// The server's log (its standard error) so far.
  std::string log() const;

 private:
  void shutdown();  // SIGTERM, waited for; the log removed
  pid_t pid_ = -1;
  int port_ = 0;
  std::string log_;
  double started_ = 0;  // steady clock, seconds
};

/// The jaguar-server built beside the running program (build/host/jaguar-server next to
/// build/tools/), else "jaguar-server" from the PATH.
std::string siblingServer();

}  // namespace jaguar::bench
