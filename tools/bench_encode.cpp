// jaguar-bench encode, words and gmm: Fisher-vector encoding (Vulkan vs Eigen vs VLFeat), an
// index's vocabulary words (Vulkan vs CPU) and GMM training time (ours vs VLFeat's vl_gmm).
#include "tools/bench_encode.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "index_builder/index_file.hpp"
#include "index_builder/training.hpp"
#include "pipeline/encoding.hpp"
#include "pipeline/features.hpp"
#include "pipeline/matcher.hpp"
#include "retrieval/vulkan_vocabulary.hpp"
#include "runtime/context.hpp"
#include "tools/common/tool_common.hpp"
#include "tools/synth/synthetic_image.hpp"

#ifdef JAGUAR_HAVE_VLFEAT
extern "C" {
#include <vl/fisher.h>
#include <vl/generic.h>
#include <vl/gmm.h>
#include <vl/random.h>
}
#endif

namespace jaguar::bench {
namespace {

using Clock = std::chrono::steady_clock;

double relativeError(const Eigen::Ref<const RowMatrixF>& got, const Eigen::Ref<const RowMatrixF>& want) {
  return double((got - want).norm()) / std::max<double>(want.norm(), 1e-30);
}

// SIFT descriptors (OpenCV) of the given images, or of generated 400x533 covers; images of more
// than `max_pixels` (0: no limit) downscaled to that many first.
std::vector<cv::Mat> descriptorSets(const std::vector<std::string>& paths, int generated,
                                    int max_pixels = 0) {
  OpenCvSift sift;
  std::vector<cv::Mat> sets;
  if (paths.empty()) {
    for (int i = 0; i < generated; ++i) {
      synth::TextureOptions t;
      // Dense enough for about the 1000 features a 400x533 photo gives.
      t.width = 400;
      t.height = 533;
      t.seed = 1000 + uint64_t(i);
      t.shapes = 300;
      sets.push_back(sift.extract(synth::toGray(synth::makeTexturedImage(t))).descriptors);
    }
  } else {
    for (const std::string& p : paths) {
      cv::Mat img = cv::imread(p, cv::IMREAD_GRAYSCALE);
      if (img.empty()) throw std::runtime_error("cannot decode " + p);
      if (max_pixels > 0 && img.total() > size_t(max_pixels)) {
        const double f = std::sqrt(double(max_pixels) / double(img.total()));
        cv::resize(img, img, cv::Size(), f, f, cv::INTER_AREA);
      }
      sets.push_back(sift.extract(img).descriptors);
    }
  }
  return sets;
}

#ifdef JAGUAR_HAVE_VLFEAT
Eigen::VectorXf vlfeatFisher(const EncodingModel& m, const RowMatrixF& y) {
  Eigen::VectorXf fv(m.fisherDims());
  vl_fisher_encode(fv.data(), VL_TYPE_FLOAT, m.gmm.means.data(), m.gmm.dims(), m.gmm.components(),
                   m.gmm.variances.data(), m.gmm.weights.data(), y.data(), y.rows(), VL_FISHER_FLAG_IMPROVED);
  return fv;
}
#endif

}  // namespace

// --- encode ---------------------------------------------------------------------------------

CLI::App* addEncodeCommand(CLI::App& app, EncodeArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "encode", "PCA + improved Fisher vector of one image's descriptors: Vulkan vs CPU (Eigen) vs VLFeat");
  cmd->footer(
      "Descriptors are OpenCV SIFT of the IMAGES (or of generated 400x533 covers). The model (PCA to --dims, "
      "GMM of --components) is trained on the descriptors of all images but the last --query-count, whose "
      "descriptors are encoded. 'one image': host wall clock per encode() call (upload, kernels, readback), "
      "median over queries x repeats, implementations taking turns; 'batch': encodeBatch of all query images "
      "at once, per image. VLFeat: Eigen PCA then vl_fisher_encode (VL_FISHER_FLAG_IMPROVED) on "
      "one thread. Fails when Vulkan or CPU differ from VLFeat by more than 1e-4 (relative "
      "L2).");
  cmd->add_option("images", a.images, "images to take descriptors from (any format OpenCV reads)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--generated", a.generated, "generated covers when no IMAGES are given")
      ->capture_default_str()
      ->check(CLI::Range(4, 1000));
  cmd->add_option("--query-count", a.queries, "images encoded (the rest train the model)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--repeats", a.repeats, "timed calls per query image and implementation")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--dims", a.dims, "PCA output dims")->capture_default_str()->check(CLI::Range(4, 128));
  cmd->add_option("--components", a.components, "GMM components")
      ->capture_default_str()
      ->check(CLI::Range(1, 256));
  cmd->add_option("--json", a.json,
                  "also write the rows as JSON: [{impl, mode, ms_median, ratio_vs_vlfeat}]");
  cmd->add_option("--rows-per-invocation", a.rows_per_invocation,
                  "Vulkan PCA and posterior kernels: descriptors per invocation (default: per device)")
      ->check(CLI::Range(1, 16));
  cmd->add_option("--components-per-invocation", a.components_per_invocation,
                  "Vulkan Fisher statistics kernel: components per invocation (default: per device)")
      ->check(CLI::Range(1, 32));
  cmd->add_option("--workgroup", a.workgroup,
                  "Vulkan kernels: invocations per workgroup (default: per device)")
      ->check(CLI::Range(1, 1024));
  return cmd;
}

int runEncode(const EncodeArgs& a) {
  const int wanted = a.images.empty() ? a.generated : int(a.images.size());
  if (wanted <= a.queries)
    throw std::runtime_error("need more images than --query-count (some train the model)");
  std::printf("encode: descriptors of %d %s; training the model...\n", wanted,
              a.images.empty() ? "generated covers" : "images");
  std::fflush(stdout);
  std::vector<cv::Mat> sets = descriptorSets(a.images, a.generated);
  std::vector<cv::Mat> queries(sets.end() - a.queries, sets.end());
  sets.resize(sets.size() - size_t(a.queries));
  EncodingTrainingOptions train;
  train.pca_dims = a.dims;
  train.gmm.components = a.components;
  const auto t_train = Clock::now();
  const EncodingModel model = trainEncodingModel(sets, {"opencv-sift", SiftOptions{}}, train);
  double descriptors = 0;
  for (const cv::Mat& q : queries) descriptors += q.rows;
  descriptors /= double(queries.size());

  Context context;
  std::printf(
      "model: PCA %d -> %d, GMM %d components, trained on %zu images in %.1f s; queries: %d images, "
      "%.0f descriptors each on average\ndevice: %s\n",
      kDescriptorLength, a.dims, a.components, sets.size(), msSince(t_train) / 1000, a.queries, descriptors,
      tools::describe(context.device()).c_str());
  EncoderShape shape = EncoderShape::forDevice(context.device(), a.components);
  if (a.rows_per_invocation) shape.rows_per_invocation = a.rows_per_invocation;
  if (a.components_per_invocation) shape.components_per_invocation = a.components_per_invocation;
  if (a.workgroup) shape.workgroup = a.workgroup;
  std::printf("Vulkan shape: %u descriptors and %u components per invocation, workgroups of %u\n",
              shape.rows_per_invocation, shape.components_per_invocation, shape.workgroup);
  VulkanFisherEncoder vulkan(context, model, shape);
  CpuFisherEncoder cpu(model);

  // Each implementation as a function of one image, for the turn-taking loop.
  struct Impl {
    std::string name;
    std::function<RowMatrixF(const cv::Mat&)> one;
    std::function<RowMatrixF(const std::vector<cv::Mat>&)> batch;
  };
  std::vector<Impl> impls;
#ifdef JAGUAR_HAVE_VLFEAT
  auto vl_one = [&](const cv::Mat& d) -> RowMatrixF {
    const cv::Mat f = d.isContinuous() ? d : d.clone();
    const RowMatrixF y = model.pca.project(Eigen::Map<const RowMatrixF>(f.ptr<float>(), f.rows, f.cols));
    return vlfeatFisher(model, y).transpose();
  };
  // One thread, as the other two: VLFeat's OpenMP threads only fight lavapipe's for 2 cores.
  vl_set_num_threads(1);
  impls.push_back({"vlfeat", vl_one, [&](const std::vector<cv::Mat>& s) {
                     RowMatrixF out(Eigen::Index(s.size()), model.fisherDims());
                     for (size_t b = 0; b < s.size(); ++b) out.row(Eigen::Index(b)) = vl_one(s[b]);
                     return out;
                   }});
#endif
  impls.push_back({cpu.name(), [&](const cv::Mat& d) { return cpu.encodeBatch({d}); },
                   [&](const std::vector<cv::Mat>& s) { return cpu.encodeBatch(s); }});
  impls.push_back({vulkan.name(), [&](const cv::Mat& d) { return vulkan.encodeBatch({d}); },
                   [&](const std::vector<cv::Mat>& s) { return vulkan.encodeBatch(s); }});

  const size_t n = impls.size();
  std::vector<std::vector<double>> one_ms(n), batch_ms(n);
  std::map<std::string, std::vector<double>> stage_ms;
  std::vector<double> worst_error(n, 0);
  const RowMatrixF reference = impls[0].batch(queries);    // VLFeat when present, else Eigen
  for (size_t k = 0; k < n; ++k) impls[k].batch(queries);  // warm-up: pipelines, buffers
  for (int r = 0; r < a.repeats; ++r) {
    for (size_t q = 0; q < queries.size(); ++q)
      for (size_t k = 0; k < n; ++k) {
        const auto t0 = Clock::now();
        const RowMatrixF fv = impls[k].one(queries[q]);
        one_ms[k].push_back(msSince(t0));
        worst_error[k] = std::max(worst_error[k], relativeError(fv, reference.row(Eigen::Index(q))));
        if (k + 1 == n)
          for (const StageTime& t : vulkan.lastTimes()) stage_ms[t.label].push_back(t.ms);
      }
    for (size_t k = 0; k < n; ++k) {
      const auto t0 = Clock::now();
      impls[k].batch(queries);
      batch_ms[k].push_back(msSince(t0) / double(queries.size()));
    }
  }

  std::vector<std::vector<std::string>> table = {{"impl", "mode", "ms per image",
                                                  std::string("ratio vs ") + (n == 3 ? "VLFeat" : "Eigen"),
                                                  "error vs it"}};
  nlohmann::json rows = nlohmann::json::array();
  for (const char* mode : {"one image", "batch"}) {
    const auto& ms = std::string(mode) == "batch" ? batch_ms : one_ms;
    const double base = tools::median(ms[0]);
    for (size_t k = 0; k < n; ++k) {
      const double m = tools::median(ms[k]), ratio = base > 0 ? m / base : 0;
      table.push_back({impls[k].name, mode, tools::fixed(m, 3), tools::fixed(ratio, 2),
                       k == 0 ? "-" : tools::fixed(worst_error[k] * 1e6, 2) + "e-6"});
      rows.push_back({{"impl", impls[k].name}, {"mode", mode}, {"ms_median", m}, {"ratio_vs_vlfeat", ratio}});
    }
  }
  std::printf("\n");
  tools::printTable(table);
  std::printf("\nVulkan device time by stage (one image):\n");
  std::vector<std::vector<std::string>> stages = {{"stage", "device ms median"}};
  for (const auto& [label, ms] : stage_ms) stages.push_back({label, tools::fixed(tools::median(ms), 3)});
  tools::printTable(stages);
  tools::requireCleanValidation(context);
  if (!a.json.empty()) {
    tools::writeJson(a.json, rows);
    std::printf("rows written to %s\n", a.json.c_str());
  }
  for (size_t k = 1; k < n; ++k)
    if (worst_error[k] > 1e-4) {
      std::fprintf(stderr, "jaguar-bench: %s differs from %s by %.2e (relative L2)\n", impls[k].name.c_str(),
                   impls[0].name.c_str(), worst_error[k]);
      return 1;
    }
  return 0;
}

// --- words ----------------------------------------------------------------------------------

CLI::App* addWordsCommand(CLI::App& app, WordsArgs& a) {
  CLI::App* cmd = app.add_subcommand(
      "words", "an index's vocabulary words and signatures of one frame's descriptors: Vulkan vs CPU");
  cmd->footer(
      "Descriptors are OpenCV SIFT of the IMAGES, each downscaled to 400x533's pixels. Host wall clock per "
      "quantize() call (with the Hamming signatures, as the recognizer asks; upload, kernel, readback on "
      "Vulkan; every core on the CPU), median over images x repeats, the two taking turns, and the "
      "kernel's device time. 'same words' and 'same signatures': the share of descriptors the two give "
      "alike (sums in another order may take a near tie the other way). Fails when fewer than 99% of the "
      "words agree.");
  cmd->add_option("--index", a.index, "index file with a vocabulary")->required()->check(CLI::ExistingFile);
  cmd->add_option("images", a.images, "images to take descriptors from (any format OpenCV reads)")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--repeats", a.repeats, "timed calls per image and implementation")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--json", a.json, "also write the rows as JSON: [{impl, ms_median, device_ms_median}]");
  return cmd;
}

int runWords(const WordsArgs& a) {
  const IndexFile index = IndexFile::open(a.index, false);
  const Vocabulary* vocabulary = index.vocabulary();
  if (!vocabulary) throw std::runtime_error(a.index + " has no vocabulary (jaguar-index build makes one)");
  const std::vector<cv::Mat> sets = descriptorSets(a.images, 0, 400 * 533);
  Context context;
  if (!VulkanVocabulary::fits(context.device(), *vocabulary))
    throw std::runtime_error("the vocabulary does not fit " + context.device().name);
  VulkanVocabulary device(context, *vocabulary);
  double descriptors = 0;
  for (const cv::Mat& d : sets) descriptors += d.rows;
  std::printf(
      "words: %zu images, %.0f descriptors each on average; vocabulary of %u words, branching %d, depth "
      "%d\ndevice: %s\n",
      sets.size(), descriptors / double(sets.size()), vocabulary->words(), vocabulary->branching(),
      vocabulary->depth(), tools::describe(context.device()).c_str());
  std::vector<double> cpu_ms, vulkan_ms, device_ms;
  size_t rows = 0, same_words = 0, same_signatures = 0;
  {  // a warm-up call each: the first touches the centres' pages and the device's buffers
    std::vector<uint64_t> unused;
    vocabulary->quantize(sets.front(), 1, &unused);
    device.quantize(sets.front(), 1, &unused);
  }
  for (const cv::Mat& d : sets) {
    for (int r = 0; r < a.repeats; ++r) {
      std::vector<uint64_t> cpu_sig, gpu_sig;
      auto t = Clock::now();
      const std::vector<uint32_t> cpu = vocabulary->quantize(d, 1, &cpu_sig);
      cpu_ms.push_back(msSince(t));
      t = Clock::now();
      const std::vector<uint32_t> gpu = device.quantize(d, 1, &gpu_sig);
      vulkan_ms.push_back(msSince(t));
      double k = 0;
      for (const StageTime& s : device.lastTimes()) k += s.ms;
      device_ms.push_back(k);
      if (r == 0)
        for (size_t i = 0; i < cpu.size(); ++i) {
          ++rows;
          same_words += cpu[i] == gpu[i];
          same_signatures += cpu[i] == gpu[i] && cpu_sig[i] == gpu_sig[i];
        }
    }
  }
  const double base = tools::median(cpu_ms), vulkan = tools::median(vulkan_ms),
               device_median = tools::median(device_ms);
  const double words_alike = double(same_words) / double(std::max<size_t>(rows, 1)),
               signatures_alike = double(same_signatures) / double(std::max<size_t>(rows, 1));
  const auto percent = [](double share) { return tools::fixed(100.0 * share, 2) + "%"; };
  std::vector<std::vector<std::string>> table = {
      {"impl", "ms median", "device ms median", "vs cpu", "same words", "same signatures"},
      {"cpu", tools::fixed(base, 3), "-", "1.00", "-", "-"},
      {"vulkan", tools::fixed(vulkan, 3), tools::fixed(device_median, 3), tools::fixed(vulkan / base, 2),
       percent(words_alike), percent(signatures_alike)}};
  std::printf("\n");
  tools::printTable(table);
  if (!a.json.empty()) {
    nlohmann::json j = nlohmann::json::array();
    j.push_back({{"impl", "cpu"}, {"ms_median", base}});
    j.push_back({{"impl", "vulkan"},
                 {"ms_median", vulkan},
                 {"device_ms_median", device_median},
                 {"same_words", words_alike},
                 {"same_signatures", signatures_alike}});
    tools::writeJson(a.json, j);
    std::printf("rows written to %s\n", a.json.c_str());
  }
  if (rows > 0 && words_alike < 0.99) {
    std::fprintf(stderr, "jaguar-bench: the Vulkan words agree with the CPU's on %s of the descriptors\n",
                 percent(words_alike).c_str());
    return 1;
  }
  return 0;
}

// --- gmm ------------------------------------------------------------------------------------

CLI::App* addGmmCommand(CLI::App& app, GmmArgs& a) {
  CLI::App* cmd = app.add_subcommand("gmm", "GMM training time: ours (index_builder/) vs VLFeat's vl_gmm");
  cmd->footer(
      "Data: rows drawn from a random mixture of --components diagonal Gaussians in --dims dims (means and "
      "variances spread like PCA-projected SIFT). Both trainers run --iterations EM iterations (no early "
      "stop) "
      "after their own initialisation (ours: k-means++ seeding; VLFeat: random data points), on all cores. "
      "Reported: wall clock of the whole training, per iteration, and the final average log-likelihood.");
  cmd->add_option("--rows", a.rows, "row counts to train on, comma-separated")->capture_default_str();
  cmd->add_option("--dims", a.dims, "dims of a row")->capture_default_str()->check(CLI::Range(1, 512));
  cmd->add_option("--components", a.components, "GMM components")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  cmd->add_option("--iterations", a.iterations, "EM iterations")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--seed", a.seed, "seed of the data and of the initialisation")->capture_default_str();
  return cmd;
}

namespace {

RowMatrixF mixtureSample(int64_t rows, int dims, int components, uint64_t seed) {
  synth::Rng rng(seed);
  RowMatrixF means(components, dims), sigmas(components, dims);
  for (int k = 0; k < components; ++k)
    for (int d = 0; d < dims; ++d) {
      // PCA'd SIFT: spread falls off with the dim; components overlap.
      const double spread = 60.0 / std::sqrt(1.0 + d);
      means(k, d) = float(spread * rng.normal());
      sigmas(k, d) = float(spread * (0.4 + 0.6 * double(rng.uniformInt(0, 1000)) / 1000.0));
    }
  RowMatrixF x(rows, dims);
  for (int64_t i = 0; i < rows; ++i) {
    const int k = int(rng.uniformInt(0, components - 1));
    for (int d = 0; d < dims; ++d) x(i, d) = means(k, d) + sigmas(k, d) * float(rng.normal());
  }
  return x;
}

}  // namespace

int runGmm(const GmmArgs& a) {
  std::vector<int64_t> row_counts;
  std::istringstream list(a.rows);
  for (std::string r; std::getline(list, r, ',');)
    if (!r.empty()) {
      const long long v = std::stoll(r);
      if (v < a.components) throw std::runtime_error("--rows: " + r + " is fewer rows than components");
      row_counts.push_back(v);
    }
  const unsigned threads = std::max(1u, std::thread::hardware_concurrency());
  std::printf("gmm: %d dims, %d components, %d EM iterations, %u threads\n", a.dims, a.components,
              a.iterations, threads);
  std::vector<std::vector<std::string>> table = {
      {"rows", "trainer", "total s", "ms per iteration", "avg log-likelihood", "ratio vs VLFeat"}};
  for (int64_t rows : row_counts) {
    std::printf("generating %lld rows...\n", static_cast<long long>(rows));
    std::fflush(stdout);
    const RowMatrixF x = mixtureSample(rows, a.dims, a.components, a.seed);
    double vl_seconds = 0;
#ifdef JAGUAR_HAVE_VLFEAT
    {
      const auto t0 = Clock::now();
      VlGMM* gmm = vl_gmm_new(VL_TYPE_FLOAT, vl_size(a.dims), vl_size(a.components));
      vl_gmm_set_initialization(gmm, VlGMMRand);
      vl_gmm_set_max_num_iterations(gmm, vl_size(a.iterations));
      vl_rand_seed(vl_get_rand(), a.seed);
      vl_gmm_cluster(gmm, x.data(), vl_size(rows));
      vl_seconds = msSince(t0) / 1000;
      Gmm g;
      const auto* p = static_cast<const float*>(vl_gmm_get_priors(gmm));
      g.weights = Eigen::Map<const Eigen::VectorXf>(p, a.components);
      g.means = Eigen::Map<const RowMatrixF>(static_cast<const float*>(vl_gmm_get_means(gmm)), a.components,
                                             a.dims);
      g.variances = Eigen::Map<const RowMatrixF>(static_cast<const float*>(vl_gmm_get_covariances(gmm)),
                                                 a.components, a.dims);
      vl_gmm_delete(gmm);
      table.push_back({std::to_string(rows), "vlfeat vl_gmm", tools::fixed(vl_seconds, 2),
                       tools::fixed(vl_seconds * 1000 / a.iterations, 1),
                       tools::fixed(g.averageLogLikelihood(x), 4), "1.00"});
    }
#endif
    GmmTrainingOptions o;
    o.components = a.components;
    o.max_iterations = a.iterations;
    o.tolerance = 0;  // exactly --iterations, as VLFeat
    o.seed = a.seed;
    const auto t0 = Clock::now();
    const GmmTrainingResult r = trainGmm(x, o);
    const double seconds = msSince(t0) / 1000;
    table.push_back({std::to_string(rows), "jaguar trainGmm", tools::fixed(seconds, 2),
                     tools::fixed(seconds * 1000 / std::max(1, r.iterations), 1),
                     tools::fixed(r.average_log_likelihood, 4),
                     vl_seconds > 0 ? tools::fixed(seconds / vl_seconds, 2) : "-"});
  }
  std::printf("\n");
  tools::printTable(table);
  return 0;
}

}  // namespace jaguar::bench
