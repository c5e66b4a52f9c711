#version 450
// dst = src, one float per invocation (the bandwidth benchmark's slowest shape).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(std430, binding = 0) readonly buffer Src { float src[]; };
layout(std430, binding = 1) writeonly buffer Dst { float dst[]; };
layout(push_constant) uniform Params { uint n; };

void main() {
  const uint i = flatInvocationIndex();
  if (i < n) dst[i] = src[i];
}
