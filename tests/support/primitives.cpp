#include "tests/support/primitives.hpp"

#include <jaguar/test_shaders.hpp>

#include "runtime/error.hpp"

namespace jaguar {

PrimitiveShape PrimitiveShape::forDevice(const DeviceInfo& device) {
  if (device.isCpu()) return {256, 16};  // fastest copy shape on lavapipe (jaguar-runtime-bench)
  return {256, 4};
}

Primitives::Primitives(Context& context, PrimitiveShape shape) : context_(context), shape_(shape) {
  const std::array<uint32_t, 3> wg{shape.workgroup, 1, 1};
  reduce_ = context.kernel({"reduce_sum",
                            test_shaders::runtime_reduce_sum,
                            {Access::Read, Access::Write},
                            4,
                            wg,
                            {shape.items_per_invocation}});
  scan_block_ = context.kernel({"scan_block",
                                test_shaders::runtime_scan_block,
                                {Access::ReadWrite, Access::Write},
                                4,
                                wg,
                                {shape.items_per_invocation}});
  scan_add_ = context.kernel({"scan_add",
                              test_shaders::runtime_scan_add,
                              {Access::ReadWrite, Access::Read},
                              4,
                              wg,
                              {shape.items_per_invocation}});
  compact_ = context.kernel({"compact_append",
                             test_shaders::runtime_compact_append,
                             {Access::Read, Access::Write, Access::ReadWrite},
                             8,
                             wg,
                             {}});
}

Primitives Primitives::forDevice(Context& context) {
  return Primitives(context, PrimitiveShape::forDevice(context.device()));
}

namespace {
// Sub-ranges bound as storage buffers start at multiples of 256 bytes, the largest
// minStorageBufferOffsetAlignment the spec allows.
constexpr uint64_t kAlignWords = 64;
uint64_t alignWords(uint64_t words) { return (words + kAlignWords - 1) / kAlignWords * kAlignWords; }
}  // namespace

uint64_t Primitives::reduceScratchFloats(uint64_t n) const {
  return 2 * alignWords(std::max<uint64_t>(1, (n + tile() - 1) / tile()));
}

void Primitives::reduceSum(Sequence& seq, BufferRange in, uint32_t n, const Buffer& scratch,
                           BufferRange result) const {
  if (scratch.size() < reduceScratchFloats(n) * sizeof(float))
    throw VulkanError("reduceSum: scratch buffer too small");
  const uint64_t half = reduceScratchFloats(n) / 2 * sizeof(float);
  BufferRange src = in;
  uint32_t count = n;
  int pass = 0;
  for (;;) {
    const uint32_t groups = std::max<uint32_t>(1, reduce_->groupsFor(count, shape_.items_per_invocation));
    BufferRange dst = groups == 1 ? result : BufferRange(scratch, (pass % 2) * half, half);
    seq.dispatch(*reduce_, {src, dst}, {groups}, count);
    if (groups == 1) return;
    src = dst;
    count = groups;
    ++pass;
  }
}

uint64_t Primitives::scanScratchUints(uint64_t n) const {
  uint64_t total = 0, level = n;
  do {
    level = std::max<uint64_t>(1, (level + tile() - 1) / tile());
    total += alignWords(level);
  } while (level > 1);
  return total;
}

void Primitives::exclusiveScan(Sequence& seq, BufferRange data, uint32_t n, const Buffer& scratch) const {
  if (scratch.size() < scanScratchUints(n) * sizeof(uint32_t))
    throw VulkanError("exclusiveScan: scratch buffer too small");
  // Down: scan each tile, collect the tile totals one level up. Up: add them back.
  struct Level {
    BufferRange values;
    uint32_t n;
    BufferRange sums;
    uint32_t groups;
  };
  std::vector<Level> levels;
  uint64_t offset = 0;
  BufferRange values = data;
  uint32_t count = n;
  for (;;) {
    const uint32_t groups = std::max<uint32_t>(1, scan_block_->groupsFor(count, shape_.items_per_invocation));
    BufferRange sums(scratch, offset * sizeof(uint32_t), uint64_t(groups) * sizeof(uint32_t));
    offset += alignWords(groups);
    seq.dispatch(*scan_block_, {values, sums}, {groups}, count);
    levels.push_back({values, count, sums, groups});
    if (groups == 1) break;
    values = sums;
    count = groups;
  }
  for (size_t i = levels.size() - 1; i-- > 0;)
    seq.dispatch(*scan_add_, {levels[i].values, levels[i].sums}, {levels[i].groups}, levels[i].n);
}

void Primitives::compactAbove(Sequence& seq, BufferRange values, uint32_t n, float threshold,
                              BufferRange selected, BufferRange counter) const {
  struct {
    uint32_t n;
    float threshold;
  } push{n, threshold};
  seq.dispatch(*compact_, {values, selected, counter}, {std::max<uint32_t>(1, compact_->groupsFor(n))}, push);
}

void Primitives::indirectArgs(Sequence& seq, BufferRange count, BufferRange args,
                              uint32_t items_per_group) const {
  auto kernel = context_.kernel({"indirect_args",
                                 test_shaders::runtime_indirect_args,
                                 {Access::Read, Access::Write},
                                 0,
                                 {1, 1, 1},
                                 {items_per_group}});
  seq.dispatch(*kernel, {count, args}, {1});
}

}  // namespace jaguar
