#version 450
// GMM posteriors of ROWS projected descriptors per invocation (each GMM mean and variance
// loaded serves ROWS), by log-sum-exp as VLFeat's vl_get_gmm_data_posteriors, with an online
// maximum and sum: one pass writes the log densities, a second turns them into posteriors.
// Posteriors under kPosteriorFloor are written as 0, which is what skipping them in the Fisher
// sums amounts to. The descriptors live in registers: every loop that indexes them is unrolled.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "encode/encode_common.glsl"

layout(constant_id = 3) const uint ROWS = 1;

layout(std430, binding = 0) readonly buffer Projected { vec4 y[]; };  // rows x DP4
layout(std430, binding = 1) readonly buffer GmmModel { vec4 gmm[]; };
layout(std430, binding = 2) readonly buffer GmmScalars { float scalars[]; };
layout(std430, binding = 3) buffer Posteriors { float q[]; };  // rows x K
layout(push_constant) uniform Params { uint rows; };

void main() {
  const uint first = flatInvocationIndex() * ROWS;
  if (first >= rows) return;
  uint row[ROWS];
  [[unroll]] for (uint r = 0; r < ROWS; ++r) row[r] = min(first + r, rows - 1);  // repeats write the same
  vec4 ys[ROWS * DP4];
  [[unroll]] for (uint r = 0; r < ROWS; ++r)
    [[unroll]] for (uint d4 = 0; d4 < DP4; ++d4) ys[r * DP4 + d4] = y[row[r] * DP4 + d4];

  float top[ROWS], sum[ROWS];
  [[unroll]] for (uint r = 0; r < ROWS; ++r) {
    top[r] = -3.0e38;
    sum[r] = 0;
  }
  for (uint k = 0; k < K; ++k) {
    float dist[ROWS];
    [[unroll]] for (uint r = 0; r < ROWS; ++r) dist[r] = 0;
    [[unroll]] for (uint d4 = 0; d4 < DP4; ++d4) {
      const vec4 mu = gmm[GMM_MEAN(k, d4)], iv = gmm[GMM_INV_VAR(k, d4)];
      [[unroll]] for (uint r = 0; r < ROWS; ++r) {
        const vec4 diff = ys[r * DP4 + d4] - mu;
        dist[r] += dot(diff * diff, iv);
      }
    }
    const float c = scalars[LOG_CONST(k)];
    [[unroll]] for (uint r = 0; r < ROWS; ++r) {
      const float lp = c - 0.5 * dist[r];
      q[row[r] * K + k] = lp;
      if (lp > top[r]) {
        sum[r] = sum[r] * exp(top[r] - lp) + 1.0;
        top[r] = lp;
      } else {
        sum[r] += exp(lp - top[r]);
      }
    }
  }
  [[unroll]] for (uint r = 0; r < ROWS; ++r) {
    if (first + r >= rows) break;
    for (uint k = 0; k < K; ++k) {
      const float p = exp(q[row[r] * K + k] - top[r]) / sum[r];
      q[row[r] * K + k] = p < kPosteriorFloor ? 0.0 : p;
    }
  }
}
