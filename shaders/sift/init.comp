#version 450
// SIFT's base image: 8-bit grey (packed four pixels per uint) to float, doubled with
// bilinear interpolation when UPSAMPLE (cv::resize INTER_LINEAR, 2x: source coordinate
// (x + 0.5) / 2 - 0.5, edges clamped), stored as 16-bit fixed point (exact: the values are
// multiples of 1/16). The blur to sigma follows as a separate pass.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const bool UPSAMPLE = true;

layout(std430, binding = 0) readonly buffer Src { uint pixels[]; };  // packed u8, row-major, tight
layout(std430, binding = 1) writeonly buffer Dst { uvec2 dst[]; };  // 16-bit fixed point, 4 pixels each
layout(push_constant) uniform Params {
  int src_width;
  int src_height;
  int pitch;  // pixels per output row (a multiple of 4)
};

#include "sift/fixed16.glsl"
float pixel(int x, int y) {
  const int i = y * src_width + x;
  return float((pixels[i >> 2] >> ((i & 3) * 8)) & 0xffu);
}

float base(int x, int y) {
  if (!UPSAMPLE) return pixel(x, y);
  // Even outputs sit 1/4 pixel left of a source pixel, odd ones 1/4 right.
  const float sx = float(x) * 0.5 - 0.25, sy = float(y) * 0.5 - 0.25;
  const int x0 = int(floor(sx)), y0 = int(floor(sy));
  const float fx = sx - float(x0), fy = sy - float(y0);
  const int xa = clamp(x0, 0, src_width - 1), xb = clamp(x0 + 1, 0, src_width - 1);
  const int ya = clamp(y0, 0, src_height - 1), yb = clamp(y0 + 1, 0, src_height - 1);
  const float top = pixel(xa, ya) * (1.0 - fx) + pixel(xb, ya) * fx;
  const float bottom = pixel(xa, yb) * (1.0 - fx) + pixel(xb, yb) * fx;
  return top * (1.0 - fy) + bottom * fy;
}

// Invocation (x, y) writes pixels 4x .. 4x+3 of row y: a whole uvec2 of the packed level.
void main() {
  const int w = UPSAMPLE ? src_width * 2 : src_width;
  const int h = UPSAMPLE ? src_height * 2 : src_height;
  const int x0 = int(gl_GlobalInvocationID.x) * 4, y = int(gl_GlobalInvocationID.y);
  if (x0 >= w || y >= h) return;
  vec4 v = vec4(0.0);
  for (int c = 0; c < 4; ++c)
    if (x0 + c < w) v[c] = base(x0 + c, y);
  dst[(y * pitch + x0) >> 2] = pack4(v);
}
