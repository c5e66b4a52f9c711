#version 450
// Writes one word: the smallest useful dispatch, for measuring dispatch overhead.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(std430, binding = 0) buffer Out { uint value[]; };

void main() {
  if (gl_GlobalInvocationID.x == 0) value[0] += 1;
}
