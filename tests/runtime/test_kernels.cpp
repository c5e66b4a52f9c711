#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <jaguar/test_shaders.hpp>
#include <jaguar/tool_shaders.hpp>

#include "runtime/buffer.hpp"
#include "runtime/error.hpp"
#include "runtime/kernel.hpp"
#include "runtime/sequence.hpp"
#include "runtime/spirv_layout.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar {
namespace {

class KernelTest : public test::VulkanTest {};

struct SaxpyPush {
  uint32_t n_vec4;
  float a;
};

// y = a x + y through vec4 loads, for several shapes (workgroup, vec4s per invocation):
// the result must not depend on the shape.
TEST_F(KernelTest, Vec4SaxpyMatchesTheCpuForEveryShape) {
  Context& ctx = context();
  uint64_t seed = 100;
  for (uint32_t wg : {8u, 64u, 256u})
    for (uint32_t per : {1u, 4u, 16u})
      for (uint32_t n_vec4 : {1u, 1000u, 65537u}) {
        SCOPED_TRACE(testing::Message() << "wg " << wg << " per " << per << " n " << n_vec4);
        auto x = test::randomFloats(n_vec4 * 4, seed++);
        auto y = test::randomFloats(n_vec4 * 4, seed++);
        const float a = 0.75f + static_cast<float>(seed % 7);
        auto kernel = ctx.kernel({"saxpy",
                                  test_shaders::runtime_saxpy,
                                  {Access::Read, Access::ReadWrite},
                                  sizeof(SaxpyPush),
                                  {wg, 1, 1},
                                  {per}});
        Buffer bx(ctx, x.size() * 4, MemoryUsage::Device, "x"),
            by(ctx, y.size() * 4, MemoryUsage::Device, "y");
        upload<float>(ctx, bx, x);
        upload<float>(ctx, by, y);
        Sequence seq(ctx);
        seq.begin();
        seq.dispatch(*kernel, {bx, by}, kernel->gridFor(n_vec4, per), SaxpyPush{n_vec4, a});
        seq.eval();
        auto out = download<float>(ctx, by, y.size());
        size_t bad = 0;
        for (size_t i = 0; i < y.size(); ++i) {
          const float want = a * x[i] + y[i];
          if (!(std::fabs(out[i] - want) <= 1e-6f * std::max(1.0f, std::fabs(want)))) ++bad;
        }
        EXPECT_EQ(bad, 0u);
      }
}

TEST_F(KernelTest, SpecializationConstantsChangeTheResult) {
  Context& ctx = context();
  const uint32_t n = 1000;
  Buffer out(ctx, n * 4, MemoryUsage::Device, "pattern");
  for (auto [scale, offset] : {std::pair{1u, 0u}, {3u, 7u}, {0u, 42u}, {1000u, 1u}}) {
    SCOPED_TRACE(testing::Message() << "scale " << scale << " offset " << offset);
    auto k = ctx.kernel({"affine_pattern",
                         test_shaders::runtime_affine_pattern,
                         {Access::Write},
                         4,
                         {64, 1, 1},
                         {scale, offset}});
    Sequence seq(ctx);
    seq.begin();
    seq.fill(out, test::kPoison);
    seq.dispatch(*k, {out}, {k->groupsFor(n)}, n);
    seq.eval();
    auto v = download<uint32_t>(ctx, out, n);
    for (uint32_t i = 0; i < n; ++i) ASSERT_EQ(v[i], i * scale + offset) << "at " << i;
  }
}

TEST_F(KernelTest, KernelsAreCachedByDescription) {
  Context& ctx = context();
  KernelDesc d{
      "affine_pattern", test_shaders::runtime_affine_pattern, {Access::Write}, 4, {64, 1, 1}, {2, 5}};
  auto a = ctx.kernel(d);
  auto b = ctx.kernel(d);
  EXPECT_EQ(a.get(), b.get());
  d.constants = {2, 6};
  EXPECT_NE(ctx.kernel(d).get(), a.get());
  d.local_size = {128, 1, 1};
  EXPECT_NE(
      d.hash(),
      KernelDesc(
          {"affine_pattern", test_shaders::runtime_affine_pattern, {Access::Write}, 4, {64, 1, 1}, {2, 6}})
          .hash());
}

TEST_F(KernelTest, WorkgroupBeyondTheDeviceLimitIsRefused) {
  Context& ctx = context();
  const uint32_t too_many = ctx.device().max_compute_workgroup_invocations * 2;
  try {
    ctx.kernel(
        {"saxpy", test_shaders::runtime_saxpy, {Access::Read, Access::ReadWrite}, 8, {too_many, 1, 1}, {1}});
    FAIL() << "a workgroup of " << too_many << " was accepted";
  } catch (const DeviceLimitError& e) {
    EXPECT_NE(std::string(e.what()).find("saxpy"), std::string::npos) << e.what();
  }
  EXPECT_THROW(
      ctx.kernel(
          {"saxpy", test_shaders::runtime_saxpy, {Access::Read, Access::ReadWrite}, 256, {64, 1, 1}, {1}}),
      DeviceLimitError);  // more push constants than any device offers
}

TEST_F(KernelTest, StorageRangeBeyondTheDeviceLimitIsAClearError) {
  Context& ctx = context();
  const uint64_t limit = ctx.device().max_storage_buffer_range;
  if (limit > (512ull << 20)) GTEST_SKIP() << "device allows " << (limit >> 20) << " MiB per binding";
  Buffer big(ctx, limit + (1 << 20), MemoryUsage::Device, "oversized");
  Buffer small(ctx, 1 << 20, MemoryUsage::Device, "small");
  auto k = ctx.kernel(
      {"copy_float", tool_shaders::runtime_copy_float, {Access::Read, Access::Write}, 4, {64, 1, 1}, {}});
  Sequence seq(ctx);
  seq.begin();
  try {
    seq.dispatch(*k, {big, small}, {1}, 1u);
    FAIL() << "a binding over maxStorageBufferRange was accepted";
  } catch (const DeviceLimitError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("maxStorageBufferRange"), std::string::npos) << msg;
    EXPECT_NE(msg.find("oversized"), std::string::npos) << msg;
    EXPECT_NE(msg.find(std::to_string(limit >> 20) + " MiB"), std::string::npos) << msg;
  }
  // A chunk within the limit binds fine.
  seq.dispatch(*k, {BufferRange(big, 0, limit / 2), small}, {1}, 1u);
  seq.eval();
}

// The kernel of shaders/runtime/copy_texels.comp for texels of `access`.
std::shared_ptr<const Kernel> texelCopy(Context& ctx, Access access) {
  return ctx.kernel({"copy_texels",
                     test_shaders::runtime_copy_texels,
                     {access, Access::Write},
                     4,
                     {64, 1, 1},
                     {texelBytes(access) / 4}});
}

// Records: out poisoned, words i * scale + offset written to `pattern` (`words` of them), and
// `texels` texels of `range` copied to out through a texel binding of `access`.
void recordPatternCopy(Context& ctx, Sequence& seq, Buffer& pattern, uint32_t words, uint32_t scale,
                       uint32_t offset, Access access, BufferRange range, Buffer& out, uint32_t texels) {
  auto write = ctx.kernel({"affine_pattern",
                           test_shaders::runtime_affine_pattern,
                           {Access::Write},
                           4,
                           {64, 1, 1},
                           {scale, offset}});
  auto copy = texelCopy(ctx, access);
  seq.fill(out, test::kPoison);
  seq.dispatch(*write, {pattern}, {write->groupsFor(words)}, words);
  seq.dispatch(*copy, {range, out}, {copy->groupsFor(texels)}, texels);
}

// A texel binding reads its range from its offset on, after a barrier from the kernel that
// wrote it (synchronization validation is on), reads 0 past the range, and its views are
// remade when the sequence is recorded again.
TEST_F(KernelTest, TexelBindingsReadTheirRangeAfterTheWriter) {
  Context& ctx = context();
  const uint32_t n = 1000, first = 64, count = 300;  // first * 4 bytes: a multiple of 256
  Buffer pattern(ctx, n * 4, MemoryUsage::Device, "pattern");
  Buffer out(ctx, n * 4, MemoryUsage::Device, "copy");
  Sequence seq(ctx);
  for (int round = 0; round < 2; ++round) {
    SCOPED_TRACE(testing::Message() << "round " << round);
    seq.begin();
    recordPatternCopy(ctx, seq, pattern, n, 3, 7, Access::Texels, BufferRange(pattern, first * 4, count * 4),
                      out, count + 10);
    seq.eval();
    auto v = download<uint32_t>(ctx, out, count + 11);
    for (uint32_t i = 0; i < count; ++i) ASSERT_EQ(v[i], (first + i) * 3 + 7) << "at " << i;
    for (uint32_t i = count; i < count + 10; ++i) ASSERT_EQ(v[i], 0u) << "past the range, at " << i;
    EXPECT_EQ(v[count + 10], test::kPoison);
  }
}

// Texel pairs and quadruples: 8- and 16-byte texels, in order, from the range's offset; a
// partial texel is refused.
TEST_F(KernelTest, WideTexelBindingsReadTheirWordsInOrder) {
  Context& ctx = context();
  for (Access access : {Access::Texels2, Access::Texels4}) {
    const uint32_t words = texelBytes(access) / 4;
    SCOPED_TRACE(testing::Message() << words << " words per texel");
    const uint32_t n = 1000, first = 64, texels = 300 / words;  // first * 4 bytes: a multiple of 256
    Buffer pattern(ctx, n * 4, MemoryUsage::Device, "pattern");
    Buffer out(ctx, n * 4, MemoryUsage::Device, "copy");
    Sequence seq(ctx);
    seq.begin();
    recordPatternCopy(ctx, seq, pattern, n, 5, 1, access, BufferRange(pattern, first * 4, texels * words * 4),
                      out, texels + 5);
    EXPECT_THROW(seq.dispatch(*texelCopy(ctx, access), {BufferRange(pattern, 0, texelBytes(access) + 4), out},
                              {1}, 1u),
                 DeviceLimitError);
    seq.eval();
    auto v = download<uint32_t>(ctx, out, words * (texels + 5) + 1);
    for (uint32_t i = 0; i < words * texels; ++i) ASSERT_EQ(v[i], (first + i) * 5 + 1) << "at " << i;
    for (uint32_t i = words * texels; i < words * (texels + 5); ++i)
      ASSERT_EQ(v[i], 0u) << "past the range, at " << i;
    EXPECT_EQ(v[words * (texels + 5)], test::kPoison);
  }
}

TEST_F(KernelTest, TexelBindingsOutsideTheDeviceLimitsAreClearErrors) {
  Context& ctx = context();
  const DeviceInfo& dev = ctx.device();
  Buffer b(ctx, 1 << 16, MemoryUsage::Device, "texels");
  auto copy = texelCopy(ctx, Access::Texels);
  Sequence seq(ctx);
  seq.begin();
  if (dev.min_texel_buffer_offset_alignment > 4) {
    try {
      seq.dispatch(*copy, {BufferRange(b, 4, 1024), b}, {1}, 1u);
      FAIL() << "a misaligned texel binding was accepted";
    } catch (const DeviceLimitError& e) {
      EXPECT_NE(std::string(e.what()).find("minTexelBufferOffsetAlignment"), std::string::npos) << e.what();
    }
  }
  try {
    seq.dispatch(*copy, {BufferRange(b, 0, 1022), b}, {1}, 1u);
    FAIL() << "a texel binding of a partial texel was accepted";
  } catch (const DeviceLimitError& e) {
    EXPECT_NE(std::string(e.what()).find("maxTexelBufferElements"), std::string::npos) << e.what();
  }
  seq.submit();
  seq.wait();
}

TEST_F(KernelTest, WrongBindingOrPushCountIsRefused) {
  Context& ctx = context();
  Buffer b(ctx, 64, MemoryUsage::Device, "b");
  auto k = ctx.kernel(
      {"copy_float", tool_shaders::runtime_copy_float, {Access::Read, Access::Write}, 4, {64, 1, 1}, {}});
  Sequence seq(ctx);
  seq.begin();
  EXPECT_THROW(seq.dispatch(*k, {b}, {1}, 1u), VulkanError);
  EXPECT_THROW(seq.dispatch(*k, {b, b}, {1}, uint64_t{1}), VulkanError);
  seq.submit();
  seq.wait();
}

}  // namespace
}  // namespace jaguar

namespace jaguar {
namespace {

// What a shader declares, read from its SPIR-V: storage and texel bindings, push-constant bytes.
TEST(SpirvLayout, ReadsBindingsAndPushConstants) {
  const SpirvLayout saxpy = readSpirvLayout(test_shaders::runtime_saxpy);
  EXPECT_EQ(saxpy.bindings, (std::vector<SpirvLayout::Binding>{SpirvLayout::Binding::StorageBuffer,
                                                               SpirvLayout::Binding::StorageBuffer}));
  EXPECT_EQ(saxpy.push_constant_bytes, 8u);  // uint n_vec4; float a
  const SpirvLayout texels = readSpirvLayout(test_shaders::runtime_copy_texels);
  EXPECT_EQ(texels.bindings, (std::vector<SpirvLayout::Binding>{SpirvLayout::Binding::TexelBuffer,
                                                                SpirvLayout::Binding::StorageBuffer}));
  EXPECT_EQ(texels.push_constant_bytes, 4u);
  const uint32_t junk[] = {1, 2, 3, 4, 5, 6};
  EXPECT_THROW(readSpirvLayout(junk), std::invalid_argument);
}

// A description that drifts from its shader fails where the kernel is made, saying how.
TEST_F(KernelTest, ADescriptionThatDisagreesWithItsShaderIsRefused) {
  Context& ctx = context();
  auto refused = [&](const KernelDesc& d, const std::string& words) {
    try {
      ctx.kernel(d);
      ADD_FAILURE() << d.name << " was made";
    } catch (const VulkanError& e) {
      EXPECT_NE(std::string(e.what()).find(words), std::string::npos) << e.what();
    }
  };
  const std::span<const uint32_t> saxpy = test_shaders::runtime_saxpy;
  refused({"saxpy texels", saxpy, {Access::Texels, Access::ReadWrite}, 8, {64, 1, 1}, {}},
          "binding 0: its shader declares a storage buffer, the description (KernelDesc::bindings) a texel "
          "buffer");
  refused({"saxpy short", saxpy, {Access::Read}, 8, {64, 1, 1}, {}},
          "binding 1: its shader declares a storage buffer, the description (KernelDesc::bindings) none");
  refused({"saxpy long", saxpy, {Access::Read, Access::ReadWrite, Access::Read}, 8, {64, 1, 1}, {}},
          "binding 2: its shader declares none");
  refused({"saxpy push", saxpy, {Access::Read, Access::ReadWrite}, 4, {64, 1, 1}, {}},
          "push constants span 8 bytes, the description gives 4");
}

}  // namespace
}  // namespace jaguar
