#version 450
// Exclusive prefix sum of uints, first pass: each workgroup scans its tile of
// gl_WorkGroupSize.x * ITEMS_PER_INVOCATION values in place and writes the tile's total to
// block_sums[workgroup]. scan_add.comp then adds the scanned block sums back.
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const uint ITEMS_PER_INVOCATION = 4;

layout(std430, binding = 0) buffer Data { uint data[]; };
layout(std430, binding = 1) writeonly buffer Sums { uint block_sums[]; };
layout(push_constant) uniform Params { uint n; };

shared uint subgroup_totals[gl_WorkGroupSize.x];

void main() {
  // Each invocation owns ITEMS_PER_INVOCATION consecutive values.
  const uint base = (gl_WorkGroupID.x * gl_WorkGroupSize.x + gl_LocalInvocationID.x) * ITEMS_PER_INVOCATION;
  uint local_total = 0;
  for (uint k = 0; k < ITEMS_PER_INVOCATION; ++k)
    if (base + k < n) local_total += data[base + k];

  const uint within_subgroup = subgroupExclusiveAdd(local_total);
  if (gl_SubgroupInvocationID == gl_SubgroupSize - 1 || gl_LocalInvocationID.x == gl_WorkGroupSize.x - 1)
    subgroup_totals[gl_SubgroupID] = within_subgroup + local_total;
  barrier();
  if (gl_LocalInvocationID.x == 0) {
    uint running = 0;
    for (uint g = 0; g < gl_NumSubgroups; ++g) {
      const uint t = subgroup_totals[g];
      subgroup_totals[g] = running;
      running += t;
    }
    block_sums[gl_WorkGroupID.x] = running;
  }
  barrier();

  uint prefix = subgroup_totals[gl_SubgroupID] + within_subgroup;
  for (uint k = 0; k < ITEMS_PER_INVOCATION; ++k) {
    if (base + k < n) {
      const uint v = data[base + k];
      data[base + k] = prefix;
      prefix += v;
    }
  }
}
