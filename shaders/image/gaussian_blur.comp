#version 450
// One pass of a separable Gaussian blur of a float image (row-major, tight rows), along x
// (HORIZONTAL) or y, with OpenCV's BORDER_REFLECT_101 so results match cv::GaussianBlur.
//
// Each invocation computes OUTPUTS consecutive pixels of one line from a sliding window of
// OUTPUTS + 2 RADIUS inputs, so every input is loaded once per invocation instead of
// 2 RADIUS + 1 times: on CPU drivers (lavapipe) loads are per-lane gathers and dominate.
// RADIUS and OUTPUTS are specialization constants, so the loops unroll and the window lives
// in registers. Invocation x is the line (row or column), y the segment along it; in the
// vertical pass neighbouring invocations read neighbouring columns.
//
// With WRITE_DOG, the pass also writes dog = dst - previous level (the difference of
// Gaussians SIFT needs), saving a pass over the image.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 7;
layout(constant_id = 4) const int OUTPUTS = 16;
layout(constant_id = 5) const bool HORIZONTAL = true;
layout(constant_id = 6) const bool WRITE_DOG = false;
// Lines shorter than RADIUS + 1 reflect more than once: the general (slower) formula.
layout(constant_id = 7) const bool SHORT_LINES = false;

layout(std430, binding = 0) readonly buffer Src { float src[]; };
layout(std430, binding = 1) writeonly buffer Dst { float dst[]; };
layout(std430, binding = 2) readonly buffer Prev { float prev_level[]; };  // WRITE_DOG only
layout(std430, binding = 3) writeonly buffer Dog { float dog[]; };          // WRITE_DOG only
layout(push_constant) uniform Params {
  int width;
  int height;
  int radius_unused;  // layout shared with the host's push block; RADIUS is the constant
  int horizontal_unused;
  float weights[28];
};

// BORDER_REFLECT_101 without branches: CPU drivers execute both sides of a branch for every
// lane, so one arithmetic path for all pixels beats an interior fast path plus a border path.
int reflect101(int i, int n) {
  if (SHORT_LINES) {  // periodic with period 2 (n - 1)
    if (n == 1) return 0;
    const int period = 2 * (n - 1);
    const int m = ((i % period) + period) % period;
    return m < n ? m : period - m;
  }
  return (n - 1) - abs((n - 1) - abs(i));  // one reflection at each end: RADIUS < n
}

void main() {
  const int line = int(gl_GlobalInvocationID.x);
  const int lines = HORIZONTAL ? height : width;
  const int n = HORIZONTAL ? width : height;
  const int first = int(gl_GlobalInvocationID.y) * OUTPUTS;
  if (line >= lines || first >= n) return;
  const int stride = HORIZONTAL ? 1 : width;
  const int base = HORIZONTAL ? line * width : line;

  float window[OUTPUTS + 2 * RADIUS];
  for (int k = 0; k < OUTPUTS + 2 * RADIUS; ++k) window[k] = src[base + reflect101(first - RADIUS + k, n) * stride];
  for (int j = 0; j < OUTPUTS; ++j) {
    if (first + j >= n) break;
    float sum = weights[0] * window[j + RADIUS];
    for (int k = 1; k <= RADIUS; ++k) sum += weights[k] * (window[j + RADIUS - k] + window[j + RADIUS + k]);
    const int p = base + (first + j) * stride;
    dst[p] = sum;
    if (WRITE_DOG) dog[p] = sum - prev_level[p];
  }
}
