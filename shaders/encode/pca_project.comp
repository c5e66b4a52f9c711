#version 450
// PCA projection, register-tiled: invocation i projects ROWS descriptors onto 4 PCA rows
// (one vec4 of outputs). Per step of 4 input values it loads ROWS + 4 + 1 vec4s for 4 x ROWS
// dot products; on CPU drivers, where every load is a per-lane gather, the loads are the cost.
// The tile lives in registers: every loop that indexes it is unrolled.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "encode/encode_common.glsl"

layout(constant_id = 3) const uint ROWS = 8;

layout(std430, binding = 0) readonly buffer Descriptors { vec4 x[]; };  // rows x IN4
layout(std430, binding = 1) readonly buffer PcaModel { vec4 pca[]; };   // mean IN4, rows DP4*4 x IN4
layout(std430, binding = 2) buffer Projected { vec4 y[]; };             // rows x DP4
layout(push_constant) uniform Params { uint rows; };

void main() {
  const uint i = flatInvocationIndex();
  const uint d4 = i % DP4, first = (i / DP4) * ROWS;
  if (first >= rows) return;
  uint row[ROWS];
  [[unroll]] for (uint r = 0; r < ROWS; ++r) row[r] = min(first + r, rows - 1);  // repeats are not written

  vec4 acc[ROWS];
  [[unroll]] for (uint r = 0; r < ROWS; ++r) acc[r] = vec4(0);
  for (uint j = 0; j < IN4; ++j) {
    const vec4 mean = pca[j];
    vec4 w[4];
    [[unroll]] for (uint c = 0; c < 4; ++c) w[c] = pca[IN4 + (d4 * 4 + c) * IN4 + j];
    [[unroll]] for (uint r = 0; r < ROWS; ++r) {
      const vec4 xc = x[row[r] * IN4 + j] - mean;
      acc[r] += vec4(dot(xc, w[0]), dot(xc, w[1]), dot(xc, w[2]), dot(xc, w[3]));
    }
  }
  [[unroll]] for (uint r = 0; r < ROWS; ++r)
    if (first + r < rows) y[(first + r) * DP4 + d4] = acc[r];
}
