// Subcommands of jaguar-bench for the compact representation and the vocabulary words
// (tools/bench_encode.cpp).
#pragma once

#include <CLI/CLI.hpp>
#include <cstdint>
#include <string>
#include <vector>

namespace jaguar::bench {

struct EncodeArgs {
  std::vector<std::string> images;
  int generated = 12;
  int queries = 4;
  int repeats = 10;
  int dims = 82;
  int components = 32;
  std::string json;
  // 0: the device's default (EncoderShape::forDevice).
  uint32_t rows_per_invocation = 0, components_per_invocation = 0, workgroup = 0;
};
CLI::App* addEncodeCommand(CLI::App& app, EncodeArgs& args);
int runEncode(const EncodeArgs& args);

struct GmmArgs {
  std::string rows = "100000,1000000";
  int dims = 82;
  int components = 32;
  int iterations = 20;
  uint64_t seed = 1;
};
CLI::App* addGmmCommand(CLI::App& app, GmmArgs& args);
int runGmm(const GmmArgs& args);

struct WordsArgs {
  std::string index;
  std::vector<std::string> images;
  int repeats = 10;
  std::string json;
};
CLI::App* addWordsCommand(CLI::App& app, WordsArgs& args);
int runWords(const WordsArgs& args);

}  // namespace jaguar::bench
