#version 450
// One pass of a separable Gaussian blur of a float image (row-major, `width` floats per
// row): along x when `horizontal` != 0, else along y. Weights travel as push constants
// (centre first, radius <= 27). Borders reflect without repeating the edge pixel (OpenCV's
// BORDER_REFLECT_101), so results match cv::GaussianBlur.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(std430, binding = 0) readonly buffer Src { float src[]; };
layout(std430, binding = 1) writeonly buffer Dst { float dst[]; };
layout(push_constant) uniform Params {
  int width;
  int height;
  int radius;
  int horizontal;
  float weights[28];
};

int reflect101(int i, int n) {
  if (n == 1) return 0;
  while (i < 0 || i >= n) i = i < 0 ? -i : 2 * n - 2 - i;
  return i;
}

void main() {
  const int x = int(gl_GlobalInvocationID.x), y = int(gl_GlobalInvocationID.y);
  if (x >= width || y >= height) return;
  const int pos = horizontal != 0 ? x : y;
  const int n = horizontal != 0 ? width : height;
  const int stride = horizontal != 0 ? 1 : width;
  const int centre = y * width + x;
  float sum = weights[0] * src[centre];
  if (pos >= radius && pos + radius < n) {
    // Interior: no reflection, the common case by far.
    for (int k = 1; k <= radius; ++k) sum += weights[k] * (src[centre - k * stride] + src[centre + k * stride]);
  } else {
    const int line = centre - pos * stride;
    for (int k = 1; k <= radius; ++k)
      sum += weights[k] * (src[line + reflect101(pos - k, n) * stride] + src[line + reflect101(pos + k, n) * stride]);
  }
  dst[centre] = sum;
}
