#include <gtest/gtest.h>

#include <vector>

#include "runtime/buffer.hpp"
#include "runtime/error.hpp"
#include "runtime/memory.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar {
namespace {

TEST(RangeAllocator, AlignsAndFillsFirstFit) {
  RangeAllocator a(1024);
  auto x = a.allocate(100, 1);
  auto y = a.allocate(100, 256);
  ASSERT_TRUE(x && y);
  EXPECT_EQ(*x, 0u);
  EXPECT_EQ(*y, 256u);
  EXPECT_EQ(a.used(), 200u);
  auto z = a.allocate(100, 1);  // fits in the gap left by alignment
  ASSERT_TRUE(z);
  EXPECT_EQ(*z, 100u);
  EXPECT_FALSE(a.allocate(1024, 1));
}

TEST(RangeAllocator, FreeCoalescesNeighbours) {
  RangeAllocator a(300);
  auto x = a.allocate(100, 1), y = a.allocate(100, 1), z = a.allocate(100, 1);
  ASSERT_TRUE(x && y && z);
  EXPECT_FALSE(a.allocate(1, 1));
  a.free(*x, 100);
  a.free(*z, 100);
  EXPECT_FALSE(a.allocate(150, 1));  // two holes of 100, not one of 200
  a.free(*y, 100);
  EXPECT_TRUE(a.empty());
  auto all = a.allocate(300, 1);  // the three merged back into one range
  ASSERT_TRUE(all);
  EXPECT_EQ(*all, 0u);
}

class MemoryTest : public test::VulkanTest {};

TEST_F(MemoryTest, ManyBuffersShareFewAllocations) {
  Context& ctx = context();
  const size_t before = ctx.memory().deviceMemoryObjects();
  std::vector<Buffer> buffers;
  for (int i = 0; i < 100; ++i) buffers.emplace_back(ctx, 4096 + i * 16, MemoryUsage::Device, "small");
  const size_t after = ctx.memory().deviceMemoryObjects();
  EXPECT_LE(after - before, 1u) << "100 small buffers should come from one block";
  buffers.clear();
  // Freed space is reused: the same again needs no new block.
  for (int i = 0; i < 100; ++i) buffers.emplace_back(ctx, 4096 + i * 16, MemoryUsage::Device, "small");
  EXPECT_EQ(ctx.memory().deviceMemoryObjects(), after);
}

TEST_F(MemoryTest, LargeBufferGetsItsOwnAllocation) {
  Context& ctx = context();
  const size_t before = ctx.memory().deviceMemoryObjects();
  {
    Buffer big(ctx, 48ull << 20, MemoryUsage::Device, "big");
    EXPECT_EQ(ctx.memory().deviceMemoryObjects(), before + 1);
  }
  EXPECT_EQ(ctx.memory().deviceMemoryObjects(), before);
}

TEST_F(MemoryTest, UploadDownloadRoundTrip) {
  Context& ctx = context();
  for (MemoryUsage usage : {MemoryUsage::Device, MemoryUsage::Upload, MemoryUsage::Readback}) {
    auto data = test::randomUints(1000, 7 + static_cast<int>(usage), ~0u);
    Buffer b(ctx, data.size() * 4, usage, "round trip");
    upload<uint32_t>(ctx, b, data);
    EXPECT_EQ(download<uint32_t>(ctx, b, data.size()), data);
    // A part at an offset.
    std::vector<uint32_t> part = {1, 2, 3};
    upload<uint32_t>(ctx, b, part, 40);
    auto back = download<uint32_t>(ctx, b, 3, 40);
    EXPECT_EQ(back, part);
  }
}

TEST_F(MemoryTest, UploadOutsideTheBufferIsRefused) {
  Context& ctx = context();
  Buffer b(ctx, 64, MemoryUsage::Device, "tiny");
  std::vector<uint32_t> data(17);
  try {
    upload<uint32_t>(ctx, b, data);
    FAIL() << "an upload past the end was accepted";
  } catch (const DeviceLimitError& e) {
    EXPECT_NE(std::string(e.what()).find("tiny"), std::string::npos) << e.what();
  }
}

TEST_F(MemoryTest, ImpossibleBufferFailsWithTheHeapSize) {
  Context& ctx = context();
  try {
    Buffer b(ctx, 1ull << 44, MemoryUsage::Device, "16 TiB");
    FAIL() << "a 16 TiB buffer was created";
  } catch (const VulkanError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("16 TiB"), std::string::npos) << msg;
    EXPECT_NE(msg.find("MiB"), std::string::npos) << msg;
  }
}

}  // namespace
}  // namespace jaguar
