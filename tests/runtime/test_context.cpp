#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <jaguar/test_shaders.hpp>

#include "runtime/context.hpp"
#include "runtime/error.hpp"
#include "runtime/kernel.hpp"
#include "tests/support/vulkan_test.hpp"

namespace jaguar {
namespace {

class ContextTest : public test::VulkanTest {};

TEST_F(ContextTest, ChosenDeviceIsUsableAndReportsLimits) {
  const DeviceInfo& d = context().device();
  EXPECT_TRUE(d.usable()) << d.unusable_reason;
  EXPECT_FALSE(d.name.empty());
  EXPECT_GE(d.api_version, static_cast<uint32_t>(VK_API_VERSION_1_1));
  EXPECT_GE(d.max_storage_buffer_range, 1u << 27);  // the spec's minimum
  EXPECT_GT(d.subgroup_size, 0u);
  EXPECT_GT(d.max_compute_shared_memory_size, 0u);
  EXPECT_TRUE(d.compute_queue_family.has_value());
  if (d.isCpu()) {
    EXPECT_TRUE(d.unified_memory) << "lavapipe has one memory type for host and device";
  }
}

TEST_F(ContextTest, ValidationFollowsTheEnvironment) {
  const char* v = std::getenv("JAGUAR_VK_VALIDATION");
  EXPECT_EQ(context().validation(), v && std::string(v) == "1");
}

TEST_F(ContextTest, DeviceOverrideByNameAndIndex) {
  const DeviceInfo& d = context().device();
  ContextOptions by_name = ContextOptions::fromEnvironment();
  by_name.device = d.name.substr(0, 5);
  Context a(by_name);
  EXPECT_EQ(a.device().name.substr(0, 5), by_name.device);
  ContextOptions by_index = ContextOptions::fromEnvironment();
  by_index.device = std::to_string(d.index);
  Context b(by_index);
  EXPECT_EQ(b.device().index, d.index);
}

TEST_F(ContextTest, UnknownDeviceOverrideIsAClearError) {
  ContextOptions o = ContextOptions::fromEnvironment();
  o.device = "no-such-gpu-anywhere";
  try {
    Context c(o);
    FAIL() << "a context was made on a device that does not exist";
  } catch (const VulkanError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("matches no Vulkan device"), std::string::npos) << msg;
    EXPECT_NE(msg.find(context().device().name), std::string::npos) << msg;
  }
}

// A kernel for the pipeline cache tests: made through the context, it counts and is listed.
KernelDesc saxpy(uint32_t workgroup) {
  return {"saxpy", test_shaders::runtime_saxpy, {Access::Read, Access::ReadWrite}, 8, {workgroup, 1, 1}, {}};
}

class PipelineCacheFileTest : public test::VulkanTest {
 protected:
  void SetUp() override {
    VulkanTest::SetUp();
    dir = std::filesystem::temp_directory_path() /
          ("jaguar_cache_" + std::to_string(::getpid()) + "_" +
           ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir);
    file = (dir / "pipelines.bin").string();
  }
  void TearDown() override {
    std::filesystem::remove_all(dir);
    VulkanTest::TearDown();
  }
  // A context whose cache is `file`, its warnings kept in `warnings`.
  std::unique_ptr<Context> open() {
    ContextOptions o = ContextOptions::fromEnvironment();
    o.pipeline_cache_file = file;
    o.warn = [this](const std::string& w) { warnings.push_back(w); };
    return std::make_unique<Context>(o);
  }
  std::string bytes() const {
    std::ifstream in(file, std::ios::binary);
    return std::string((std::istreambuf_iterator<char>(in)), {});
  }
  void write(const std::string& b) const { std::ofstream(file, std::ios::binary) << b; }
  std::filesystem::path dir;
  std::string file;
  std::vector<std::string> warnings;
};

TEST_F(PipelineCacheFileTest, KernelsAreCountedAndTheFileListsThemForTheNextStart) {
  {
    auto c = open();
    EXPECT_EQ(c->pipelineCacheStart(), Context::CacheStart::Cold);
    EXPECT_EQ(c->pipelinesCreated(), 0u);
    c->kernel(saxpy(64));
    c->kernel(saxpy(64));  // found, not made again
    c->kernel(saxpy(32));
    EXPECT_EQ(c->pipelinesCreated(), 2u);
    EXPECT_TRUE(c->savePipelineCache());
  }
  EXPECT_TRUE(std::filesystem::exists(file));
  auto c = open();
  EXPECT_EQ(c->pipelineCacheStart(), Context::CacheStart::Loaded);
  EXPECT_EQ(c->listedKernels(), 2u);
  const size_t made = c->preloadKernels(
      [](uint64_t hash, uint32_t words) {
        return hash == spirvHash(test_shaders::runtime_saxpy) && words == test_shaders::runtime_saxpy.size()
                   ? test_shaders::runtime_saxpy
                   : std::span<const uint32_t>();
      },
      2);
  EXPECT_EQ(made, 2u);
  EXPECT_EQ(c->pipelinesCreated(), 2u);
  c->kernel(saxpy(32));  // preloaded: nothing more to make
  EXPECT_EQ(c->pipelinesCreated(), 2u);
  // A listed kernel whose shader is gone (changed since) is skipped, not an error.
  EXPECT_EQ(c->preloadKernels([](uint64_t, uint32_t) { return std::span<const uint32_t>(); }, 1), 0u);
  EXPECT_TRUE(warnings.empty()) << warnings.front();
}

TEST_F(PipelineCacheFileTest, ACorruptFileIsIgnoredWithAWarningAndRewritten) {
  {
    auto c = open();
    c->kernel(saxpy(64));
  }
  std::string b = bytes();
  ASSERT_GT(b.size(), 64u);
  b[b.size() - 3] ^= 0x5a;  // in the kernel list: the checksum no longer matches
  write(b);
  {
    auto c = open();
    EXPECT_EQ(c->pipelineCacheStart(), Context::CacheStart::Ignored);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_NE(warnings[0].find("is corrupt"), std::string::npos) << warnings[0];
    EXPECT_NE(warnings[0].find(file), std::string::npos) << warnings[0];
    EXPECT_EQ(c->listedKernels(), 0u);
    c->kernel(saxpy(64));
  }
  warnings.clear();
  auto c = open();  // rewritten whole by the context before
  EXPECT_EQ(c->pipelineCacheStart(), Context::CacheStart::Loaded);
  EXPECT_TRUE(warnings.empty());
}

TEST_F(PipelineCacheFileTest, AFileOfAnotherDeviceOrNoneOfOursIsIgnoredWithAWarning) {
  {
    auto c = open();
    c->kernel(saxpy(64));
  }
  std::string b = bytes();
  b[16] ^= 1;  // the driver version in the header
  write(b);
  {
    auto c = open();
    EXPECT_EQ(c->pipelineCacheStart(), Context::CacheStart::Ignored);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_NE(warnings[0].find("another device or driver"), std::string::npos) << warnings[0];
  }
  for (const std::string& junk : {std::string("short"), std::string(200, 'x')}) {
    warnings.clear();
    write(junk);
    auto c = open();
    EXPECT_EQ(c->pipelineCacheStart(), Context::CacheStart::Ignored);
    ASSERT_EQ(warnings.size(), 1u);
    EXPECT_NE(warnings[0].find(junk.size() < 20 ? "too short" : "not a Jaguar pipeline cache"),
              std::string::npos)
        << warnings[0];
    c->kernel(saxpy(16));  // and works regardless
    EXPECT_EQ(c->pipelinesCreated(), 1u);
  }
}

TEST(ErrorMessages, NameTheResultAndGiveAdvice) {
  try {
    check(VK_ERROR_OUT_OF_DEVICE_MEMORY, "allocating the pyramid");
    FAIL();
  } catch (const OutOfMemoryError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("allocating the pyramid failed"), std::string::npos) << msg;
    EXPECT_NE(msg.find("smaller batches"), std::string::npos) << msg;
    EXPECT_NE(msg.find("VK_ERROR_OUT_OF_DEVICE_MEMORY"), std::string::npos) << msg;
  }
  EXPECT_THROW(check(VK_ERROR_DEVICE_LOST, "x"), VulkanError);
  EXPECT_NO_THROW(check(VK_SUCCESS, "x"));
  EXPECT_NO_THROW(check(VK_INCOMPLETE, "x"));
  EXPECT_NE(describeResult(VK_ERROR_INCOMPATIBLE_DRIVER).find("mesa-vulkan-drivers"), std::string::npos);
}

}  // namespace
}  // namespace jaguar
