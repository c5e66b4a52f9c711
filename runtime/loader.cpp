// Opens libvulkan at run time. Linking it directly would make every program, the CPU
// backend included, fail to start on a machine without a Vulkan loader.
#include <dlfcn.h>

#include <cstdlib>
#include <mutex>
#include <string>
#include <vector>

#include "runtime/error.hpp"
#include "runtime/vk.hpp"

namespace jaguar::vk {

#define JAGUAR_VK_DEFINE(name) PFN_##name name = nullptr;
JAGUAR_VK_CORE_FUNCTIONS(JAGUAR_VK_DEFINE)
#undef JAGUAR_VK_DEFINE

namespace {
void* g_library = nullptr;
std::once_flag g_once;
std::string g_error;

void open() {
  // JAGUAR_VK_LOADER names another loader library (a custom build, or a missing one in tests).
  const char* custom = std::getenv("JAGUAR_VK_LOADER");
  std::vector<std::string> names = {"libvulkan.so.1", "libvulkan.so"};
  if (custom && *custom) names = {custom};
  for (const std::string& name : names) {
    g_library = dlopen(name.c_str(), RTLD_NOW | RTLD_LOCAL);
    if (g_library) break;
  }
  if (!g_library) {
    g_error = "no Vulkan loader found (" + names.front() +
              "): install libvulkan1 and mesa-vulkan-drivers (the CPU driver) or your GPU's Vulkan "
              "driver, or use the CPU backend (--backend cpu, in the programs that have it)";
    return;
  }
  std::string missing;
#define JAGUAR_VK_LOAD(name)                                    \
  name = reinterpret_cast<PFN_##name>(dlsym(g_library, #name)); \
  if (!name) missing += std::string(missing.empty() ? "" : ", ") + #name;
  JAGUAR_VK_CORE_FUNCTIONS(JAGUAR_VK_LOAD)
#undef JAGUAR_VK_LOAD
  if (!missing.empty())
    g_error =
        "the Vulkan loader is too old (Vulkan 1.1 is needed; missing " + missing + "): upgrade libvulkan1";
}
}  // namespace

void loadLoader() {
  std::call_once(g_once, open);
  if (!g_error.empty()) throw VulkanError(g_error);
}

}  // namespace jaguar::vk
