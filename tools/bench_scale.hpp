// jaguar-bench scale: indexes of growing size (the given references plus generated covers) built
// by jaguar-index, then served by jaguar-server: per size the build time, the file's bytes per
// reference, the server's memory, latency and top-1 (tools/bench_scale.cpp).
#pragma once

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

namespace jaguar::bench {

struct ScaleArgs {
  std::vector<std::string> references;  // folders or CSVs, as jaguar-index build --images takes them
  std::string sizes = "1000,10000,100000";
  std::string work = "jaguar-bench-scale";
  std::vector<std::string> queries;  // labelled query CSVs, each reported on its own
  int synth_queries = 200;
  std::string synth_sources;  // jaguar-synth --sources (empty: procedural covers)
  std::string resolution = "400x533";
  std::string build_backend = "cpu", backend = "cpu";
  bool reuse = false;
  unsigned seed = 1;
  std::string json, plot;
  std::vector<std::string> server_args;
};
CLI::App* addScaleCommand(CLI::App& app, ScaleArgs& args);
int runScale(const ScaleArgs& args);

}  // namespace jaguar::bench
