#version 450
// SIFT's base image: 8-bit grey (packed four pixels per uint) to float, doubled with
// bilinear interpolation when UPSAMPLE (cv::resize INTER_LINEAR, 2x: source coordinate
// (x + 0.5) / 2 - 0.5, edges clamped), stored as 16-bit fixed point (exact: the values are
// multiples of 1/16). The blur to sigma follows as a separate pass.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const bool UPSAMPLE = true;

layout(binding = 0) uniform usamplerBuffer pixels;  // packed u8, row-major, tight (Access::Texels)
layout(std430, binding = 1) writeonly buffer Dst { uvec2 dst[]; };  // 16-bit fixed point, 4 pixels each
layout(push_constant) uniform Params {
  int src_width;
  int src_height;
  int pitch;  // pixels per output row (a multiple of 4)
};

#include "sift/fixed16.glsl"
float pixel(int x, int y) {
  const int i = y * src_width + x;
  return float((texelFetch(pixels, i >> 2).x >> ((i & 3) * 8)) & 0xffu);
}

// Pixels 4g .. 4g+3 of row y of the doubled image. Even outputs sit 1/4 pixel left of a source
// pixel, odd ones 1/4 right, so the four read source columns 2g-1 .. 2g+2 of two rows: eight
// reads for four outputs.
vec4 upsampled(int g, int y) {
  const float sy = float(y) * 0.5 - 0.25;
  const int y0 = int(floor(sy));
  const float fy = sy - float(y0);
  const int ya = clamp(y0, 0, src_height - 1), yb = clamp(y0 + 1, 0, src_height - 1);
  float top[4], bottom[4];
  for (int c = 0; c < 4; ++c) {
    const int xc = clamp(2 * g - 1 + c, 0, src_width - 1);
    top[c] = pixel(xc, ya);
    bottom[c] = pixel(xc, yb);
  }
  vec4 v;
  for (int j = 0; j < 4; ++j) {
    const int a = (j + 1) >> 1;                   // left source column: 0, 1, 1, 2
    const float fx = (j & 1) == 0 ? 0.75 : 0.25;  // sx - floor(sx)
    const float t = top[a] * (1.0 - fx) + top[a + 1] * fx;
    const float b = bottom[a] * (1.0 - fx) + bottom[a + 1] * fx;
    v[j] = t * (1.0 - fy) + b * fy;
  }
  return v;
}

// Invocation (x, y) writes pixels 4x .. 4x+3 of row y: a whole uvec2 of the packed level.
void main() {
  const int w = UPSAMPLE ? src_width * 2 : src_width;
  const int h = UPSAMPLE ? src_height * 2 : src_height;
  const int x0 = int(gl_GlobalInvocationID.x) * 4, y = int(gl_GlobalInvocationID.y);
  if (x0 >= w || y >= h) return;
  vec4 v = vec4(0.0);
  if (UPSAMPLE) {
    v = upsampled(x0 / 4, y);
  } else {
    for (int c = 0; c < 4; ++c)
      if (x0 + c < w) v[c] = pixel(x0 + c, y);
  }
  for (int c = 0; c < 4; ++c)
    if (x0 + c >= w) v[c] = 0.0;  // the row's padding
  dst[(y * pitch + x0) >> 2] = pack4(v);
}
