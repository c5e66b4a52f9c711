// Device building blocks the runtime's tests exercise it with: sums, prefix sums, compaction
// by atomic append and indirect-dispatch arguments. Each records into a Sequence; nothing
// travels to the host until the caller reads a result. No stage uses them (SIFT keeps its
// own lists and indirect arguments), so they live with the tests.
#pragma once

#include <cstdint>
#include <memory>

#include "runtime/buffer.hpp"
#include "runtime/context.hpp"
#include "runtime/kernel.hpp"
#include "runtime/sequence.hpp"

namespace jaguar {

/// Work shape of the primitives, chosen per device: CPU drivers want few, fat invocations
/// (each dispatch and barrier costs ~0.1 ms there), GPUs many thin ones.
struct PrimitiveShape {
  uint32_t workgroup = 256;
  uint32_t items_per_invocation = 4;
  static PrimitiveShape forDevice(const DeviceInfo& device);
};

class Primitives {
 public:
  explicit Primitives(Context& context, PrimitiveShape shape = {});
  /// Uses PrimitiveShape::forDevice(context.device()).
  static Primitives forDevice(Context& context);

  /// Floats of scratch that reduceSum() needs for n inputs.
  uint64_t reduceScratchFloats(uint64_t n) const;
  /// result[0] = sum of in[0..n). Passes alternate between halves of `scratch`.
  void reduceSum(Sequence& seq, BufferRange in, uint32_t n, const Buffer& scratch, BufferRange result) const;

  /// uints of scratch that exclusiveScan() needs for n values.
  uint64_t scanScratchUints(uint64_t n) const;
  /// In place: data[i] = sum of data[0..i) (uint32, wrapping). Any n; recursive over tiles.
  void exclusiveScan(Sequence& seq, BufferRange data, uint32_t n, const Buffer& scratch) const;

  /// Appends values[i] > threshold (i < n) to `selected` in no fixed order and adds their
  /// number to counter[0] (which the caller zeroes first, e.g. with Sequence::fill).
  void compactAbove(Sequence& seq, BufferRange values, uint32_t n, float threshold, BufferRange selected,
                    BufferRange counter) const;
  /// args = {ceil(count[0] / items_per_group), 1, 1}: a VkDispatchIndirectCommand.
  void indirectArgs(Sequence& seq, BufferRange count, BufferRange args, uint32_t items_per_group) const;

  const PrimitiveShape& shape() const { return shape_; }

 private:
  uint64_t tile() const { return uint64_t(shape_.workgroup) * shape_.items_per_invocation; }
  Context& context_;
  PrimitiveShape shape_;
  std::shared_ptr<const Kernel> reduce_, scan_block_, scan_add_, compact_;
};

}  // namespace jaguar
