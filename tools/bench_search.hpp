// jaguar-bench search: nearest-neighbour search over Fisher-vector-like references, exact
// (CPU, Vulkan) against LSH and FLANN, by recall and query time (tools/bench_search.cpp).
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>

namespace jaguar::bench {

struct SearchArgs {
  std::string sizes = "1000,10000,100000";
  int queries = 200;
  int dims = 5248;
  int k = 10;
  uint64_t seed = 1;
  std::string json;
  // 0 / -1: LshParams' defaults.
  int tables = 0, bits = 0, probes = -1;
  int plain_bits = 10;  // a second, plain LSH index (0: none)
  int exact_queries = 10;
  std::string flann_checks = "128,512";
  bool no_vulkan = false;
  // 0: the device's default (ExactSearchShape::forDevice).
  uint32_t workgroup = 0, rows_per_invocation = 0, queries_per_invocation = 0;
  bool no_center = false;
  // Synthetic data (see the command's footer).
  float query_noise = 0.3f, spread_min = 0.25f, spread_max = 0.6f;
};
CLI::App* addSearchCommand(CLI::App& app, SearchArgs& args);
int runSearch(const SearchArgs& args);

}  // namespace jaguar::bench
