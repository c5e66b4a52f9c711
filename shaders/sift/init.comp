#version 450
// SIFT's base image: 8-bit grey (packed four pixels per uint) to float, doubled with
// bilinear interpolation when UPSAMPLE (cv::resize INTER_LINEAR, 2x: source coordinate
// (x + 0.5) / 2 - 0.5, edges clamped). The blur to sigma follows as a separate pass.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const bool UPSAMPLE = true;

layout(std430, binding = 0) readonly buffer Src { uint pixels[]; };  // packed u8, row-major, tight
layout(std430, binding = 1) writeonly buffer Dst { float dst[]; };
layout(push_constant) uniform Params {
  int src_width;
  int src_height;
  int pitch;  // floats per output row (a multiple of 4)
};

float pixel(int x, int y) {
  const int i = y * src_width + x;
  return float((pixels[i >> 2] >> ((i & 3) * 8)) & 0xffu);
}

void main() {
  const int w = UPSAMPLE ? src_width * 2 : src_width;
  const int h = UPSAMPLE ? src_height * 2 : src_height;
  const int x = int(gl_GlobalInvocationID.x), y = int(gl_GlobalInvocationID.y);
  if (x >= w || y >= h) return;
  if (!UPSAMPLE) {
    dst[y * pitch + x] = pixel(x, y);
    return;
  }
  // Even outputs sit 1/4 pixel left of a source pixel, odd ones 1/4 right.
  const float sx = float(x) * 0.5 - 0.25, sy = float(y) * 0.5 - 0.25;
  const int x0 = int(floor(sx)), y0 = int(floor(sy));
  const float fx = sx - float(x0), fy = sy - float(y0);
  const int xa = clamp(x0, 0, src_width - 1), xb = clamp(x0 + 1, 0, src_width - 1);
  const int ya = clamp(y0, 0, src_height - 1), yb = clamp(y0 + 1, 0, src_height - 1);
  const float top = pixel(xa, ya) * (1.0 - fx) + pixel(xb, ya) * fx;
  const float bottom = pixel(xa, yb) * (1.0 - fx) + pixel(xb, yb) * fx;
  dst[y * pitch + x] = top * (1.0 - fy) + bottom * fy;
}
