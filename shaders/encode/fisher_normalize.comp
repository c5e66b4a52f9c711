#version 450
// L2 normalisation of each image's Fisher vector (workgroup b = image b), with VLFeat's
// floor of 1e-12 on the norm so an all-zero vector stays zero.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

// The workgroup size the host dispatches with (VulkanFisherEncoder): a literal, so that the
// shared array has a compile-time size.
#define WG 256u

layout(std430, binding = 0) buffer Fisher { float fv[]; };  // images x length
layout(push_constant) uniform Params { uint length; };

shared float partial[WG];

void main() {
  const uint t = gl_LocalInvocationID.x, base = gl_WorkGroupID.x * length;
  float s = 0;
  for (uint i = t; i < length; i += WG) {
    const float z = fv[base + i];
    s += z * z;
  }
  partial[t] = s;
  barrier();
  for (uint half_size = WG / 2; half_size > 0; half_size /= 2) {
    if (t < half_size) partial[t] += partial[t + half_size];
    barrier();
  }
  const float norm = max(sqrt(partial[0]), 1e-12);
  for (uint i = t; i < length; i += WG) fv[base + i] /= norm;
}
