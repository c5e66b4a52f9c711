#version 450
// dst = src through vec4 loads, VEC4_PER_INVOCATION of them per invocation
// (1 -> 4 floats, 4 -> 16 floats per invocation).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const uint VEC4_PER_INVOCATION = 1;

layout(std430, binding = 0) readonly buffer Src { vec4 src[]; };
layout(std430, binding = 1) writeonly buffer Dst { vec4 dst[]; };
layout(push_constant) uniform Params { uint n_vec4; };

void main() {
  const uint tile = flatWorkgroupIndex() * gl_WorkGroupSize.x * VEC4_PER_INVOCATION;
  for (uint k = 0; k < VEC4_PER_INVOCATION; ++k) {
    const uint i = tile + k * gl_WorkGroupSize.x + gl_LocalInvocationID.x;
    if (i < n_vec4) dst[i] = src[i];
  }
}
