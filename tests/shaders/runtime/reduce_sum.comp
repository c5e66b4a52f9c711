#version 450
// One pass of a float sum: workgroup g writes the sum of its tile of
// gl_WorkGroupSize.x * ITEMS_PER_INVOCATION inputs to partial[g]. Repeat on the partials
// until one value is left.
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_arithmetic : require
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const uint ITEMS_PER_INVOCATION = 8;

layout(std430, binding = 0) readonly buffer In { float data[]; };
layout(std430, binding = 1) writeonly buffer Out { float partial[]; };
layout(push_constant) uniform Params { uint n; };

shared float subgroup_sums[gl_WorkGroupSize.x];

void main() {
  const uint tile = gl_WorkGroupID.x * gl_WorkGroupSize.x * ITEMS_PER_INVOCATION;
  float s = 0.0;
  for (uint k = 0; k < ITEMS_PER_INVOCATION; ++k) {
    const uint i = tile + k * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
    if (i < n) s += data[i];
  }
  s = subgroupAdd(s);
  if (subgroupElect()) subgroup_sums[gl_SubgroupID] = s;
  barrier();
  if (gl_LocalInvocationID.x == 0) {
    float total = 0.0;
    for (uint g = 0; g < gl_NumSubgroups; ++g) total += subgroup_sums[g];
    partial[gl_WorkGroupID.x] = total;
  }
}
