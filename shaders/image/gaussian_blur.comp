#version 450
// One pass of a separable Gaussian blur of a float image, along x (HORIZONTAL) or y, with
// OpenCV's BORDER_REFLECT_101 so results match cv::GaussianBlur. Rows are `pitch` floats
// apart, pitch a multiple of 4, so that the image is read and written as vec4s.
//
// CPU drivers (lavapipe) turn every buffer access into a per-lane gather and dominate on
// loads, so each invocation computes OUTPUTS (a multiple of 4) outputs from one window of
// OUTPUTS + 2 RADIUS inputs loaded as vec4s; RADIUS and OUTPUTS are specialization
// constants, so the loops unroll and the window lives in registers.
//   horizontal: invocation x = row, y = segment of OUTPUTS pixels along the row;
//   vertical:   invocation x = group of 4 columns, y = segment of OUTPUTS rows.
// Neighbouring invocations share the segment, so the border test is the same for all of
// them and costs no divergence. With WRITE_DOG the vertical pass also writes
// dog = dst - prev (SIFT's difference of Gaussians), saving a pass over the image.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 7;
layout(constant_id = 4) const int OUTPUTS = 16;
layout(constant_id = 5) const bool HORIZONTAL = true;
layout(constant_id = 6) const bool WRITE_DOG = false;

layout(std430, binding = 0) readonly buffer Src { vec4 src[]; };
layout(std430, binding = 1) writeonly buffer Dst { vec4 dst[]; };
layout(std430, binding = 2) readonly buffer Prev { vec4 prev_level[]; };  // WRITE_DOG only
layout(std430, binding = 3) writeonly buffer Dog { vec4 dog[]; };          // WRITE_DOG only
layout(push_constant) uniform Params {
  int width;
  int height;
  int pitch;  // floats from one row to the next; a multiple of 4
  int unused;
  float weights[28];
};

// BORDER_REFLECT_101 for any line length (periodic with period 2 (n - 1)).
int reflect101(int i, int n) {
  if (n == 1) return 0;
  const int period = 2 * (n - 1);
  const int m = ((i % period) + period) % period;
  return m < n ? m : period - m;
}

float at(int i) { return src[i >> 2][i & 3]; }

const int WINDOW = OUTPUTS + 2 * RADIUS;

void horizontalPass() {
  const int y = int(gl_GlobalInvocationID.x);
  const int first = int(gl_GlobalInvocationID.y) * OUTPUTS;
  if (y >= height || first >= width) return;
  const int row = y * pitch;
  float window[WINDOW];
  // Interior segments load aligned vec4s: first is a multiple of 4, so the window starts
  // SKEW floats into its first vec4.
  const int SKEW = (4 - RADIUS % 4) % 4;
  const int VECS = (SKEW + WINDOW + 3) / 4;
  if (first - RADIUS - SKEW >= 0 && first - RADIUS - SKEW + 4 * VECS <= width) {
    const int v0 = (row + first - RADIUS - SKEW) >> 2;
    vec4 v[VECS];
    for (int k = 0; k < VECS; ++k) v[k] = src[v0 + k];
    for (int k = 0; k < WINDOW; ++k) window[k] = v[(k + SKEW) >> 2][(k + SKEW) & 3];
  } else {
    for (int k = 0; k < WINDOW; ++k) window[k] = at(row + reflect101(first - RADIUS + k, width));
  }
  for (int j = 0; j < OUTPUTS; j += 4) {
    vec4 out4;
    for (int c = 0; c < 4; ++c) {
      float sum = weights[0] * window[j + c + RADIUS];
      for (int k = 1; k <= RADIUS; ++k) sum += weights[k] * (window[j + c + RADIUS - k] + window[j + c + RADIUS + k]);
      out4[c] = sum;
    }
    if (first + j < pitch) dst[(row + first + j) >> 2] = out4;  // the row's padding absorbs the overhang
  }
}

void verticalPass() {
  const int group = int(gl_GlobalInvocationID.x);  // columns 4 group .. 4 group + 3
  const int first = int(gl_GlobalInvocationID.y) * OUTPUTS;
  if (group * 4 >= width || first >= height) return;
  const int vpitch = pitch >> 2;
  vec4 window[WINDOW];
  if (first - RADIUS >= 0 && first + OUTPUTS + RADIUS <= height) {
    for (int k = 0; k < WINDOW; ++k) window[k] = src[(first - RADIUS + k) * vpitch + group];
  } else {
    for (int k = 0; k < WINDOW; ++k) window[k] = src[reflect101(first - RADIUS + k, height) * vpitch + group];
  }
  for (int j = 0; j < OUTPUTS; ++j) {
    if (first + j >= height) break;
    vec4 sum = weights[0] * window[j + RADIUS];
    for (int k = 1; k <= RADIUS; ++k) sum += weights[k] * (window[j + RADIUS - k] + window[j + RADIUS + k]);
    const int p = (first + j) * vpitch + group;
    dst[p] = sum;
    if (WRITE_DOG) dog[p] = sum - prev_level[p];
  }
}

void main() {
  if (HORIZONTAL)
    horizontalPass();
  else
    verticalPass();
}
