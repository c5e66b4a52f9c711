#version 450
// First- and second-order Fisher statistics with VLFeat's prefixes and the signed square
// root: invocation x of workgroup row b covers COMPS components x 4 dims of image b, so that
// each projected descriptor loaded serves COMPS components.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "encode/encode_common.glsl"

layout(constant_id = 3) const uint COMPS = 1;  // divides K
layout(constant_id = 6) const uint D = 82;     // unpadded PCA output dims

layout(std430, binding = 0) readonly buffer Projected { vec4 y[]; };     // rows x DP4
layout(std430, binding = 1) readonly buffer Posteriors { float q[]; };  // rows x K
layout(std430, binding = 2) readonly buffer GmmModel { vec4 gmm[]; };
layout(std430, binding = 3) readonly buffer GmmScalars { float scalars[]; };
layout(std430, binding = 4) readonly buffer Segments { uint segment[]; };  // image b: rows [segment[b], segment[b+1])
layout(std430, binding = 5) buffer Fisher { float fv[]; };                 // images x 2 K D

float signedSqrt(float z) { return z >= 0 ? sqrt(z) : -sqrt(-z); }

void main() {
  const uint i = gl_GlobalInvocationID.x;
  if (i >= (K / COMPS) * DP4) return;
  const uint k0 = (i / DP4) * COMPS, d4 = i % DP4, b = gl_WorkGroupID.y;
  const uint begin = segment[b], end = segment[b + 1];

  vec4 mu[COMPS], is[COMPS], u[COMPS], v[COMPS];
  [[unroll]] for (uint c = 0; c < COMPS; ++c) {
    mu[c] = gmm[GMM_MEAN(k0 + c, d4)];
    is[c] = gmm[GMM_INV_SIGMA(k0 + c, d4)];
    u[c] = vec4(0);
    v[c] = vec4(0);
  }
  for (uint n = begin; n < end; ++n) {
    const vec4 yn = y[n * DP4 + d4];
    [[unroll]] for (uint c = 0; c < COMPS; ++c) {
      const float p = q[n * K + k0 + c];
      const vec4 diff = (yn - mu[c]) * is[c];
      u[c] += p * diff;
      v[c] += p * (diff * diff - 1.0);
    }
  }

  const uint count = end - begin;
  const uint base = b * 2u * K * D;
  [[unroll]] for (uint c = 0; c < COMPS; ++c) {
    const uint k = k0 + c;
    // No descriptors: all zero, as VLFeat (which then skips the prefixes).
    const float pu = count > 0 ? scalars[PREFIX_U(k)] / float(count) : 0.0;
    const float pv = count > 0 ? scalars[PREFIX_V(k)] / float(count) : 0.0;
    [[unroll]] for (uint e = 0; e < 4; ++e) {
      const uint d = d4 * 4 + e;
      if (d < D) {
        fv[base + k * D + d] = signedSqrt(u[c][e] * pu);
        fv[base + K * D + k * D + d] = signedSqrt(v[c][e] * pv);
      }
    }
  }
}
