#version 450
// dst[WORDS i .. WORDS i + WORDS - 1] = src texel i: 32-bit uints read through a uniform texel
// buffer, one per texel (WORDS = 1, Access::Texels), two (WORDS = 2, Access::Texels2) or four
// (WORDS = 4, Access::Texels4).
// Texels past the bound range read as 0, which the tests use to see the range's end.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const uint WORDS = 1;

layout(binding = 0) uniform usamplerBuffer src;
layout(std430, binding = 1) writeonly buffer Dst { uint dst[]; };
layout(push_constant) uniform Params { uint n; };  // texels

void main() {
  const uint i = flatInvocationIndex();
  if (i >= n) return;
  const uvec4 t = texelFetch(src, int(i));
  for (uint w = 0; w < WORDS; ++w) dst[WORDS * i + w] = t[w];
}
