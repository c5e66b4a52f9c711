#include <gtest/gtest.h>

#include <jaguar/tool_shaders.hpp>

#include "runtime/buffer.hpp"
#include "runtime/error.hpp"
#include "runtime/sequence.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar {
namespace {

class SequenceTest : public test::VulkanTest {
 protected:
  std::shared_ptr<const Kernel> copyKernel() {
    return context().kernel(
        {"copy_float", tool_shaders::runtime_copy_float, {Access::Read, Access::Write}, 4, {64, 1, 1}, {}});
  }
};

TEST(BarrierTracker, OrdersReadAfterWriteOnce) {
  BarrierTracker t;
  auto buf = reinterpret_cast<VkBuffer>(uintptr_t{1});
  const auto cs = VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT;
  EXPECT_FALSE(t.before({{buf, cs, VK_ACCESS_SHADER_WRITE_BIT, true}}).needed());  // first use
  auto raw = t.before({{buf, cs, VK_ACCESS_SHADER_READ_BIT, false}});
  EXPECT_TRUE(raw.needed());
  EXPECT_EQ(raw.src_access, static_cast<VkAccessFlags>(VK_ACCESS_SHADER_WRITE_BIT));
  EXPECT_EQ(raw.dst_access, static_cast<VkAccessFlags>(VK_ACCESS_SHADER_READ_BIT));
  EXPECT_FALSE(t.before({{buf, cs, VK_ACCESS_SHADER_READ_BIT, false}}).needed());  // already visible
  auto war = t.before({{buf, cs, VK_ACCESS_SHADER_WRITE_BIT, true}});
  EXPECT_TRUE(war.needed());
}

TEST(BarrierTracker, IndependentBuffersNeedNoBarrier) {
  BarrierTracker t;
  auto a = reinterpret_cast<VkBuffer>(uintptr_t{1}), b = reinterpret_cast<VkBuffer>(uintptr_t{2});
  const auto cs = VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT;
  EXPECT_FALSE(t.before({{a, cs, VK_ACCESS_SHADER_WRITE_BIT, true}}).needed());
  EXPECT_FALSE(t.before({{b, cs, VK_ACCESS_SHADER_WRITE_BIT, true}}).needed());
  // Both were written: one barrier covers both reads.
  EXPECT_TRUE(t.before({{a, cs, VK_ACCESS_SHADER_READ_BIT, false}, {b, cs, VK_ACCESS_SHADER_READ_BIT, false}})
                  .needed());
}

TEST_F(SequenceTest, DependentCopiesGetBarriersAndGiveTheRightResult) {
  Context& ctx = context();
  const uint32_t n = 10000;
  auto data = test::randomFloats(n, 5);
  Buffer a(ctx, n * 4, MemoryUsage::Device, "a"), b(ctx, n * 4, MemoryUsage::Device, "b"),
      c(ctx, n * 4, MemoryUsage::Device, "c");
  upload<float>(ctx, a, data);
  auto k = copyKernel();
  Sequence seq(ctx);
  seq.begin();
  seq.fill(b, test::kPoison);
  seq.fill(c, test::kPoison);
  seq.dispatch(*k, {a, b}, {k->groupsFor(n)}, n);  // after fill(b): write after write
  seq.dispatch(*k, {b, c}, {k->groupsFor(n)}, n);  // reads b: read after write
  seq.eval();
  EXPECT_EQ(seq.dispatchCount(), 2u);
  EXPECT_EQ(seq.barrierCount(), 3u);  // b's WAW, b's RAW + c's WAW in one, the host barrier
  EXPECT_EQ(download<float>(ctx, c, n), data);
}

// The validation layer must catch what the automatic barriers prevent: with them off, a
// read after a write is a hazard. Proves the zero-message checks of the other tests can fail.
TEST_F(SequenceTest, MissingBarrierIsReportedBySynchronizationValidation) {
  Context& ctx = context();
  if (!ctx.validation()) GTEST_SKIP() << "needs JAGUAR_VK_VALIDATION=1 (ctest sets it)";
  const uint32_t n = 256;
  Buffer a(ctx, n * 4, MemoryUsage::Device, "a"), b(ctx, n * 4, MemoryUsage::Device, "b"),
      c(ctx, n * 4, MemoryUsage::Device, "c");
  auto k = copyKernel();
  Sequence seq(ctx);
  seq.setAutomaticBarriers(false);
  seq.begin();
  seq.dispatch(*k, {a, b}, {k->groupsFor(n)}, n);
  seq.dispatch(*k, {b, c}, {k->groupsFor(n)}, n);
  seq.eval();
  EXPECT_GE(takeValidationMessages(), 1u) << "synchronization validation missed a read-after-write hazard";
}

TEST_F(SequenceTest, TimestampsIncreaseAndAreNonZero) {
  Context& ctx = context();
  if (ctx.device().timestamp_valid_bits == 0) GTEST_SKIP() << "queue has no timestamps";
  const uint32_t n = 1 << 20;
  Buffer a(ctx, n * 4, MemoryUsage::Device, "a"), b(ctx, n * 4, MemoryUsage::Device, "b");
  auto k = copyKernel();
  Sequence seq(ctx);
  for (int round = 0; round < 2; ++round) {  // a second round reuses (and resets) the pool
    seq.begin();
    seq.timestamp("start");
    seq.dispatch(*k, {a, b}, {k->groupsFor(n)}, n);
    seq.timestamp("copy a->b");
    seq.dispatch(*k, {b, a}, {k->groupsFor(n)}, n);
    seq.timestamp("copy b->a");
    seq.eval();
    const auto& times = seq.stageTimes();
    ASSERT_EQ(times.size(), 2u);
    EXPECT_EQ(times[0].label, "copy a->b");
    EXPECT_EQ(times[1].label, "copy b->a");
    for (const auto& t : times) EXPECT_GT(t.ms, 0.0) << t.label;
    const auto& marks = seq.markTimesNs();
    ASSERT_EQ(marks.size(), 3u);
    EXPECT_LT(marks[0], marks[1]);
    EXPECT_LT(marks[1], marks[2]);
    EXPECT_LT(marks[2], 60e9) << "a 4 MiB copy cannot take a minute: ticks misread";
  }
}

// timeEachDispatch: a time per dispatch, labelled with its kernel and constants, while the
// stage times stay those between timestamp()'s marks; 64 queries are not enough for it.
TEST_F(SequenceTest, EachDispatchTimedOnRequest) {
  Context& ctx = context();
  if (ctx.device().timestamp_valid_bits == 0) GTEST_SKIP() << "queue has no timestamps";
  const uint32_t n = 1 << 16;
  Buffer a(ctx, n * 4, MemoryUsage::Device, "a"), b(ctx, n * 4, MemoryUsage::Device, "b");
  auto k = copyKernel();
  Sequence seq(ctx, 4);
  seq.timeEachDispatch(true);
  seq.begin();
  seq.timestamp("start");
  for (int i = 0; i < 50; ++i) seq.dispatch(*k, {i % 2 ? b : a, i % 2 ? a : b}, {k->groupsFor(n)}, n);
  seq.timestamp("copies");
  seq.dispatch(*k, {a, b}, {k->groupsFor(n)}, n);
  seq.timestamp("last");
  seq.eval();
  ASSERT_EQ(seq.dispatchTimes().size(), 51u);
  const std::string label = k->name() + "()";  // no specialization constants past the workgroup size
  double sum = 0;
  for (const StageTime& t : seq.dispatchTimes()) {
    EXPECT_EQ(t.label, label);
    sum += t.ms;
  }
  ASSERT_EQ(seq.stageTimes().size(), 2u);
  EXPECT_EQ(seq.stageTimes()[0].label, "copies");
  // The stages span the dispatches and the gaps between adjacent marks.
  EXPECT_GT(sum, 0.0);
  EXPECT_LE(sum, seq.stageTimes()[0].ms + seq.stageTimes()[1].ms + 1e-9);
  EXPECT_LE(seq.dispatchTimes().back().ms, seq.stageTimes()[1].ms + 1e-9);
  seq.timeEachDispatch(false);  // marks of timestamp() only again
  seq.begin();
  seq.timestamp("start");
  seq.dispatch(*k, {a, b}, {k->groupsFor(n)}, n);
  seq.timestamp("copy");
  seq.eval();
  EXPECT_TRUE(seq.dispatchTimes().empty());
  EXPECT_EQ(seq.stageTimes().size(), 1u);
}

TEST_F(SequenceTest, CopiesAndFillsWithOffsets) {
  Context& ctx = context();
  Buffer a(ctx, 1024, MemoryUsage::Device, "a"), b(ctx, 1024, MemoryUsage::Device, "b");
  Sequence seq(ctx);
  seq.begin();
  seq.fill(a, 7);
  seq.fill(BufferRange(a, 256, 256), 9);
  seq.fill(b, 0);
  seq.copy(BufferRange(a, 128, 512), BufferRange(b, 64, 512));
  seq.eval();
  auto v = download<uint32_t>(ctx, b, 256);
  for (uint32_t i = 0; i < 256; ++i) {
    const uint64_t byte = i * 4;
    uint32_t want = 0;
    if (byte >= 64 && byte < 576) {
      const uint64_t src = byte - 64 + 128;
      want = (src >= 256 && src < 512) ? 9 : 7;
    }
    ASSERT_EQ(v[i], want) << "word " << i;
  }
}

// resubmit() runs the recorded commands again on what the buffers hold now: new input gives
// new output, timestamps included, without recording.
TEST_F(SequenceTest, ResubmitRunsTheSameCommandsOnNewContents) {
  Context& ctx = context();
  const uint32_t n = 5000;
  Buffer a(ctx, n * 4, MemoryUsage::Device, "a"), b(ctx, n * 4, MemoryUsage::Device, "b");
  auto k = copyKernel();
  Sequence seq(ctx);
  EXPECT_FALSE(seq.canResubmit());
  EXPECT_THROW(seq.resubmit(), VulkanError);  // nothing recorded yet
  seq.begin();
  EXPECT_THROW(seq.resubmit(), VulkanError);  // while recording
  seq.timestamp("start");
  seq.fill(b, test::kPoison);
  seq.dispatch(*k, {a, b}, {k->groupsFor(n)}, n);
  seq.timestamp("copy");
  const auto first = test::randomFloats(n, 1), second = test::randomFloats(n, 2);
  upload<float>(ctx, a, first);
  seq.eval();
  EXPECT_EQ(download<float>(ctx, b, n), first);
  for (const auto& data : {second, first}) {
    ASSERT_TRUE(seq.canResubmit());
    upload<float>(ctx, a, data);
    seq.resubmit();
    seq.wait();
    EXPECT_EQ(download<float>(ctx, b, n), data);
    if (ctx.device().timestamp_valid_bits) {
      ASSERT_EQ(seq.stageTimes().size(), 1u);
      EXPECT_GT(seq.stageTimes()[0].ms, 0.0);
    }
  }
  seq.resubmit();
  seq.resubmit();  // while the first is pending: waits for it, then submits
  seq.wait();
  EXPECT_EQ(seq.dispatchCount(), 1u);
  seq.begin();  // a new recording ends the old one
  EXPECT_FALSE(seq.canResubmit());
  seq.eval();
}

TEST_F(SequenceTest, MisuseIsAnErrorNotACrash) {
  Context& ctx = context();
  Sequence seq(ctx);
  Buffer a(ctx, 64, MemoryUsage::Device, "a");
  EXPECT_THROW(seq.fill(a, 0), VulkanError);  // not recording
  EXPECT_THROW(seq.wait(), VulkanError);      // nothing submitted
  seq.begin();
  EXPECT_THROW(seq.begin(), VulkanError);
  EXPECT_THROW(seq.fill(BufferRange(a, 2, 8), 0), VulkanError);  // unaligned
  seq.eval();
}

}  // namespace
}  // namespace jaguar
