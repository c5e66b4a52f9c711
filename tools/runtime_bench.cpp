// jaguar-runtime-bench: what the runtime costs on the chosen device: dispatch and submit
// overhead, and copy bandwidth by floats per invocation (STYLE.md: measure, do not guess).
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <jaguar/tool_shaders.hpp>

#include "runtime/buffer.hpp"
#include "runtime/context.hpp"
#include "runtime/sequence.hpp"
#include "tools/common/tool_common.hpp"

using namespace jaguar;
using Clock = std::chrono::steady_clock;

namespace {

double sinceUs(Clock::time_point t0) {
  return std::chrono::duration<double, std::micro>(Clock::now() - t0).count();
}

struct Row {
  std::string what;
  double value;
  std::string unit;
  std::string note;
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "jaguar-runtime-bench: measures dispatch + submit overhead and copy bandwidth (1, 4 and 16 floats per "
      "invocation) on the chosen Vulkan device and prints a table.\nDevice: JAGUAR_VK_DEVICE (index or "
      "name)."};
  app.set_version_flag("--version", "jaguar-runtime-bench " JAGUAR_VERSION);
  uint32_t size_mib = 64, repeats = 20, batch = 100;
  std::vector<uint32_t> workgroups = {64, 256};
  std::string csv;
  app.add_option("--size-mib", size_mib,
                 "bytes copied per run, in MiB (at most the device's maxStorageBufferRange)")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app.add_option("--repeats", repeats, "runs per measurement; the median is reported")
      ->capture_default_str()
      ->check(CLI::Range(3, 10000));
  app.add_option("--workgroups", workgroups, "invocations per workgroup for the copy kernels (one row each)")
      ->capture_default_str()
      ->delimiter(',')
      ->check(CLI::Range(1, 1024));
  app.add_option("--batch", batch, "dispatches per submission for the per-dispatch cost")
      ->capture_default_str()
      ->check(CLI::Range(2, 10000));
  app.add_option("--csv", csv, "also write the table as CSV to this file");
  CLI11_PARSE(app, argc, argv);

  return tools::runMain("jaguar-runtime-bench", [&] {
    Context ctx;
    const DeviceInfo& dev = ctx.device();
    std::printf("device: %s\n", tools::describe(dev).c_str());
    std::fflush(stdout);
    if (dev.timestamp_valid_bits == 0)
      throw std::runtime_error("the device's compute queue has no timestamps");
    std::vector<Row> rows;

    // --- overhead -------------------------------------------------------------------------
    Buffer word(ctx, 16, MemoryUsage::Device, "counter");
    auto touch = ctx.kernel({"touch", tool_shaders::runtime_touch, {Access::ReadWrite}, 0, {64, 1, 1}, {}});
    Sequence seq(ctx);
    auto warm = [&] {
      seq.begin();
      seq.dispatch(*touch, {word}, {1});
      seq.eval();
    };
    warm();
    std::vector<double> empty_us, one_us, per_dispatch_us, per_dispatch_dev_us;
    for (uint32_t r = 0; r < repeats; ++r) {
      auto t0 = Clock::now();
      seq.begin();
      seq.eval();
      empty_us.push_back(sinceUs(t0));
      t0 = Clock::now();
      seq.begin();
      seq.dispatch(*touch, {word}, {1});
      seq.eval();
      one_us.push_back(sinceUs(t0));
      t0 = Clock::now();
      seq.begin();
      seq.timestamp("start");
      for (uint32_t i = 0; i < batch; ++i) seq.dispatch(*touch, {word}, {1});  // dependent: a barrier each
      seq.timestamp("batch");
      seq.eval();
      per_dispatch_us.push_back(sinceUs(t0) / batch);
      per_dispatch_dev_us.push_back(seq.stageTimes()[0].ms * 1000 / batch);
    }
    rows.push_back({"empty submit + wait", tools::median(empty_us), "us", "host clock"});
    rows.push_back({"1 dispatch: record + submit + wait", tools::median(one_us), "us", "host clock"});
    rows.push_back({"dispatch + barrier in a batch of " + std::to_string(batch),
                    tools::median(per_dispatch_us), "us", "host clock, per dispatch"});
    rows.push_back({"dispatch + barrier in a batch of " + std::to_string(batch),
                    tools::median(per_dispatch_dev_us), "us", "device timestamps, per dispatch"});

    // --- copy bandwidth ---------------------------------------------------------------------
    const uint64_t bytes = std::min<uint64_t>(uint64_t(size_mib) << 20, dev.max_storage_buffer_range);
    const uint32_t n = static_cast<uint32_t>(bytes / 4);
    Buffer src(ctx, bytes, MemoryUsage::Device, "src"), dst(ctx, bytes, MemoryUsage::Device, "dst");
    {
      Sequence init(ctx);
      init.begin();
      init.fill(src, 0x3f800000u);
      init.eval();
    }
    auto bandwidth = [&](const std::string& label, const std::function<void(Sequence&)>& record) {
      std::vector<double> ms;
      for (uint32_t r = 0; r <= repeats; ++r) {
        seq.begin();
        seq.timestamp("start");
        record(seq);
        seq.timestamp(label);
        seq.eval();
        if (r > 0) ms.push_back(seq.stageTimes()[0].ms);  // the first run warms caches and pages
      }
      const double gbs = 2.0 * bytes / (tools::median(ms) * 1e-3) / 1e9;
      rows.push_back({label, gbs, "GB/s", "read + write, " + std::to_string(bytes >> 20) + " MiB"});
    };
    for (uint32_t wg : workgroups) {
      const std::string shape = " / invocation, workgroup " + std::to_string(wg);
      auto copy1 = ctx.kernel(
          {"copy_float", tool_shaders::runtime_copy_float, {Access::Read, Access::Write}, 4, {wg, 1, 1}, {}});
      bandwidth("copy kernel, 1 float" + shape, [&](Sequence& s) {
        s.dispatch(*copy1, {src, dst}, copy1->gridFor(n), n);
      });
      for (uint32_t vec4s : {1u, 4u}) {
        auto k = ctx.kernel({"copy_vec4",
                             tool_shaders::runtime_copy_vec4,
                             {Access::Read, Access::Write},
                             4,
                             {wg, 1, 1},
                             {vec4s}});
        const uint32_t n4 = n / 4;
        bandwidth("copy kernel, " + std::to_string(4 * vec4s) + " floats (vec4)" + shape,
                  [&, k](Sequence& s) {
                    s.dispatch(*k, {src, dst}, k->gridFor(n4, vec4s), n4);
                  });
      }
    }
    bandwidth("vkCmdCopyBuffer", [&](Sequence& s) { s.copy(src, dst); });

    tools::requireCleanValidation(ctx);
    std::vector<std::vector<std::string>> table = {{"measurement", "value", "unit", "how"}};
    for (const auto& r : rows)
      table.push_back({r.what, tools::fixed(r.value, r.unit == "us" ? 1 : 2), r.unit, r.note});
    std::printf("\n");
    tools::printTable(table);
    if (!csv.empty()) {
      std::ofstream out(csv);
      if (!out) throw std::runtime_error("cannot write " + csv);
      out << "device,measurement,value,unit,how\n";
      for (const auto& r : rows)
        out << tools::csvField(dev.name) << ',' << tools::csvField(r.what) << ',' << r.value << ','
            << tools::csvField(r.unit) << ',' << tools::csvField(r.note) << '\n';
    }
    return 0;
  });
}
