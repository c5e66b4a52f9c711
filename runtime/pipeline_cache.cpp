// Context's pipeline cache file: its header, the driver's data, the list of kernels made, and
// the preloading of those kernels at the next start.
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <thread>

#include "runtime/context.hpp"
#include "runtime/error.hpp"
#include "runtime/kernel.hpp"

namespace jaguar {

using namespace vk;

namespace {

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

}  // namespace jaguar
