#version 450
// out[i] = i * SCALE + OFFSET, both specialization constants: the tests' probe that
// constants reach the pipeline.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const uint SCALE = 1;
layout(constant_id = 4) const uint OFFSET = 0;

layout(std430, binding = 0) writeonly buffer Out { uint values[]; };
layout(push_constant) uniform Params { uint n; };

void main() {
  const uint i = gl_GlobalInvocationID.x;
  if (i < n) values[i] = i * SCALE + OFFSET;
}
