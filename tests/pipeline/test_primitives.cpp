#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <jaguar/test_shaders.hpp>
#include <numeric>

#include "tests/support/primitives.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar {
namespace {

class PrimitivesTest : public test::VulkanTest {
 protected:
  // The device's own shape and a deliberately different one, so both paths are covered.
  std::vector<PrimitiveShape> shapes() {
    return {PrimitiveShape::forDevice(context().device()), PrimitiveShape{32, 2}, PrimitiveShape{256, 8}};
  }
};

TEST_F(PrimitivesTest, ReduceSumMatchesDoubleSum) {
  Context& ctx = context();
  uint64_t seed = 1;
  for (const auto& shape : shapes()) {
    Primitives prim(ctx, shape);
    for (uint32_t n : {1u, 7u, 1000u, 123457u, 2000000u}) {
      SCOPED_TRACE(testing::Message()
                   << "wg " << shape.workgroup << " per " << shape.items_per_invocation << " n " << n);
      auto data = test::randomFloats(n, seed++, 0.0f, 1.0f);
      Buffer in(ctx, n * 4ull, MemoryUsage::Device, "in");
      Buffer scratch(ctx, prim.reduceScratchFloats(n) * 4, MemoryUsage::Device, "scratch");
      Buffer result(ctx, 4, MemoryUsage::Device, "result");
      upload<float>(ctx, in, data);
      Sequence seq(ctx);
      seq.begin();
      seq.fill(result, test::kPoison);
      prim.reduceSum(seq, in, n, scratch, result);
      seq.eval();
      const double want = std::accumulate(data.begin(), data.end(), 0.0);
      const double got = download<float>(ctx, result, 1)[0];
      EXPECT_NEAR(got, want, 1e-5 * want + 1e-6);
    }
  }
}

TEST_F(PrimitivesTest, ExclusiveScanMatchesTheCpu) {
  Context& ctx = context();
  uint64_t seed = 50;
  for (const auto& shape : shapes()) {
    Primitives prim(ctx, shape);
    for (uint32_t n : {1u, 5u, 64u, 1000u, 70001u, 1500000u}) {
      SCOPED_TRACE(testing::Message()
                   << "wg " << shape.workgroup << " per " << shape.items_per_invocation << " n " << n);
      auto data = test::randomUints(n, seed++, 100);
      Buffer buf(ctx, n * 4ull, MemoryUsage::Device, "data");
      Buffer scratch(ctx, prim.scanScratchUints(n) * 4, MemoryUsage::Device, "scratch");
      upload<uint32_t>(ctx, buf, data);
      Sequence seq(ctx);
      seq.begin();
      seq.fill(scratch, test::kPoison);
      prim.exclusiveScan(seq, buf, n, scratch);
      seq.eval();
      std::vector<uint32_t> want(n);
      std::exclusive_scan(data.begin(), data.end(), want.begin(), 0u);
      auto got = download<uint32_t>(ctx, buf, n);
      size_t first_bad = n;
      for (size_t i = 0; i < n && first_bad == n; ++i)
        if (got[i] != want[i]) first_bad = i;
      EXPECT_EQ(first_bad, n) << "got " << got[first_bad] << " want " << want[first_bad];
    }
  }
}

// Compaction by atomic append, whose count sizes an indirect dispatch on the device: the
// count never comes to the host before the last stage has run.
TEST_F(PrimitivesTest, CompactionFeedsAnIndirectDispatch) {
  Context& ctx = context();
  Primitives prim = Primitives::forDevice(ctx);
  const uint32_t wg = 64;
  auto square = ctx.kernel({"square_counted",
                            test_shaders::runtime_square_counted,
                            {Access::Read, Access::Read, Access::Write},
                            0,
                            {wg, 1, 1},
                            {}});
  uint64_t seed = 900;
  for (uint32_t n : {1u, 100u, 5000u, 300000u}) {
    for (float threshold : {0.5f, 0.99f, 2.0f}) {
      SCOPED_TRACE(testing::Message() << "n " << n << " threshold " << threshold);
      auto values = test::randomFloats(n, seed++, 0.0f, 1.0f);
      Buffer in(ctx, n * 4ull, MemoryUsage::Device, "values");
      Buffer selected(ctx, n * 4ull, MemoryUsage::Device, "selected");
      Buffer squares(ctx, n * 4ull, MemoryUsage::Device, "squares");
      Buffer counter(ctx, 4, MemoryUsage::Device, "counter");
      Buffer args(ctx, 12, MemoryUsage::Device, "dispatch args");
      upload<float>(ctx, in, values);
      Sequence seq(ctx);
      seq.begin();
      seq.fill(counter, 0);
      seq.fill(squares, test::kPoison);
      seq.fill(args, test::kPoison);
      prim.compactAbove(seq, in, n, threshold, selected, counter);
      prim.indirectArgs(seq, counter, args, wg);
      seq.dispatchIndirect(*square, {selected, counter, squares}, args);
      seq.eval();

      std::vector<float> want;
      for (float v : values)
        if (v > threshold) want.push_back(v * v);
      const uint32_t count = download<uint32_t>(ctx, counter, 1)[0];
      ASSERT_EQ(count, want.size());
      auto a = download<uint32_t>(ctx, args, 3);
      EXPECT_EQ(a[0], (count + wg - 1) / wg);
      EXPECT_EQ(a[1], 1u);
      EXPECT_EQ(a[2], 1u);
      auto got = download<float>(ctx, squares, count);
      std::sort(got.begin(), got.end());  // append order is not fixed
      std::sort(want.begin(), want.end());
      EXPECT_EQ(got, want);
      if (count < n) {  // nothing written past the count
        auto rest = download<uint32_t>(ctx, squares, 1, count * 4ull);
        EXPECT_EQ(rest[0], test::kPoison);
      }
    }
  }
}

}  // namespace
}  // namespace jaguar
