// jaguar-info: the Vulkan devices of this machine, their limits, and the one Jaguar picks.
#include <CLI/CLI.hpp>
#include <cstdio>

#include "pipeline/encoding.hpp"
#include "pipeline/matcher.hpp"
#include "pipeline/vulkan_sift.hpp"
#include "retrieval/vulkan_vocabulary.hpp"
#include "runtime/context.hpp"
#include "runtime/error.hpp"
#include "tools/common/tool_common.hpp"

using namespace jaguar;

namespace {

std::string mib(uint64_t bytes) { return std::to_string(bytes >> 20) + " MiB"; }

void printDevice(const DeviceInfo& d, bool chosen) {
  std::printf("[%u] %s%s\n", d.index, d.name.c_str(), chosen ? "   <- chosen" : "");
  std::printf("    type                      %s\n", deviceTypeName(d.type));
  std::printf("    Vulkan                    %s\n", versionString(d.api_version).c_str());
  std::printf("    usable                    %s\n",
              d.usable() ? "yes" : ("no: " + d.unusable_reason).c_str());
  std::printf("    device-local memory       %s%s\n", mib(d.device_local_bytes).c_str(),
              d.unified_memory ? " (unified with the host: no staging copies)" : "");
  std::printf("    maxStorageBufferRange     %s\n", mib(d.max_storage_buffer_range).c_str());
  std::printf("    maxMemoryAllocationSize   %s\n", mib(d.max_memory_allocation_size).c_str());
  std::printf("    shared memory / workgroup %u KiB\n", d.max_compute_shared_memory_size / 1024);
  std::printf("    workgroup invocations     %u (size %u x %u x %u)\n", d.max_compute_workgroup_invocations,
              d.max_compute_workgroup_size[0], d.max_compute_workgroup_size[1],
              d.max_compute_workgroup_size[2]);
  std::printf("    push constants            %u bytes\n", d.max_push_constants_size);
  std::printf("    subgroup size             %u\n", d.subgroup_size);
  std::printf("    timestamps                %s\n",
              d.timestamp_valid_bits ? (std::to_string(d.timestamp_valid_bits) + " valid bits, " +
                                        tools::fixed(d.timestamp_period_ns, 3) + " ns per tick")
                                           .c_str()
                                     : "none");
  std::printf("    int8 / fp16 / int64       %s / %s / %s\n", d.shader_int8 ? "yes" : "no",
              d.shader_float16 ? "yes" : "no", d.shader_int64 ? "yes" : "no");
  std::printf("    8-bit / 16-bit storage    %s / %s\n", d.storage_buffer_8bit ? "yes" : "no",
              d.storage_buffer_16bit ? "yes" : "no");
}

const char* yesNo(bool b) { return b ? "yes" : "no"; }

// Where each stage of a recognition runs with the Vulkan backend on this device, and the work
// shape its kernels take here (the shapes' forDevice).
void printStages(const DeviceInfo& d) {
  const SiftShape sift = SiftShape::forDevice(d, SiftOptions{});
  const MatcherShape match = MatcherShape::forDevice(d);
  const EncoderShape encode = EncoderShape::forDevice(d, 32);
  std::printf("\nrecognition stages with --backend vulkan on [%u]:\n", d.index);
  std::printf(
      "    SIFT                      device (polyphase pyramid %s, 64-bit stores %s, paired bins %s, "
      "fused small octaves %s)\n",
      yesNo(sift.polyphase_base), yesNo(sift.store64), yesNo(sift.paired_bins),
      yesNo(sift.fuse_small_octaves));
  std::printf(
      "    words (vocabulary)        device where its centres fit %llu bindings (%s here) and its "
      "branching is at most %d; else host\n",
      (unsigned long long)VulkanVocabulary::kMaxPieces,
      mib(VulkanVocabulary::kMaxPieces * d.max_storage_buffer_range).c_str(),
      VulkanVocabulary::kMaxBranching);
  std::printf(
      "    signatures                device, with the words (each feature's 64 bits in its word), where "
      "the index has them\n");
  std::printf(
      "    checked votes             device where the postings, each with its feature's signature (16 bytes "
      "a feature; indexes without: 8 and the descriptors, 128), fit half its memory (%s here), one word a "
      "feature; else host\n",
      mib(d.device_local_bytes / 2).c_str());
  std::printf("    vote geometry, ranking    host\n");
  std::printf("    spatial re-ranking        device (RANSAC hypotheses in parallel)\n");
  std::printf("    Fisher vector (paper)     device (%u descriptors x %u components per invocation)\n",
              encode.rows_per_invocation, encode.components_per_invocation);
  std::printf("    first candidate by votes  host (RANSAC of its checked votes, then the pairs near them)\n");
  std::printf(
      "    2-NN matching             device, where the votes do not accept the first candidate (%s "
      "kernel, %u queries per invocation)\n",
      match.byte_kernel ? "byte" : "float", match.queries_per_invocation);
  std::printf("    verification RANSAC       host\n");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "jaguar-info: lists the Vulkan devices of this machine with the limits Jaguar relies on, and "
      "marks the one it would use.\nEnvironment: JAGUAR_VK_DEVICE (index or name substring) overrides "
      "the choice; JAGUAR_VK_VALIDATION=1 turns on the validation layer."};
  app.set_version_flag("--version", "jaguar-info " JAGUAR_VERSION);
  bool list_only = false;
  app.add_flag("--list-devices", list_only, "one line per device, no limits");
  CLI11_PARSE(app, argc, argv);

  return tools::runMain("jaguar-info", [&] {
    ContextOptions options = ContextOptions::fromEnvironment();
    Instance instance(options.validation);
    auto devices = instance.devices();
    uint32_t chosen = ~0u;
    std::string why_none;
    try {
      chosen = chooseDevice(devices, options.device);
    } catch (const VulkanError& e) {
      why_none = e.what();
    }
    std::printf("Vulkan loader %s, %zu device(s)%s\n\n", versionString(instance.loaderVersion()).c_str(),
                devices.size(), options.validation ? ", validation on" : "");
    for (const auto& d : devices) {
      if (list_only)
        std::printf("[%u] %s (%s)%s\n", d.index, d.name.c_str(), deviceTypeName(d.type),
                    d.index == chosen ? "   <- chosen" : "");
      else
        printDevice(d, d.index == chosen);
    }
    if (!why_none.empty()) {
      std::fprintf(stderr, "\njaguar-info: no device chosen: %s\n", why_none.c_str());
      return 1;
    }
    std::printf("\nchosen: [%u] %s%s\n", chosen, devices[chosen].name.c_str(),
                options.device.empty() ? "" : (" (JAGUAR_VK_DEVICE=" + options.device + ")").c_str());
    if (!list_only) printStages(devices[chosen]);
    return 0;
  });
}
