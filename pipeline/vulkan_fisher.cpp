// VulkanFisherEncoder: shaders/encode/ driven over chunks of a batch.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <jaguar/shaders.hpp>
#include <numeric>
#include <stdexcept>
#include <thread>

#include "pipeline/encoding.hpp"
#include "pipeline/matcher.hpp"
#include "runtime/error.hpp"

namespace jaguar {

namespace {
// The push constants of encode/pca_project.comp and gmm_posteriors.comp (the rows), and of
// fisher_normalize.comp (the vector's length).
struct RowsPush {
  uint32_t rows;
};
struct LengthPush {
  uint32_t length;
};
}  // namespace
namespace {

constexpr uint32_t kPoison = 0xDEADBEEFu;
constexpr uint32_t kNormalizeWorkgroup = 256;  // WG in shaders/encode/fisher_normalize.comp
constexpr uint64_t kDescriptorBytes = kDescriptorLength * sizeof(float);
// A skipped component's log constant: exp of it minus any real one is 0, with no inf - inf.
constexpr float kSkippedLogConst = -1e30f;

}  // namespace

EncoderShape EncoderShape::forDevice(const DeviceInfo& device, int components) {
  EncoderShape s;
  if (device.isCpu()) {
    // Lavapipe runs a subgroup of 8 invocations as one SIMD thread and every load as a
    // per-lane gather, so register reuse is what pays: 4 descriptors per invocation share
    // each PCA row and GMM mean (8 are no faster and take 8x longer to compile), 8 components
    // each projected descriptor (jaguar-bench encode); workgroups of one subgroup give the
    // cores many to share.
    s.rows_per_invocation = 4;
    s.components_per_invocation = 8;
    s.workgroup = 8;
  }
  if (components > 0)
    s.components_per_invocation = std::gcd(s.components_per_invocation, uint32_t(components));
  return s;
}

void EncoderShape::check() const {
  if (rows_per_invocation < 1 || rows_per_invocation > 16)
    throw std::invalid_argument("EncoderShape::rows_per_invocation must lie in [1, 16]");
  if (components_per_invocation < 1 || components_per_invocation > 32)
    throw std::invalid_argument("EncoderShape::components_per_invocation must lie in [1, 32]");
  if (workgroup < 1 || workgroup > 1024)
    throw std::invalid_argument("EncoderShape::workgroup must lie in [1, 1024]");
  if (max_binding_bytes != 0 && max_binding_bytes < 64 * kDescriptorBytes)
    throw std::invalid_argument(
        "EncoderShape::max_binding_bytes must be 0 (the device's limit) or at least " +
        std::to_string(64 * kDescriptorBytes));
}

VulkanFisherEncoder::VulkanFisherEncoder(Context& context, EncodingModel model)
    : VulkanFisherEncoder(context, model, EncoderShape::forDevice(context.device(), model.gmm.components())) {
}

VulkanFisherEncoder::VulkanFisherEncoder(Context& context, EncodingModel model, const EncoderShape& shape)
    : FisherEncoder(std::move(model)), context_(context), shape_(shape), sequence_(context) {
  shape_.check();
  const Pca& pca = model_.pca;
  const Gmm& gmm = model_.gmm;
  const uint32_t k_count = static_cast<uint32_t>(gmm.components()), d = static_cast<uint32_t>(gmm.dims());
  if (k_count % shape_.components_per_invocation != 0)
    throw std::invalid_argument("EncoderShape::components_per_invocation (" +
                                std::to_string(shape_.components_per_invocation) + ") must divide the " +
                                std::to_string(k_count) + " GMM components");
  if (d > 256 || k_count > 256)
    throw std::invalid_argument("VulkanFisherEncoder: at most 256 PCA dims and 256 components");
  dims_padded_ = static_cast<int>(ceilDiv(d, 4) * 4);
  const uint32_t dp4 = static_cast<uint32_t>(dims_padded_ / 4);

  const std::array<uint32_t, 3> wg{shape_.workgroup, 1, 1};
  project_ = context.kernel({"pca_project",
                             shaders::encode_pca_project,
                             {Access::Read, Access::Read, Access::ReadWrite},
                             sizeof(RowsPush),
                             wg,
                             {shape_.rows_per_invocation, dp4, k_count}});
  posteriors_kernel_ = context.kernel({"gmm_posteriors",
                                       shaders::encode_gmm_posteriors,
                                       {Access::Read, Access::Read, Access::Read, Access::ReadWrite},
                                       sizeof(RowsPush),
                                       wg,
                                       {shape_.rows_per_invocation, dp4, k_count}});
  accumulate_ = context.kernel(
      {"fisher_accumulate",
       shaders::encode_fisher_accumulate,
       {Access::Read, Access::Read, Access::Read, Access::Read, Access::Read, Access::ReadWrite},
       0,
       wg,
       {shape_.components_per_invocation, dp4, k_count, d}});
  normalize_ = context.kernel({"fisher_normalize",
                               shaders::encode_fisher_normalize,
                               {Access::ReadWrite},
                               sizeof(LengthPush),
                               {kNormalizeWorkgroup, 1, 1},
                               {}});

  // The model, padded to whole vec4s with zeros (see shaders/encode/encode_common.glsl).
  const int dp = dims_padded_;
  std::vector<float> pca_data(static_cast<size_t>(kDescriptorLength) * (1 + dp), 0.0f);
  std::copy(pca.mean.data(), pca.mean.data() + kDescriptorLength, pca_data.begin());
  for (uint32_t r = 0; r < d; ++r)
    std::copy(pca.components.row(r).data(), pca.components.row(r).data() + kDescriptorLength,
              pca_data.begin() + (1 + r) * kDescriptorLength);
  std::vector<float> gmm_data(3ull * k_count * dp, 0.0f), scalars(3ull * k_count, 0.0f);
  for (uint32_t k = 0; k < k_count; ++k) {
    const bool skipped = gmm.weights[k] < Gmm::kMinWeight;
    double log_var = 0;
    for (uint32_t j = 0; j < d; ++j) {
      const float var = gmm.variances(k, j);
      gmm_data[k * dp + j] = gmm.means(k, j);
      gmm_data[(k_count + k) * dp + j] = 1.0f / var;
      gmm_data[(2 * k_count + k) * dp + j] = std::sqrt(1.0f / var);
      log_var += std::log(double(var));
    }
    scalars[k] = skipped ? kSkippedLogConst : float(std::log(double(gmm.weights[k])) - 0.5 * log_var);
    scalars[k_count + k] = skipped ? 0.0f : 1.0f / std::sqrt(gmm.weights[k]);
    scalars[2 * k_count + k] = skipped ? 0.0f : 1.0f / std::sqrt(2.0f * gmm.weights[k]);
  }
  pca_ = Buffer(context, pca_data.size() * sizeof(float), MemoryUsage::Device, "encoder pca");
  gmm_ = Buffer(context, gmm_data.size() * sizeof(float), MemoryUsage::Device, "encoder gmm");
  gmm_scalars_ = Buffer(context, scalars.size() * sizeof(float), MemoryUsage::Device, "encoder gmm scalars");
  upload<float>(context, pca_, pca_data);
  upload<float>(context, gmm_, gmm_data);
  upload<float>(context, gmm_scalars_, scalars);
}

void VulkanFisherEncoder::run(const std::vector<cv::Mat>& sets, const Chunk& chunk, bool fisher) {
  const uint64_t k_count = static_cast<uint64_t>(model_.gmm.components());
  const uint64_t length = static_cast<uint64_t>(model_.fisherDims());
  const uint64_t dp = static_cast<uint64_t>(dims_padded_);
  const uint64_t rows = std::max<uint64_t>(chunk.rows, 1);  // bindings may not be empty

  // Inputs: the chunk's descriptors one after another, and where each image's rows start.
  std::vector<float> host(chunk.rows * kDescriptorLength);
  std::vector<uint32_t> segments(chunk.sets + 1, 0);
  uint64_t at = 0;
  for (size_t s = 0; s < chunk.sets; ++s) {
    const cv::Mat& m = sets[chunk.first_set + s];
    if (m.rows > 0) std::memcpy(host.data() + at * kDescriptorLength, m.data, m.rows * kDescriptorBytes);
    at += static_cast<uint64_t>(m.rows);
    segments[s + 1] = static_cast<uint32_t>(at);
  }
  ensureCapacity(context_, descriptors_, rows * kDescriptorBytes, "encoder descriptors");
  ensureCapacity(context_, projected_, rows * dp * sizeof(float), "encoder projections");
  ensureCapacity(context_, posteriors_, rows * k_count * sizeof(float), "encoder posteriors");
  ensureCapacity(context_, segments_, segments.size() * sizeof(uint32_t), "encoder segments");
  ensureCapacity(context_, fisher_, std::max<uint64_t>(chunk.sets, 1) * length * sizeof(float),
                 "encoder fisher vectors");
  if (chunk.rows > 0) upload<float>(context_, descriptors_, host);
  upload<uint32_t>(context_, segments_, segments);

  const BufferRange descriptors(descriptors_, 0, rows * kDescriptorBytes);
  const BufferRange projected(projected_, 0, rows * dp * sizeof(float));
  const BufferRange posteriors(posteriors_, 0, rows * k_count * sizeof(float));
  const BufferRange fisher_out(fisher_, 0, std::max<uint64_t>(chunk.sets, 1) * length * sizeof(float));
  sequence_.begin();
  // Poison: an element no kernel writes shows as -6e18 (a test fails on it).
  sequence_.fill(projected, kPoison);
  if (fisher) sequence_.fill(fisher_out, kPoison);
  sequence_.timestamp("start");
  if (chunk.rows > 0) {
    const uint32_t n = static_cast<uint32_t>(chunk.rows);
    sequence_.dispatch(*project_, {descriptors, pca_, projected},
                       project_->gridFor(ceilDiv(n, shape_.rows_per_invocation) * (dp / 4)), RowsPush{n});
    sequence_.timestamp("pca");
    if (fisher) {
      sequence_.dispatch(*posteriors_kernel_, {projected, gmm_, gmm_scalars_, posteriors},
                         posteriors_kernel_->gridFor(n, shape_.rows_per_invocation), RowsPush{n});
      sequence_.timestamp("posteriors");
    }
  }
  if (fisher && chunk.sets > 0) {
    const uint64_t lanes = k_count / shape_.components_per_invocation * (dp / 4);
    sequence_.dispatch(*accumulate_, {projected, posteriors, gmm_, gmm_scalars_, segments_, fisher_out},
                       {accumulate_->groupsFor(lanes), static_cast<uint32_t>(chunk.sets), 1});
    sequence_.timestamp("fisher statistics");
    sequence_.dispatch(*normalize_, {fisher_out}, {static_cast<uint32_t>(chunk.sets), 1, 1},
                       LengthPush{static_cast<uint32_t>(length)});
    sequence_.timestamp("normalise");
  }
  sequence_.eval();
}

RowMatrixF VulkanFisherEncoder::project(const cv::Mat& descriptors) {
  const cv::Mat f = descriptorsAsFloat(descriptors, "encoder input");
  const uint64_t limit = shape_.max_binding_bytes
                             ? std::min(shape_.max_binding_bytes, context_.device().max_storage_buffer_range)
                             : context_.device().max_storage_buffer_range;
  if (static_cast<uint64_t>(f.rows) > limit / kDescriptorBytes)
    throw DeviceLimitError("VulkanFisherEncoder::project: " + std::to_string(f.rows) +
                           " descriptors exceed one storage-buffer binding (" + std::to_string(limit) +
                           " bytes) on " + context_.device().name);
  const int d = model_.pca.outputDims();
  RowMatrixF out(f.rows, d);
  if (f.rows == 0) return out;
  run({f}, {0, 1, 0, static_cast<uint64_t>(f.rows)}, false);
  times_ = sequence_.stageTimes();
  const std::vector<float> raw =
      download<float>(context_, projected_, static_cast<size_t>(f.rows) * dims_padded_);
  for (int i = 0; i < f.rows; ++i)
    std::copy(raw.begin() + i * dims_padded_, raw.begin() + i * dims_padded_ + d, out.row(i).data());
  return out;
}

RowMatrixF VulkanFisherEncoder::encodeBatch(const std::vector<cv::Mat>& input) {
  std::vector<cv::Mat> sets;
  sets.reserve(input.size());
  for (const cv::Mat& m : input) sets.push_back(descriptorsAsFloat(m, "encoder input"));
  const DeviceInfo& dev = context_.device();
  const uint64_t length = static_cast<uint64_t>(model_.fisherDims());
  const uint64_t limit = shape_.max_binding_bytes
                             ? std::min(shape_.max_binding_bytes, dev.max_storage_buffer_range)
                             : dev.max_storage_buffer_range;
  // Chunks: descriptors (the largest per-row buffer) and Fisher vectors within one binding,
  // images within one dispatch's workgroup rows.
  const uint64_t max_rows = limit / kDescriptorBytes;
  const uint64_t max_sets =
      std::min<uint64_t>({limit / (length * sizeof(float)), dev.max_compute_workgroup_count[1],
                          dev.max_compute_workgroup_count[0]});
  if (max_sets == 0)
    throw DeviceLimitError("VulkanFisherEncoder: one Fisher vector (" +
                           std::to_string(length * sizeof(float)) +
                           " bytes) exceeds a storage-buffer binding on " + dev.name);
  std::vector<Chunk> chunks;
  uint64_t row = 0;
  for (size_t s = 0; s < sets.size(); ++s) {
    const uint64_t n = static_cast<uint64_t>(sets[s].rows);
    if (n > max_rows)
      throw DeviceLimitError("VulkanFisherEncoder: image " + std::to_string(s) + " has " + std::to_string(n) +
                             " descriptors; one binding on " + dev.name + " holds " +
                             std::to_string(max_rows));
    if (chunks.empty() || chunks.back().rows + n > max_rows || chunks.back().sets == max_sets)
      chunks.push_back({s, 0, row, 0});
    ++chunks.back().sets;
    chunks.back().rows += n;
    row += n;
  }

  RowMatrixF out(static_cast<Eigen::Index>(sets.size()), static_cast<Eigen::Index>(length));
  std::vector<StageTime> total;
  for (const Chunk& c : chunks) {
    run(sets, c, true);
    accumulateStageTimes(total, sequence_.stageTimes());
    const std::vector<float> raw = download<float>(context_, fisher_, c.sets * length);
    std::copy(raw.begin(), raw.end(), out.row(static_cast<Eigen::Index>(c.first_set)).data());
  }
  times_ = total;
  return out;
}

}  // namespace jaguar
