// What the benchmarks that drive jaguar-server share (load, latency, scaling, stream): summary
// statistics of latency samples, query photos as request bodies, clients that drive a server
// over HTTP, the server in this process or as a process of its own (tools/bench_server.cpp).
#pragma once

#include <sys/types.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cmath>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "host/server.hpp"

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
  pid_t pid() const { return pid_; }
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

/// In a forked child: runs `program` (a path, or a name looked up in the PATH) with `args`;
/// where it cannot, says so on standard error and exits 127.
[[noreturn]] void execProgram(const std::string& program, const std::vector<std::string>& args);

/// A comma-separated list of numbers (std::invalid_argument naming `what` otherwise).
std::vector<int> intList(const std::string& s, const char* what);
std::vector<std::string> stringList(const std::string& s);
/// The backends of a comma list, each "vulkan" or "cpu".
std::vector<std::string> backendList(const std::string& list, const char* option);
/// A Context for the Vulkan backend (described into `device`); none for the CPU backend.
std::unique_ptr<Context> contextFor(const std::string& backend, std::string& device);
/// "0.75x, 1x equalised, 0.5x equalised, Fisher shortlist", or "none".
std::string retryList(const RecognizeOptions& options);
/// The recognition server in this process on a free loopback port, request logs off, warm
/// (pipelines 0: one per core); `recognize`: its settings (a request's k and mode override them).
std::unique_ptr<RecognitionServer> startServer(std::shared_ptr<const IndexFile> index, Context* context,
                                               int pipelines, int queue,
                                               const RecognizeOptions& recognize = {});
void writeJson(const std::string& path, const nlohmann::json& j);
/// "12.34 +- 1.23"
std::string meanStd(const std::vector<double>& v);

/// A request body and the reference it shows ("" unlabelled).
struct Query {
  std::string bytes, type, reference;
};
/// One row of a load table: requests, their latencies and answers.
struct Row {
  std::string backend;
  int pipelines = 0, clients = 0, requests = 0;
  double seconds = 0;
  std::vector<double> latency_ms, server_ms;
  int correct = 0, wrong = 0, errors = 0;
  double throughput() const { return seconds > 0 ? requests / seconds : 0; }
};

/// `requests` requests (query (first + i) % n) from `clients` threads, each with one
/// keep-alive connection to ports[client % ports.size()].
Row drive(const std::string& host, const std::vector<int>& ports, const std::vector<Query>& queries,
          bool labelled, int clients, int requests, int k, const std::string& mode = "", int first = 0);
/// The query files as request bodies: as stored, or (resolution "WxH") resized to that pixel
/// count and encoded as JPEG at quality 90, as the AR client sends them.
std::vector<Query> loadQueries(const std::vector<std::string>& sources, const std::string& resolution,
                               bool& labelled);
/// The options latency and scaling share: the index, the queries, their resolution.
void addIndexAndQueries(CLI::App& cmd, std::string& index, std::vector<std::string>& queries,
                        std::string& resolution);

/// The program `name` beside the running one: in the build tree (build/`folder`/`name` next to
/// build/tools/), installed (the same folder), else `name` from the PATH.
std::string siblingProgram(const std::string& folder, const std::string& name);
/// siblingProgram("host", "jaguar-server").
inline std::string siblingServer() { return siblingProgram("host", "jaguar-server"); }

}  // namespace jaguar::bench
