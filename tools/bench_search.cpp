// jaguar-bench search: exact search (CPU, Vulkan), LSH (plain and multi-probe) and FLANN's
// randomised kd-trees over synthetic Fisher-vector-like references, by recall against the exact
// top-k and by query time.
#include "tools/bench_search.hpp"

#include <sys/mman.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <flann/flann.hpp>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <utility>

#include "retrieval/lsh.hpp"
#include "retrieval/search.hpp"
#include "runtime/context.hpp"
#include "runtime/error.hpp"
#include "tools/common/tool_common.hpp"

namespace jaguar::bench {
namespace {

using Clock = std::chrono::steady_clock;

// --- synthetic Fisher vectors ----------------------------------------------------------------

uint64_t mix(uint64_t z) {
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

// A splitmix64 stream whose draws become approximate standard normals: the sum of four
// uniform bytes (Irwin-Hall), two per draw. Cheap enough for 500 M values in a second or so.
class NormalStream {
 public:
  explicit NormalStream(uint64_t seed) : state_(mix(seed + 0x9E3779B97F4A7C15ull)) {}
  uint64_t next() { return mix(state_ += 0x9E3779B97F4A7C15ull); }
  double uniform() { return double(next() >> 11) * 0x1.0p-53; }
  // n normals into out.
  void fill(float* out, int n) {
    int i = 0;
    for (; i + 2 <= n; i += 2) {
      const uint64_t w = next();
      out[i] = half(uint32_t(w));
      out[i + 1] = half(uint32_t(w >> 32));
    }
    if (i < n) out[i] = half(uint32_t(next()));
  }

 private:
  static float half(uint32_t w) {
    const int s = int(w & 255) + int(w >> 8 & 255) + int(w >> 16 & 255) + int(w >> 24);
    return float(s - 510) * (1.0f / 147.80f);  // mean 510, sd sqrt(4 (256^2 - 1) / 12)
  }
  uint64_t state_;
};

// Zeroed memory for a large matrix, in transparent huge pages where the kernel offers them
// (madvise mode): first touching 2 GB in 4 KiB pages costs seconds on a VM, in 2 MiB pages a
// fraction of that.
class HugeBuffer {
 public:
  HugeBuffer() = default;
  explicit HugeBuffer(size_t bytes) : bytes_(bytes) {
    void* p = mmap(nullptr, bytes, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (p == MAP_FAILED) throw std::runtime_error("cannot allocate " + std::to_string(bytes >> 20) + " MiB");
    madvise(p, bytes, MADV_HUGEPAGE);  // a hint: without huge pages the memory is merely slower to touch
    data_ = static_cast<float*>(p);
  }
  ~HugeBuffer() {
    if (data_) munmap(data_, bytes_);
  }
  HugeBuffer(HugeBuffer&& o) noexcept : data_(std::exchange(o.data_, nullptr)), bytes_(o.bytes_) {}
  HugeBuffer& operator=(HugeBuffer&& o) noexcept {
    std::swap(data_, o.data_);
    std::swap(bytes_, o.bytes_);
    return *this;
  }
  float* data() const { return data_; }

 private:
  float* data_ = nullptr;
  size_t bytes_ = 0;
};

struct SyntheticFv {
  HugeBuffer storage;  // the references, rows x dims
  int64_t rows = 0;
  int dims = 0;
  RowMatrixF queries;
  int64_t zero_rows = 0;

  Eigen::Map<RowMatrixF> refs() const { return {storage.data(), Eigen::Index(rows), dims}; }
  VectorSet set() const { return {storage.data(), rows, dims}; }
};

struct DataModel {
  float common = 1.0f;            // share of every vector: FVs all have some of every visual word
  float topic = std::sqrt(0.3f);  // a theme shared by about 50 groups (at least 8 themes)
  float group = std::sqrt(0.7f);  // an object family: a group of 20 references on average
  float spread_min = 0.25f, spread_max = 0.6f;  // a reference's own part, uniform per reference
  float query_noise = 0.3f;                     // a photo of a reference
  int group_size = 20, groups_per_topic = 50;
  int zero_every = 500;  // one reference in this many has no features: the zero vector
};

// Signed square root and L2 normalisation, as the improved Fisher vector ends.
void finishFisher(float* x, int dims) {
  double s = 0;
  for (int c = 0; c < dims; ++c) s += std::abs(x[c]);  // the squares of the roots to come
  for (int c = 0; c < dims; ++c) x[c] = std::copysign(std::sqrt(std::abs(x[c])), x[c]);
  const float inv = float(1.0 / std::sqrt(s));
  for (int c = 0; c < dims; ++c) x[c] *= inv;
}

void parallelRows(int64_t n, const std::function<void(int64_t, int64_t)>& body) {
  const int64_t threads =
      std::clamp<int64_t>(std::thread::hardware_concurrency(), 1, std::max<int64_t>(1, n / 64));
  std::vector<std::thread> pool;
  for (int64_t t = 0; t < threads; ++t) pool.emplace_back(body, n * t / threads, n * (t + 1) / threads);
  for (auto& th : pool) th.join();
}

// Reference r's latent vector (before the signed square root): common + topic + group +
// spread_r * noise_r, regenerable from (seed, r) alone, so that queries can be made from it.
// Every part is N(0, 1) per dim.
SyntheticFv makeData(int64_t n, int queries, int dims, uint64_t seed, const DataModel& m) {
  const int64_t groups = std::max<int64_t>(1, n / m.group_size);
  const int64_t topics = std::max<int64_t>(8, groups / m.groups_per_topic);
  RowMatrixF shared(1 + topics + groups, dims);  // row 0 common, then topics, then groups
  parallelRows(shared.rows(), [&](int64_t a, int64_t b) {
    for (int64_t i = a; i < b; ++i)
      NormalStream(mix(seed) ^ mix(uint64_t(i) + 1)).fill(shared.row(i).data(), dims);
  });
  std::vector<int64_t> group_of(static_cast<size_t>(n));
  std::vector<float> spread(static_cast<size_t>(n));
  NormalStream pick(seed * 3 + 1);
  SyntheticFv data;
  for (int64_t r = 0; r < n; ++r) {
    group_of[size_t(r)] =
        pick.uniform() * double(m.zero_every) < 1.0 ? -1 : int64_t(pick.next() % uint64_t(groups));
    spread[size_t(r)] = float(m.spread_min + (m.spread_max - m.spread_min) * pick.uniform());
    data.zero_rows += group_of[size_t(r)] < 0;
  }
  auto latent = [&](int64_t r, float* out) {
    const int64_t g = group_of[size_t(r)];
    NormalStream(mix(seed + 7) ^ mix(uint64_t(r) + 0x1000)).fill(out, dims);
    const float* c = shared.row(0).data();
    const float* t = shared.row(1 + g % topics).data();
    const float* gr = shared.row(1 + topics + g).data();
    const float s = spread[size_t(r)];
    for (int d = 0; d < dims; ++d) out[d] = m.common * c[d] + m.topic * t[d] + m.group * gr[d] + s * out[d];
  };
  data.storage = HugeBuffer(size_t(n) * size_t(dims) * sizeof(float));
  data.rows = n;
  data.dims = dims;
  parallelRows(n, [&](int64_t a, int64_t b) {
    for (int64_t r = a; r < b; ++r) {
      float* x = data.storage.data() + r * dims;
      if (group_of[size_t(r)] < 0) {
        std::fill(x, x + dims, 0.0f);
        continue;
      }
      latent(r, x);
      finishFisher(x, dims);
    }
  });
  data.queries.resize(queries, dims);
  std::vector<float> noise(static_cast<size_t>(dims));
  for (int q = 0; q < queries; ++q) {
    int64_t src;
    do src = int64_t(pick.next() % uint64_t(n));
    while (group_of[size_t(src)] < 0);
    float* x = data.queries.row(q).data();
    latent(src, x);
    NormalStream(mix(seed + 11) ^ mix(uint64_t(q) + 1)).fill(noise.data(), dims);
    for (int d = 0; d < dims; ++d) x[d] += m.query_noise * noise[size_t(d)];
    finishFisher(x, dims);
  }
  return data;
}

// --- measuring -----------------------------------------------------------------------------------

struct Row {
  int64_t n = 0;
  std::string method;
  double recall1 = 0, recall10 = 0, query_ms = 0, build_ms = 0, candidates = -1;
  std::string note;
};

// Recall@1 and @k against the exact results: the fraction of queries whose nearest row is the
// exact nearest, and of the exact top-k rows (valid ones) found in the top-k.
std::pair<double, double> recall(const SearchResult& got, const SearchResult& exact, int k) {
  double r1 = 0, rk = 0;
  const size_t n = exact.queries();
  for (size_t q = 0; q < n; ++q) {
    r1 += got.row(q, 0) == exact.row(q, 0);
    std::set<int64_t> want;
    for (int j = 0; j < k; ++j)
      if (exact.row(q, j) >= 0) want.insert(exact.row(q, j));
    int hit = 0;
    for (int j = 0; j < k; ++j) hit += want.count(got.row(q, j)) > 0;
    rk += want.empty() ? 1.0 : double(hit) / double(want.size());
  }
  return {r1 / double(n), rk / double(n)};
}

// Median ms of single-query calls over the first `count` queries.
double medianQueryMs(const std::function<void(const Eigen::Ref<const RowMatrixF>&)>& search,
                     const RowMatrixF& q, int count) {
  std::vector<double> ms;
  search(q.topRows(1));  // warm-up: pipelines, buffers, caches
  for (int i = 0; i < std::min<int>(count, int(q.rows())); ++i) {
    const auto t0 = Clock::now();
    search(q.middleRows(i, 1));
    ms.push_back(msSince(t0));
  }
  return tools::median(ms);
}

std::vector<int> parseList(const std::string& s, const char* what) {
  std::vector<int> out;
  std::istringstream list(s);
  for (std::string v; std::getline(list, v, ',');)
    if (!v.empty()) {
      const long long x = std::stoll(v);
      if (x < 1 || x > 100000000) throw std::runtime_error(std::string(what) + ": " + v + " is out of range");
      out.push_back(int(x));
    }
  return out;
}

// The exact distances' median at ranks 1, 2, k / 2, k, k + 1 and 2 k of a top-2k: how clear
// the neighbours are.
std::string difficulty(const SearchResult& exact) {
  const int k = exact.k / 2;
  std::string out;
  for (int j : std::set<int>{0, 1, k / 2 - 1, k - 1, k, 2 * k - 1}) {
    if (j < 0 || j >= exact.k) continue;
    std::vector<double> d;
    for (size_t q = 0; q < exact.queries(); ++q) d.push_back(exact.distance(q, j));
    out += (out.empty() ? "" : ", ") + std::string("d") + std::to_string(j + 1) + " " +
           tools::fixed(tools::median(d), 3);
  }
  return out;
}

}  // namespace

CLI::App* addSearchCommand(CLI::App& app, SearchArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "search", "nearest-neighbour search of Fisher vectors: exact (CPU, Vulkan) vs LSH vs FLANN kd-trees");
  cmd->footer(
      "Data: synthetic Fisher-vector-like unit vectors (signed square root of a latent Gaussian "
      "vector, then L2-normalised). A reference's latent vector is common + topic + group + s * own noise "
      "(all N(0,1) per dim, weights 1, sqrt(.3), sqrt(.7), s uniform in [--spread-min, --spread-max]); "
      "groups of 20 references on average, 50 groups a topic (at least 8 topics); one reference in 500 is "
      "the zero vector (no "
      "features). A query is a reference's latent vector plus --query-noise * noise: a photo of it. So a "
      "query's top 10 are its reference and group mates at graded distances (printed: the medians of the "
      "exact squared distances at some ranks). Recall is against the exact top-k (CpuExactSearch, "
      "computed in one batch): recall_at_1 the fraction of queries whose nearest is found, recall_at_10 the "
      "fraction of the exact top 10 in the top 10. query_ms: host wall clock of one search() call of one "
      "query, median over --query-count (exact methods: over --exact-queries), one thread except lavapipe. "
      "FLANN: randomised kd-trees (4 trees, FLANN's default for high dims) with the given checks (leaves "
      "visited), zero rows removed from the index.");
  cmd->add_option("--sizes", a.sizes, "reference counts, comma-separated")->capture_default_str();
  cmd->add_option("--query-count", a.queries, "queries")->capture_default_str()->check(CLI::Range(1, 100000));
  cmd->add_option("--dims", a.dims, "dims of a vector (Fisher vectors: 2 x 32 x 82 = 5248)")
      ->capture_default_str()
      ->check(CLI::Range(4, 100000));
  cmd->add_option("--k", a.k, "shortlist length: neighbours returned per query (recall@k)")
      ->capture_default_str()
      ->check(CLI::Range(1, 256));
  cmd->add_option("--seed", a.seed, "seed of the data")->capture_default_str();
  cmd->add_option(
      "--json", a.json,
      "also write the rows as JSON: [{n, method, recall_at_1, recall_at_10, query_ms, build_ms}]");
  cmd->add_option("--tables", a.tables, "LSH tables (default: LshParams)")->check(CLI::Range(1, 1024));
  cmd->add_option("--bits", a.bits, "LSH bits per table (default: LshParams)")->check(CLI::Range(1, 30));
  cmd->add_option("--probes", a.probes, "LSH multi-probe row: extra buckets per table (default: LshParams)")
      ->check(CLI::Range(0, 30));
  cmd->add_option("--plain-bits", a.plain_bits,
                  "bits of a second LSH index searched without multi-probe, as in the paper (0: none)")
      ->capture_default_str()
      ->check(CLI::Range(0, 30));
  cmd->add_option("--exact-queries", a.exact_queries, "queries timed one by one for the exact methods")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  cmd->add_option("--flann-checks", a.flann_checks, "FLANN rows, by checks (comma-separated; empty: none)")
      ->capture_default_str();
  cmd->add_flag("--no-vulkan", a.no_vulkan, "skip the Vulkan exact search");
  cmd->add_option("--workgroup", a.workgroup,
                  "Vulkan distance kernel: invocations per workgroup (default: per device)")
      ->check(CLI::Range(1, 1024));
  cmd->add_option("--rows-per-invocation", a.rows_per_invocation,
                  "Vulkan distance kernel: reference rows per invocation (default: per device)")
      ->check(CLI::Range(1, 16));
  cmd->add_option(
         "--queries-per-invocation", a.queries_per_invocation,
         "Vulkan distance kernel: queries per workgroup when a call has that many (default: per device)")
      ->check(CLI::Range(1, 16));
  cmd->add_flag("--no-center", a.no_center, "LSH: hash around the origin, not the mean (LshParams::center)");
  cmd->add_option("--query-noise", a.query_noise, "data: noise of a query")->capture_default_str();
  cmd->add_option("--spread-min", a.spread_min, "data: least own part of a reference")->capture_default_str();
  cmd->add_option("--spread-max", a.spread_max, "data: largest own part of a reference")
      ->capture_default_str();
  return cmd;
}

int runSearch(const SearchArgs& a) {
  const std::vector<int> sizes = parseList(a.sizes, "--sizes");
  const std::vector<int> checks = parseList(a.flann_checks, "--flann-checks");
  LshParams lsh;
  if (a.tables) lsh.tables = a.tables;
  if (a.bits) lsh.bits = a.bits;
  if (a.no_center) lsh.center = false;
  if (a.probes >= 0) lsh.probes = std::min(a.probes, lsh.bits);
  const int probes = lsh.probes;
  DataModel model;
  model.query_noise = a.query_noise;
  model.spread_min = a.spread_min;
  model.spread_max = a.spread_max;
  std::unique_ptr<Context> context;
  if (!a.no_vulkan) context = std::make_unique<Context>();
  std::printf("search: %d dims, %d queries, k = %d, LSH %d tables x %d bits (multi-probe: %d probes)\n",
              a.dims, a.queries, a.k, lsh.tables, lsh.bits, probes);
  if (context) std::printf("device: %s\n", tools::describe(context->device()).c_str());
  std::fflush(stdout);

  std::vector<Row> rows;
  for (int n : sizes) {
    const auto t_gen = Clock::now();
    const SyntheticFv data = makeData(n, a.queries, a.dims, a.seed, model);
    const VectorSet set = data.set();
    std::printf("\nn = %d: generated in %.1f s (%lld zero rows); ", n, msSince(t_gen) / 1000,
                static_cast<long long>(data.zero_rows));
    std::fflush(stdout);

    auto t0 = Clock::now();
    CpuExactSearch cpu(set);
    const double cpu_build = msSince(t0);
    t0 = Clock::now();
    const SearchResult exact2 = cpu.search(data.queries, 2 * a.k);
    std::printf("exact top-%d in %.1f s (batch); median exact squared distances by rank: %s\n", 2 * a.k,
                msSince(t0) / 1000, difficulty(exact2).c_str());
    SearchResult exact;
    exact.k = a.k;
    for (size_t q = 0; q < exact2.queries(); ++q)
      for (int j = 0; j < a.k; ++j) {
        exact.rows.push_back(exact2.row(q, j));
        exact.distances.push_back(exact2.distance(q, j));
      }
    std::fflush(stdout);
    auto add = [&](const std::string& method, const SearchResult& got, double query_ms, double build_ms,
                   double candidates = -1) {
      const auto [r1, rk] = recall(got, exact, a.k);
      rows.push_back({n, method, r1, rk, query_ms, build_ms, candidates, ""});
    };
    const auto cpu_ms =
        medianQueryMs([&](const auto& q) { cpu.search(q, a.k); }, data.queries, a.exact_queries);
    add(cpu.name(), exact, cpu_ms, cpu_build);

    if (context) {
      try {
        t0 = Clock::now();
        ExactSearchShape shape = ExactSearchShape::forDevice(context->device());
        if (a.workgroup) shape.workgroup = a.workgroup;
        if (a.rows_per_invocation) shape.rows_per_invocation = a.rows_per_invocation;
        if (a.queries_per_invocation) shape.queries_per_invocation = a.queries_per_invocation;
        VulkanExactSearch vulkan(*context, set, shape);
        const double build = msSince(t0);
        t0 = Clock::now();
        const SearchResult got = vulkan.search(data.queries, a.k);
        const double batch_ms = msSince(t0);
        std::string stages;
        for (const StageTime& st : vulkan.lastTimes())
          stages += " " + st.label + " " + tools::fixed(st.ms, 1) + ",";
        std::printf(
            "exact vulkan (workgroup %u, %u rows and %u queries per invocation): batch of %d queries in %.0f "
            "ms "
            "(device ms:%s)\n",
            shape.workgroup, shape.rows_per_invocation, shape.queries_per_invocation, a.queries, batch_ms,
            stages.c_str());
        const double ms =
            medianQueryMs([&](const auto& q) { vulkan.search(q, a.k); }, data.queries, a.exact_queries);
        add("exact vulkan", got, ms, build);
        tools::requireCleanValidation(*context);
      } catch (const VulkanError& e) {
        rows.push_back({n, "exact vulkan", 0, 0, 0, 0, -1, std::string("skipped: ") + e.what()});
      }
    }

    // The index as configured, searched with and without multi-probe; a plain one as in the paper.
    auto lshRows = [&](const LshParams& params, const std::vector<int>& probe_counts) {
      t0 = Clock::now();
      LshIndex index(set, params);
      const double build = msSince(t0);
      for (int p : probe_counts) {
        const SearchResult got = index.search(data.queries, a.k, p);
        const double candidates = index.lastStats().candidates;
        const double ms =
            medianQueryMs([&](const auto& q) { index.search(q, a.k, p); }, data.queries, a.queries);
        const std::string shape =
            std::to_string(params.tables) + " x " + std::to_string(params.bits) + " bits";
        add(p == 0 ? "lsh (" + shape + ")"
                   : "lsh multi-probe (" + shape + ", " + std::to_string(p) + " probes)",
            got, ms, build, candidates);
      }
    };
    lshRows(lsh, probes > 0 ? std::vector<int>{0, probes} : std::vector<int>{0});
    if (a.plain_bits > 0 && a.plain_bits != lsh.bits) {
      LshParams plain = lsh;
      plain.bits = a.plain_bits;
      plain.probes = 0;
      lshRows(plain, {0});
    }

    if (!checks.empty()) {
      flann::seed_random(unsigned(a.seed));
      flann::Matrix<float> dataset(data.storage.data(), size_t(n), size_t(a.dims));
      t0 = Clock::now();
      flann::Index<flann::L2<float>> flann_index(dataset, flann::KDTreeIndexParams(4));
      flann_index.buildIndex();
      for (int64_t r = 0; r < n; ++r)
        if (data.refs().row(r).squaredNorm() == 0) flann_index.removePoint(size_t(r));
      const double build = msSince(t0);
      for (int c : checks) {
        const flann::SearchParams params(c);
        std::vector<std::vector<size_t>> idx;
        std::vector<std::vector<float>> dist;
        auto run = [&](const Eigen::Ref<const RowMatrixF>& q) {
          const flann::Matrix<float> fq(const_cast<float*>(q.data()), size_t(q.rows()), size_t(a.dims));
          flann_index.knnSearch(fq, idx, dist, size_t(a.k), params);
        };
        run(data.queries);
        SearchResult got;
        got.k = a.k;
        got.rows.assign(size_t(a.queries) * size_t(a.k), -1);
        got.distances.assign(got.rows.size(), 0);
        for (size_t q = 0; q < idx.size(); ++q)
          for (size_t j = 0; j < idx[q].size() && j < size_t(a.k); ++j)
            got.rows[q * size_t(a.k) + j] = int64_t(idx[q][j]);
        const double ms = medianQueryMs(run, data.queries, a.queries);
        add("flann kd-tree (4 trees, " + std::to_string(c) + " checks)", got, ms, build);
      }
    }
  }

  std::printf("\n");
  std::vector<std::vector<std::string>> table = {
      {"n", "method", "recall@1", "recall@" + std::to_string(a.k), "query ms", "build ms", "candidates"}};
  std::string notes;
  for (const Row& r : rows) {
    if (!r.note.empty()) {
      table.push_back({std::to_string(r.n), r.method, "-", "-", "-", "-", "(see below)"});
      notes += "n = " + std::to_string(r.n) + ", " + r.method + ": " + r.note + "\n";
      continue;
    }
    table.push_back({std::to_string(r.n), r.method, tools::fixed(r.recall1, 4), tools::fixed(r.recall10, 4),
                     tools::fixed(r.query_ms, 3), tools::fixed(r.build_ms, 0),
                     r.candidates >= 0 ? tools::fixed(r.candidates, 0) : "-"});
  }
  tools::printTable(table);
  std::printf("%s", notes.c_str());
  if (!a.json.empty()) {
    nlohmann::json out = nlohmann::json::array();
    for (const Row& r : rows)
      if (r.note.empty())
        out.push_back({{"n", r.n},
                       {"method", r.method},
                       {"recall_at_1", r.recall1},
                       {"recall_at_10", r.recall10},
                       {"query_ms", r.query_ms},
                       {"build_ms", r.build_ms}});
    tools::writeJson(a.json, out);
    std::printf("rows written to %s\n", a.json.c_str());
  }
  return 0;
}

}  // namespace jaguar::bench
