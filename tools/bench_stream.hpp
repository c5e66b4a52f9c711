// jaguar-bench stream: frames of many sizes through jaguar-server processes, per backend: start
// to ready (cold and with the pipeline cache file), latency percentiles, kernels made after
// ready (tools/bench_stream.cpp).
#pragma once

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

namespace jaguar::bench {

struct StreamArgs {
  std::string index;
  std::vector<std::string> queries;
  int frames = 240;
  // 3:4, 4:3, 9:16, 16:9, 1:1 and 2:3, long sides 267 to 1920.
  std::string sizes =
      "200x267,480x640,1080x1440,400x300,1280x960,360x640,1080x1920,640x360,1920x1080,854x480,400x400,"
      "1080x1080,320x480,1280x1920";
  std::string backends = "cpu,vulkan";
  int pipelines = 0;
  std::string server, json;
  std::vector<std::string> server_args;  // passed on to each jaguar-server
};
CLI::App* addStreamCommand(CLI::App& app, StreamArgs& args);
int runStream(const StreamArgs& args);

}  // namespace jaguar::bench
