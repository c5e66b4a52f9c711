#version 450
// dst[2i], dst[2i + 1] = src texel pair i (Access::Texels2: VK_FORMAT_R32G32_UINT); pairs
// past the bound range read as 0.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(binding = 0) uniform usamplerBuffer src;
layout(std430, binding = 1) writeonly buffer Dst { uvec2 dst[]; };
layout(push_constant) uniform Params { uint n; };

void main() {
  const uint i = flatInvocationIndex();
  if (i < n) dst[i] = texelFetch(src, int(i)).xy;
}
