#include "runtime/context.hpp"

#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <thread>

#include "runtime/error.hpp"
#include "runtime/kernel.hpp"

namespace jaguar {

using namespace vk;

namespace {

std::string env(const char* name) {
  const char* v = std::getenv(name);
  return v ? std::string(v) : std::string();
}

bool envFlag(const char* name) {
  std::string v = env(name);
  return !v.empty() && v != "0" && v != "off" && v != "false" && v != "no";
}

const char* kValidationLayer = "VK_LAYER_KHRONOS_validation";

VKAPI_ATTR VkBool32 VKAPI_CALL onValidationMessage(VkDebugUtilsMessageSeverityFlagBitsEXT severity,
                                                   VkDebugUtilsMessageTypeFlagsEXT,
                                                   const VkDebugUtilsMessengerCallbackDataEXT* data,
                                                   void* user) {
  std::string text =
      std::string(severity >= VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT ? "error" : "warning") + ": " +
      (data && data->pMessage ? data->pMessage : "(no message)");
  std::fprintf(stderr, "[vulkan validation] %s\n", text.c_str());
  static_cast<ValidationLog*>(user)->add(std::move(text));
  return VK_FALSE;
}

}  // namespace

ContextOptions ContextOptions::fromEnvironment() {
  ContextOptions o;
  o.validation = envFlag("JAGUAR_VK_VALIDATION");
  o.device = env("JAGUAR_VK_DEVICE");
  std::string cache = env("JAGUAR_PIPELINE_CACHE");
  if (cache == "off") {
    o.pipeline_cache_dir.clear();
  } else if (!cache.empty()) {
    o.pipeline_cache_dir = cache;
  } else if (!env("XDG_CACHE_HOME").empty()) {
    o.pipeline_cache_dir = env("XDG_CACHE_HOME") + "/jaguar";
  } else if (!env("HOME").empty()) {
    o.pipeline_cache_dir = env("HOME") + "/.cache/jaguar";
  }
  return o;
}

void ValidationLog::add(std::string message) {
  std::lock_guard lock(mutex_);
  messages_.push_back(std::move(message));
}
size_t ValidationLog::count() const {
  std::lock_guard lock(mutex_);
  return messages_.size();
}
std::vector<std::string> ValidationLog::messages() const {
  std::lock_guard lock(mutex_);
  return messages_;
}
void ValidationLog::clear() {
  std::lock_guard lock(mutex_);
  messages_.clear();
}

Instance::Instance(bool validation) : validation_(validation), log_(std::make_unique<ValidationLog>()) {
  loadLoader();
  uint32_t loader_version = VK_API_VERSION_1_0;
  vkEnumerateInstanceVersion(&loader_version);
  if (loader_version < VK_API_VERSION_1_1)
    throw VulkanError("the Vulkan loader supports only Vulkan " + versionString(loader_version) +
                      " (1.1 is needed): upgrade libvulkan1");
  loader_version_ = loader_version;
  api_version_ = std::min<uint32_t>(loader_version, VK_API_VERSION_1_3);

  std::vector<const char*> layers, extensions;
  if (validation) {
    uint32_t n = 0;
    vkEnumerateInstanceLayerProperties(&n, nullptr);
    std::vector<VkLayerProperties> available(n);
    vkEnumerateInstanceLayerProperties(&n, available.data());
    bool found = false;
    for (const auto& l : available) found |= std::strcmp(l.layerName, kValidationLayer) == 0;
    if (!found)
      throw VulkanError(
          "validation was requested (JAGUAR_VK_VALIDATION=1) but the Khronos validation layer "
          "is not installed: apt-get install vulkan-validationlayers, or unset "
          "JAGUAR_VK_VALIDATION");
    layers.push_back(kValidationLayer);
    extensions.push_back(VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
  }

  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.pApplicationName = "jaguar";
  app.pEngineName = "jaguar";
  app.apiVersion = api_version_;

  VkDebugUtilsMessengerCreateInfoEXT messenger_info{VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
  messenger_info.messageSeverity =
      VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT | VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
  messenger_info.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
                               VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                               VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT;
  messenger_info.pfnUserCallback = onValidationMessage;
  messenger_info.pUserData = log_.get();

  VkValidationFeatureEnableEXT enables[] = {VK_VALIDATION_FEATURE_ENABLE_SYNCHRONIZATION_VALIDATION_EXT};
  VkValidationFeaturesEXT features{VK_STRUCTURE_TYPE_VALIDATION_FEATURES_EXT};
  features.enabledValidationFeatureCount = 1;
  features.pEnabledValidationFeatures = enables;
  features.pNext = &messenger_info;

  VkInstanceCreateInfo info{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  info.pApplicationInfo = &app;
  info.enabledLayerCount = static_cast<uint32_t>(layers.size());
  info.ppEnabledLayerNames = layers.data();
  info.enabledExtensionCount = static_cast<uint32_t>(extensions.size());
  info.ppEnabledExtensionNames = extensions.data();
  if (validation) info.pNext = &features;
  check(vkCreateInstance(&info, nullptr, &instance_), "creating the Vulkan instance");
  if (validation) {
    auto create = reinterpret_cast<PFN_vkCreateDebugUtilsMessengerEXT>(
        vkGetInstanceProcAddr(instance_, "vkCreateDebugUtilsMessengerEXT"));
    destroy_messenger_ = reinterpret_cast<PFN_vkDestroyDebugUtilsMessengerEXT>(
        vkGetInstanceProcAddr(instance_, "vkDestroyDebugUtilsMessengerEXT"));
    if (!create || !destroy_messenger_) {
      vkDestroyInstance(instance_, nullptr);
      throw VulkanError(
          "the validation layer does not provide VK_EXT_debug_utils; update vulkan-validationlayers");
    }
    check(create(instance_, &messenger_info, nullptr, &messenger_),
          "creating the validation message callback");
  }
}

Instance::~Instance() {
  if (messenger_) destroy_messenger_(instance_, messenger_, nullptr);
  if (instance_) vkDestroyInstance(instance_, nullptr);
}

std::vector<VkPhysicalDevice> Instance::physicalDevices() const {
  uint32_t n = 0;
  check(vkEnumeratePhysicalDevices(instance_, &n, nullptr), "listing Vulkan devices");
  std::vector<VkPhysicalDevice> out(n);
  check(vkEnumeratePhysicalDevices(instance_, &n, out.data()), "listing Vulkan devices");
  out.resize(n);
  return out;
}

std::vector<DeviceInfo> Instance::devices() const {
  std::vector<DeviceInfo> out;
  auto physical = physicalDevices();
  for (uint32_t i = 0; i < physical.size(); ++i) out.push_back(describeDevice(physical[i], i));
  return out;
}

namespace {

// Mesa's drivers (lavapipe among them) keep compiled shaders in a disk cache of their own, and
// lavapipe's pipeline cache data holds none: the driver's cache goes beside Jaguar's, so that
// one setting decides where compiled kernels persist (and "off" that they do not). Set before
// the instance, where Mesa reads it; what the environment already says wins.
void placeDriverCache(const ContextOptions& options) {
  if (std::getenv("MESA_SHADER_CACHE_DIR") || std::getenv("MESA_SHADER_CACHE_DISABLE")) return;
  const std::string dir = !options.pipeline_cache_file.empty()  ? options.pipeline_cache_file + ".mesa"
                          : !options.pipeline_cache_dir.empty() ? options.pipeline_cache_dir + "/mesa"
                                                                : std::string();
  if (dir.empty()) {
    ::setenv("MESA_SHADER_CACHE_DISABLE", "true", 0);
    return;
  }
  std::error_code ec;  // Mesa makes the cache's own folders, not the ones above them
  std::filesystem::create_directories(dir, ec);
  ::setenv("MESA_SHADER_CACHE_DIR", dir.c_str(), 0);
}

}  // namespace

void Context::warn(const std::string& message) const {
  if (warn_)
    warn_(message);
  else
    std::fprintf(stderr, "jaguar: warning: %s\n", message.c_str());
}

Context::Context(const ContextOptions& options) : warn_(options.warn) {
  placeDriverCache(options);
  instance_ = std::make_unique<Instance>(options.validation);
  auto physical = instance_->physicalDevices();
  auto infos = instance_->devices();
  const uint32_t chosen = chooseDevice(infos, options.device);
  info_ = infos[chosen];
  physical_ = physical[chosen];

  const float priority = 1.0f;
  VkDeviceQueueCreateInfo queue_info{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
  queue_info.queueFamilyIndex = queueFamily();
  queue_info.queueCount = 1;
  queue_info.pQueuePriorities = &priority;

  // Enable the optional features the device has; kernels that need one check DeviceInfo.
  VkPhysicalDevice16BitStorageFeatures storage16{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_16BIT_STORAGE_FEATURES};
  VkPhysicalDeviceShaderFloat16Int8Features f16i8{
      VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_SHADER_FLOAT16_INT8_FEATURES};
  VkPhysicalDevice8BitStorageFeatures storage8{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_8BIT_STORAGE_FEATURES};
  VkPhysicalDeviceFeatures2 features{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
  features.pNext = &storage16;
  features.features.shaderInt64 = info_.shader_int64;
  storage16.storageBuffer16BitAccess = info_.storage_buffer_16bit;
  if (info_.api_version >= VK_API_VERSION_1_2) {
    storage16.pNext = &f16i8;
    f16i8.pNext = &storage8;
    f16i8.shaderInt8 = info_.shader_int8;
    f16i8.shaderFloat16 = info_.shader_float16;
    storage8.storageBuffer8BitAccess = info_.storage_buffer_8bit;
  }

  VkDeviceCreateInfo device_info{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
  device_info.pNext = &features;
  device_info.queueCreateInfoCount = 1;
  device_info.pQueueCreateInfos = &queue_info;
  check(vkCreateDevice(physical_, &device_info, nullptr, &device_),
        "creating the Vulkan device on " + info_.name);
  vkGetDeviceQueue(device_, queueFamily(), 0, &queue_);
  memory_ =
      std::make_unique<MemoryAllocator>(device_, physical_, info_.unified_memory, options.memory_block_bytes);

  VkPhysicalDeviceProperties props{};
  vkGetPhysicalDeviceProperties(physical_, &props);
  std::memcpy(cache_uuid_, props.pipelineCacheUUID, VK_UUID_SIZE);
  if (!options.pipeline_cache_file.empty()) {
    pipeline_cache_file_ = options.pipeline_cache_file;
  } else if (!options.pipeline_cache_dir.empty()) {
    char uuid[2 * VK_UUID_SIZE + 1] = {};
    for (unsigned i = 0; i < VK_UUID_SIZE; ++i) std::snprintf(uuid + 2 * i, 3, "%02x", cache_uuid_[i]);
    pipeline_cache_file_ = options.pipeline_cache_dir + "/pipelines-" + uuid + ".bin";
  }
  loadPipelineCache();
}

Context::~Context() {
  if (device_) vkDeviceWaitIdle(device_);
  savePipelineCache();  // before the kernels go: it lists them
  kernels_.clear();
  if (pipeline_cache_) vkDestroyPipelineCache(device_, pipeline_cache_, nullptr);
  memory_.reset();
  if (device_) vkDestroyDevice(device_, nullptr);
}

std::shared_ptr<const Kernel> Context::kernel(const KernelDesc& desc) {
  const uint64_t key = desc.hash();
  std::shared_ptr<KernelSlot> slot;
  {
    std::lock_guard lock(kernels_mutex_);
    auto& s = kernels_[key];
    if (!s) s = std::make_shared<KernelSlot>();
    slot = s;
  }
  std::lock_guard lock(slot->mutex);
  if (!slot->kernel) {
    slot->kernel = std::make_shared<const Kernel>(*this, desc);
    ++pipelines_created_;
  }
  return slot->kernel;
}

void Context::submit(VkCommandBuffer commands, VkFence fence) {
  VkSubmitInfo info{VK_STRUCTURE_TYPE_SUBMIT_INFO};
  info.commandBufferCount = 1;
  info.pCommandBuffers = &commands;
  std::lock_guard lock(queue_mutex_);
  check(vkQueueSubmit(queue_, 1, &info, fence), "submitting work to " + info_.name);
}

}  // namespace jaguar
