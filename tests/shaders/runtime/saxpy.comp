#version 450
// y = a * x + y over vec4s; each invocation handles VEC4_PER_INVOCATION consecutive vec4s
// of its workgroup's tile (strided by the workgroup size, so loads stay coalesced).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const uint VEC4_PER_INVOCATION = 4;

layout(std430, binding = 0) readonly buffer X { vec4 x[]; };
layout(std430, binding = 1) buffer Y { vec4 y[]; };
layout(push_constant) uniform Params {
  uint n_vec4;
  float a;
};

void main() {
  const uint tile = flatWorkgroupIndex() * gl_WorkGroupSize.x * VEC4_PER_INVOCATION;
  for (uint k = 0; k < VEC4_PER_INVOCATION; ++k) {
    const uint i = tile + k * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
    if (i < n_vec4) y[i] = a * x[i] + y[i];
  }
}
