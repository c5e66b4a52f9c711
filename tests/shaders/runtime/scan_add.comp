#version 450
// Exclusive prefix sum, second pass: adds the scanned total of all earlier tiles to every
// value of tile g (tiles as in scan_block.comp).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const uint ITEMS_PER_INVOCATION = 4;

layout(std430, binding = 0) buffer Data { uint data[]; };
layout(std430, binding = 1) readonly buffer Sums { uint block_offsets[]; };
layout(push_constant) uniform Params { uint n; };

void main() {
  const uint offset = block_offsets[gl_WorkGroupID.x];
  const uint base = (gl_WorkGroupID.x * gl_WorkGroupSize.x + gl_LocalInvocationID.x) * ITEMS_PER_INVOCATION;
  for (uint k = 0; k < ITEMS_PER_INVOCATION; ++k)
    if (base + k < n) data[base + k] += offset;
}
