#version 450
// out[i] = in[i]^2 for the first count[0] items; launched indirectly with as many
// workgroups as the count needs.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(std430, binding = 0) readonly buffer In { float values[]; };
layout(std430, binding = 1) readonly buffer Count { uint count[]; };
layout(std430, binding = 2) writeonly buffer Out { float squares[]; };

void main() {
  const uint i = gl_GlobalInvocationID.x;
  if (i < count[0]) squares[i] = values[i] * values[i];
}
