// jaguar-bench scale: how the index and the server grow with the references. For each size, the
// given references plus as many generated covers (jaguar-synth) as make up the size are built
// into an index by jaguar-index, then served by jaguar-server: the build's time, the file's bytes
// per reference, the server's memory, and latency and top-1 on labelled photos and on generated
// queries of the generated covers. The programs are the user's own, run as processes.
#include "tools/bench_scale.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "index_builder/builder.hpp"
#include "tools/bench_server.hpp"
#include "tools/common/plot.hpp"
#include "tools/common/tool_common.hpp"

namespace jaguar::bench {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// Runs `program` with `args`, its output on ours; the seconds it took. Throws
// std::runtime_error when it cannot start or fails.
double runProgram(const std::string& program, const std::vector<std::string>& args) {
  const auto t0 = std::chrono::steady_clock::now();
  const pid_t pid = ::fork();
  if (pid < 0) throw std::runtime_error("cannot start " + program + " (fork failed)");
  if (pid == 0) execProgram(program, args);
  int status = 0;
  ::waitpid(pid, &status, 0);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw std::runtime_error(program + " failed (exit status " +
                             std::to_string(WIFEXITED(status) ? WEXITSTATUS(status) : -1) + ")");
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// A /proc/PID/status field in MiB ("VmRSS", "VmHWM"); 0 when absent.
double procMiB(pid_t pid, const std::string& field) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind(field + ":", 0) == 0) return std::atof(line.c_str() + field.size() + 1) / 1024.0;
  return 0;
}

struct SetResult {
  std::string name;
  int queries = 0, correct = 0;
  std::vector<double> latency_ms;  // sorted
};

struct ScaleRow {
  size_t references = 0, generated = 0;
  double build_s = -1;  // -1: reused
  uint64_t bytes = 0;
  double ready_s = 0, rss_mib = 0, peak_rss_mib = 0;
  std::vector<double> latency_ms;  // the labelled sets' requests, sorted
  std::vector<SetResult> sets;
};

// "smvs" for ../shared/data/queries/smvs/labels.csv: the CSV's folder, else its stem.
std::string setName(const std::string& csv) {
  const fs::path p(csv);
  const std::string folder = p.parent_path().filename().string();
  return folder.empty() ? p.stem().string() : folder;
}

}  // namespace

CLI::App* addScaleCommand(CLI::App& app, ScaleArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "scale",
      "the index and the server as the references grow: for each size, the given references plus generated "
      "covers (jaguar-synth) built by jaguar-index, then served by jaguar-server: build time, file bytes per "
      "reference, the server's memory, p50/p99 latency and top-1 on labelled photos and generated queries");
  cmd->add_option(
         "--references", a.references,
         "the real references: folders or CSVs, as jaguar-index build --images takes them (repeatable); "
         "every index holds them all")
      ->required();
  cmd->add_option("--sizes", a.sizes,
                  "index sizes in references, comma-separated (each at least the real ones)")
      ->capture_default_str();
  cmd->add_option("--work", a.work,
                  "folder for the generated covers and the indexes (SIZE/synth, SIZE/index.jgi); large")
      ->capture_default_str();
  cmd->add_option(
      "--queries", a.queries,
      "labelled query CSVs (query,reference) whose references are among --references, each reported "
      "on its own, e.g. ../shared/data/queries/smvs/labels.csv (repeatable)");
  cmd->add_option("--synth-queries", a.synth_queries,
                  "generated query photos of each size's generated covers (a tenth of them of covers not in "
                  "the index)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--synth-sources", a.synth_sources,
                  "jaguar-synth --sources: photos to cut the covers from (default: procedural textures)")
      ->check(CLI::ExistingDirectory);
  cmd->add_option("--resolution", a.resolution, "query size (pixel count, aspect kept), sent as JPEG")
      ->capture_default_str();
  cmd->add_option("--build-backend", a.build_backend, "jaguar-index build --backend")
      ->capture_default_str()
      ->check(CLI::IsMember({"cpu", "vulkan"}));
  cmd->add_option("--backend", a.backend, "jaguar-server --backend")
      ->capture_default_str()
      ->check(CLI::IsMember({"cpu", "vulkan"}));
  cmd->add_flag("--reuse", a.reuse,
                "keep what the work folder already holds for a size (its covers, its index: the build time "
                "is then not measured) instead of making it again");
  cmd->add_option("--seed", a.seed, "jaguar-synth --seed")->capture_default_str();
  cmd->add_option("--server-arg", a.server_args,
                  "an argument for each jaguar-server (repeat it: --server-arg=--pipelines --server-arg=1)");
  cmd->add_option("--json", a.json, "also write the rows to this JSON file");
  cmd->add_option("--plot", a.plot, "also write the curves against the size as a PNG");
  cmd->footer(
      "Each size's index is built by jaguar-index build (defaults, --backend as given) from the references "
      "and "
      "SIZE/synth/covers.csv, and served by a jaguar-server of its own; one client sends every query once, "
      "k = 5. Latency is the client's over the --queries photos (the generated queries when none are given). "
      "RSS and peak RSS are the server's (/proc) after the queries: the index is mapped, so its pages count "
      "where they were read.");
  return cmd;
}

int runScale(const ScaleArgs& a) {
  std::vector<int> sizes = intList(a.sizes, "--sizes");
  std::sort(sizes.begin(), sizes.end());
  size_t real = 0;
  for (const std::string& r : a.references) real += listImages(r).size();
  for (int n : sizes)
    if (n < 1 || size_t(n) < real)
      throw std::invalid_argument("--sizes: " + std::to_string(n) + " is fewer than the " +
                                  std::to_string(real) +
                                  " references of --references (every index holds them all)");
  const std::string synth = siblingProgram("tools", "jaguar-synth"),
                    indexer = siblingProgram("index_builder", "jaguar-index"), server = siblingServer();
  std::vector<ScaleRow> rows;
  for (int n : sizes) {
    ScaleRow row;
    row.references = size_t(n);
    row.generated = size_t(n) - real;
    const fs::path dir = fs::path(a.work) / std::to_string(n);
    fs::create_directories(dir);
    const fs::path covers = dir / "synth" / "covers.csv", index = dir / "index.jgi";
    if (row.generated > 0 && !(a.reuse && fs::exists(covers))) {
      std::fprintf(stderr, "scale %d: generating %zu covers ...\n", n, row.generated);
      std::vector<std::string> args = {
          "--out",         (dir / "synth").string(),        "--covers", std::to_string(row.generated),
          "--query-count", std::to_string(a.synth_queries), "--seed",   std::to_string(a.seed)};
      if (!a.synth_sources.empty()) args.insert(args.end(), {"--sources", a.synth_sources});
      runProgram(synth, args);
    }
    if (!(a.reuse && fs::exists(index))) {
      std::fprintf(stderr, "scale %d: building the index (%zu references, %zu generated) ...\n", n,
                   row.references, row.generated);
      std::vector<std::string> args = {"build", "--backend", a.build_backend, "--out", index.string()};
      for (const std::string& r : a.references) args.insert(args.end(), {"--images", r});
      if (row.generated > 0) args.insert(args.end(), {"--images", covers.string()});
      row.build_s = runProgram(indexer, args);
    }
    row.bytes = fs::file_size(index);
    std::fprintf(stderr, "scale %d: serving it ...\n", n);
    std::vector<std::string> args = {"--index",     index.string(), "--port",
                                     "0",           "--backend",    a.backend,
                                     "--log-level", "warn",         "--allow-other-extractor"};
    args.insert(args.end(), a.server_args.begin(), a.server_args.end());
    ServerProcess process(server, args, 600);
    row.ready_s = process.waitReady(600);
    std::vector<std::pair<std::string, std::string>> sets;  // name, CSV
    for (const std::string& q : a.queries) sets.emplace_back(setName(q), q);
    if (row.generated > 0 && a.synth_queries > 0)
      sets.emplace_back("synthetic", (dir / "synth" / "queries.csv").string());
    for (const auto& [name, csv] : sets) {
      bool labelled = false;
      const std::vector<Query> queries = loadQueries({csv}, a.resolution, labelled);
      if (!labelled) throw std::invalid_argument(csv + " is not a labelled CSV (query,reference)");
      std::fprintf(stderr, "scale %d: %zu queries of %s ...\n", n, queries.size(), name.c_str());
      const Row r = drive("127.0.0.1", {process.port()}, queries, true, 1, int(queries.size()), 5);
      row.sets.push_back({name, int(queries.size()), r.correct, r.latency_ms});
      if (name != "synthetic" || a.queries.empty())
        row.latency_ms.insert(row.latency_ms.end(), r.latency_ms.begin(), r.latency_ms.end());
    }
    std::sort(row.latency_ms.begin(), row.latency_ms.end());
    row.rss_mib = procMiB(process.pid(), "VmRSS");
    row.peak_rss_mib = procMiB(process.pid(), "VmHWM");
    rows.push_back(std::move(row));
  }

  std::printf(
      "jaguar-bench scale: %zu real references plus generated covers; server --backend %s, queries at %s, "
      "k = 5, one client\n",
      real, a.backend.c_str(), a.resolution.c_str());
  std::vector<std::string> header = {"references", "generated", "build s", "refs/s", "file MB", "KB/ref",
                                     "ready s",    "RSS MB",    "peak MB", "p50 ms", "p99 ms"};
  std::vector<std::string> names;
  for (const ScaleRow& r : rows)
    for (const SetResult& s : r.sets)
      if (std::find(names.begin(), names.end(), s.name) == names.end()) names.push_back(s.name);
  for (const std::string& name : names) header.push_back("top-1 " + name);
  std::vector<std::vector<std::string>> table = {header};
  json out = {{"real_references", real},
              {"backend", a.backend},
              {"build_backend", a.build_backend},
              {"resolution", a.resolution},
              {"rows", json::array()}};
  tools::Series p50{"p50 ms", {}, {}}, p99{"p99 ms", {}, {}}, per_ref{"KB per reference", {}, {}};
  std::vector<tools::Series> top1;
  for (const std::string& name : names) top1.push_back({"top-1 % " + name, {}, {}});
  for (const ScaleRow& r : rows) {
    const double kb = double(r.bytes) / double(r.references) / 1024.0;
    const double lp50 = percentile(r.latency_ms, 50), lp99 = percentile(r.latency_ms, 99);
    std::vector<std::string> line = {std::to_string(r.references),
                                     std::to_string(r.generated),
                                     r.build_s < 0 ? "-" : tools::fixed(r.build_s, 0),
                                     r.build_s <= 0 ? "-" : tools::fixed(double(r.references) / r.build_s, 1),
                                     tools::fixed(double(r.bytes) / 1e6, 0),
                                     tools::fixed(kb, 0),
                                     tools::fixed(r.ready_s, 1),
                                     tools::fixed(r.rss_mib, 0),
                                     tools::fixed(r.peak_rss_mib, 0),
                                     tools::fixed(lp50, 1),
                                     tools::fixed(lp99, 1)};
    json sets = json::object();
    const double x = std::log10(double(r.references));
    for (size_t k = 0; k < names.size(); ++k) {
      const auto s =
          std::find_if(r.sets.begin(), r.sets.end(), [&](const SetResult& v) { return v.name == names[k]; });
      if (s == r.sets.end() || s->queries == 0) {
        line.push_back("-");
        continue;
      }
      const double top = 100.0 * s->correct / s->queries;
      line.push_back(tools::fixed(top, 1) + "%");
      top1[k].x.push_back(x);
      top1[k].y.push_back(top);
      sets[s->name] = {{"queries", s->queries},
                       {"correct", s->correct},
                       {"top1", top / 100},
                       {"p50_ms", percentile(s->latency_ms, 50)},
                       {"p99_ms", percentile(s->latency_ms, 99)}};
    }
    table.push_back(line);
    p50.x.push_back(x);
    p50.y.push_back(lp50);
    p99.x.push_back(x);
    p99.y.push_back(lp99);
    per_ref.x.push_back(x);
    per_ref.y.push_back(kb);
    out["rows"].push_back({{"references", r.references},
                           {"generated", r.generated},
                           {"build_s", r.build_s < 0 ? json(nullptr) : json(r.build_s)},
                           {"bytes", r.bytes},
                           {"bytes_per_reference", double(r.bytes) / double(r.references)},
                           {"ready_s", r.ready_s},
                           {"rss_mib", r.rss_mib},
                           {"peak_rss_mib", r.peak_rss_mib},
                           {"p50_ms", lp50},
                           {"p99_ms", lp99},
                           {"sets", sets}});
  }
  tools::printTable(table);
  if (!a.json.empty()) {
    writeJson(a.json, out);
    std::printf("rows written to %s\n", a.json.c_str());
  }
  if (!a.plot.empty()) {
    std::vector<tools::Series> series = {p50, p99, per_ref};
    series.insert(series.end(), top1.begin(), top1.end());
    tools::PlotOptions o;
    o.title = "jaguar-bench scale (" + a.backend + ", " + a.resolution + ")";
    o.x_label = "log10 references";
    o.y_label = "ms, KB per ref, top-1 %";
    tools::writeLinePlot(a.plot, series, o);
    std::printf("plot written to %s\n", a.plot.c_str());
  }
  return 0;
}

}  // namespace jaguar::bench
