#version 450
// dst[i] = src texel i (32-bit uints read through a uniform texel buffer, Access::Texels);
// texels past the bound range read as 0, which the test uses to see the range's end.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(binding = 0) uniform usamplerBuffer src;
layout(std430, binding = 1) writeonly buffer Dst { uint dst[]; };
layout(push_constant) uniform Params { uint n; };

void main() {
  const uint i = flatInvocationIndex();
  if (i < n) dst[i] = texelFetch(src, int(i)).x;
}
