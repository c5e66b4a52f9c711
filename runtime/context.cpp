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

// The cache file: this header, then the driver's pipeline cache data. The driver checks its
// own header too, but a body it did not write (truncated, corrupt, another driver version's)
// is not every driver's to survive: ours is checked first.
//
// After the driver's data comes the manifest: every kernel the context made, so that the
// next start can make them all again at once, on every core (preloadKernels), before any
// work asks for them. An entry: the milliseconds it took to make, the SPIR-V's FNV-1a hash and
// word count, the kernel's name, its bindings, push-constant bytes, workgroup size and
// constants (KernelDesc).
struct CacheFileHeader {
  char magic[8];  // "JAGPIPE2"
  uint32_t vendor_id, device_id, driver_version, reserved;
  uint8_t uuid[VK_UUID_SIZE];  // VkPhysicalDeviceProperties::pipelineCacheUUID
  uint64_t data_bytes, manifest_bytes;
  uint64_t checksum;  // FNV-1a of the data and the manifest
};
constexpr char kCacheMagic[8] = {'J', 'A', 'G', 'P', 'I', 'P', 'E', '2'};

void put32(std::vector<char>& out, uint32_t v) {
  out.insert(out.end(), (const char*)&v, (const char*)&v + 4);
}
void put64(std::vector<char>& out, uint64_t v) {
  out.insert(out.end(), (const char*)&v, (const char*)&v + 8);
}

// Reads the manifest's words, failing (false) rather than reading past its end.
struct ManifestReader {
  const char* p;
  const char* end;
  bool ok = true;
  template <class T>
  T get() {
    T v{};
    if (end - p < ptrdiff_t(sizeof v)) {
      ok = false;
      return v;
    }
    std::memcpy(&v, p, sizeof v);
    p += sizeof v;
    return v;
  }
};

uint64_t fnv1a(const char* data, size_t n, uint64_t h = 1469598103934665603ull) {
  for (size_t i = 0; i < n; ++i) h = (h ^ static_cast<unsigned char>(data[i])) * 1099511628211ull;
  return h;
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

void Context::loadPipelineCache() {
  std::vector<char> data;
  if (!pipeline_cache_file_.empty()) {
    std::ifstream in(pipeline_cache_file_, std::ios::binary);
    std::vector<char> file;
    if (in) file.assign(std::istreambuf_iterator<char>(in), {});
    cache_start_ = in ? CacheStart::Loaded : CacheStart::Cold;
    CacheFileHeader h{};
    std::string problem;
    if (!in) {
      // no file yet: a cold start, nothing to say
    } else if (file.size() < sizeof h) {
      problem = "is too short to be a pipeline cache";
    } else {
      std::memcpy(&h, file.data(), sizeof h);
      if (std::memcmp(h.magic, kCacheMagic, sizeof h.magic) != 0)
        problem = "is not a Jaguar pipeline cache";
      else if (h.vendor_id != info_.vendor_id || h.device_id != info_.device_id ||
               h.driver_version != info_.driver_version ||
               std::memcmp(h.uuid, cache_uuid_, VK_UUID_SIZE) != 0)
        problem = "was written for another device or driver";
      else if (h.data_bytes + h.manifest_bytes != file.size() - sizeof h ||
               h.checksum != fnv1a(file.data() + sizeof h, file.size() - sizeof h))
        problem = "is corrupt (its checksum does not match)";
      else if (!readManifest(file.data() + sizeof h + h.data_bytes, h.manifest_bytes))
        problem = "has a malformed kernel list";
      else
        data.assign(file.begin() + sizeof h, file.begin() + ptrdiff_t(sizeof h + h.data_bytes));
    }
    if (!problem.empty()) {
      cache_start_ = CacheStart::Ignored;
      warn("pipeline cache " + pipeline_cache_file_ + " " + problem +
           "; ignoring it (kernels compile anew, and the file is rewritten)");
    }
  }
  VkPipelineCacheCreateInfo info{VK_STRUCTURE_TYPE_PIPELINE_CACHE_CREATE_INFO};
  info.initialDataSize = data.size();
  info.pInitialData = data.empty() ? nullptr : data.data();
  if (vkCreatePipelineCache(device_, &info, nullptr, &pipeline_cache_) != VK_SUCCESS) {
    if (!data.empty()) {
      cache_start_ = CacheStart::Ignored;
      warn("the driver refused the pipeline cache in " + pipeline_cache_file_ + "; ignoring it");
    }
    info.initialDataSize = 0;
    info.pInitialData = nullptr;
    check(vkCreatePipelineCache(device_, &info, nullptr, &pipeline_cache_), "creating the pipeline cache");
  }
}

bool Context::savePipelineCache() {
  if (pipeline_cache_file_.empty() || !pipeline_cache_) return false;
  std::lock_guard lock(save_mutex_);
  size_t size = 0;
  std::vector<char> data;
  if (vkGetPipelineCacheData(device_, pipeline_cache_, &size, nullptr) == VK_SUCCESS) {
    data.resize(size);
    if (vkGetPipelineCacheData(device_, pipeline_cache_, &size, data.data()) != VK_SUCCESS) size = 0;
    data.resize(size);
  }
  // The manifest: every kernel made here, and those the file listed that were not asked for
  // this time (another server's options may want them).
  std::vector<char> manifest;
  std::vector<uint64_t> listed;
  auto add = [&](const KernelDesc& d, float ms) {
    const uint64_t key = d.hash();
    if (std::find(listed.begin(), listed.end(), key) != listed.end()) return;
    listed.push_back(key);
    manifest.insert(manifest.end(), (const char*)&ms, (const char*)&ms + 4);
    put64(manifest, fnv1a(reinterpret_cast<const char*>(d.spirv.data()), d.spirv.size_bytes()));
    put32(manifest, uint32_t(d.spirv.size()));
    put32(manifest, uint32_t(d.name.size()));
    manifest.insert(manifest.end(), d.name.begin(), d.name.end());
    put32(manifest, uint32_t(d.bindings.size()));
    for (Access a : d.bindings) put32(manifest, uint32_t(a));
    put32(manifest, d.push_constant_bytes);
    for (uint32_t v : d.local_size) put32(manifest, v);
    put32(manifest, uint32_t(d.constants.size()));
    for (uint32_t v : d.constants) put32(manifest, v);
  };
  {
    std::lock_guard lock(kernels_mutex_);
    for (const auto& [key, slot] : kernels_) {
      std::lock_guard made(slot->mutex);
      if (slot->kernel) add(slot->kernel->desc(), float(slot->kernel->compileMs()));
    }
  }
  for (const ListedKernel& k : manifest_) add(k.desc, k.compile_ms);
  CacheFileHeader h{};
  std::memcpy(h.magic, kCacheMagic, sizeof h.magic);
  h.vendor_id = info_.vendor_id;
  h.device_id = info_.device_id;
  h.driver_version = info_.driver_version;
  std::memcpy(h.uuid, cache_uuid_, VK_UUID_SIZE);
  h.data_bytes = data.size();
  h.manifest_bytes = manifest.size();
  h.checksum = fnv1a(manifest.data(), manifest.size(), fnv1a(data.data(), data.size()));
  // Atomic: a reader sees the old file or the new one. A cache that cannot be written only
  // costs compile time at the next start.
  std::error_code ec;
  const std::filesystem::path parent = std::filesystem::path(pipeline_cache_file_).parent_path();
  if (!parent.empty()) std::filesystem::create_directories(parent, ec);
  const std::string tmp = pipeline_cache_file_ + ".tmp" + std::to_string(::getpid());
  bool ok = false;
  {
    std::ofstream out(tmp, std::ios::binary);
    if (out) {
      out.write(reinterpret_cast<const char*>(&h), sizeof h);
      out.write(data.data(), static_cast<std::streamsize>(data.size()));
      out.write(manifest.data(), static_cast<std::streamsize>(manifest.size()));
      out.close();
      ok = static_cast<bool>(out);
    }
  }
  if (ok) {
    std::filesystem::rename(tmp, pipeline_cache_file_, ec);
    ok = !ec;
  }
  if (!ok) {
    std::filesystem::remove(tmp, ec);
    warn("cannot write the pipeline cache " + pipeline_cache_file_ + "; the next start compiles anew");
  }
  return ok;
}

bool Context::readManifest(const char* p, uint64_t bytes) {
  ManifestReader r{p, p + bytes};
  std::vector<ListedKernel> list;
  while (r.ok && r.p < r.end) {
    ListedKernel k;
    k.compile_ms = r.get<float>();
    k.spirv_hash = r.get<uint64_t>();
    k.spirv_words = r.get<uint32_t>();
    const uint32_t name = r.get<uint32_t>();
    if (!r.ok || uint64_t(r.end - r.p) < name) return false;
    k.desc.name.assign(r.p, name);
    r.p += name;
    const uint32_t bindings = r.get<uint32_t>();
    if (bindings > 64) return false;
    for (uint32_t i = 0; i < bindings; ++i) {
      const uint32_t a = r.get<uint32_t>();
      if (a > uint32_t(Access::Texels4)) return false;
      k.desc.bindings.push_back(Access(a));
    }
    k.desc.push_constant_bytes = r.get<uint32_t>();
    for (uint32_t& v : k.desc.local_size) v = r.get<uint32_t>();
    const uint32_t constants = r.get<uint32_t>();
    if (constants > 64) return false;
    for (uint32_t i = 0; i < constants; ++i) k.desc.constants.push_back(r.get<uint32_t>());
    list.push_back(std::move(k));
  }
  if (!r.ok) return false;
  manifest_ = std::move(list);
  return true;
}

size_t Context::preloadKernels(const std::function<std::span<const uint32_t>(uint64_t, uint32_t)>& find_spirv,
                               unsigned threads) {
  std::vector<KernelDesc> descs;
  // The slowest to make first, so that no thread is left making a slow one at the end.
  std::vector<ListedKernel> listed = manifest_;
  std::stable_sort(listed.begin(), listed.end(),
                   [](const ListedKernel& a, const ListedKernel& b) { return a.compile_ms > b.compile_ms; });
  for (const ListedKernel& k : listed) {
    const std::span<const uint32_t> spirv = find_spirv(k.spirv_hash, k.spirv_words);
    if (spirv.empty()) continue;  // a shader changed since the file was written
    KernelDesc d = k.desc;
    d.spirv = spirv;
    descs.push_back(std::move(d));
  }
  std::atomic<size_t> next{0}, made{0};
  auto work = [&] {
    for (size_t i; (i = next++) < descs.size();) try {
        kernel(descs[i]);
        ++made;
      } catch (const std::exception& e) {
        // Listed by another version or device setting: made again on demand, if ever wanted.
        warn("pipeline cache " + pipeline_cache_file_ + ": cannot make the listed kernel " + descs[i].name +
             ": " + e.what());
      }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < std::max(1u, threads); ++t) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();
  return made;
}

uint64_t spirvHash(std::span<const uint32_t> spirv) {
  return fnv1a(reinterpret_cast<const char*>(spirv.data()), spirv.size_bytes());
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
