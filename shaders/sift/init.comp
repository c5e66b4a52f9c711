#version 450
// SIFT's base image: 8-bit grey (packed four pixels per uint) to float, doubled with
// bilinear interpolation when UPSAMPLE (cv::resize INTER_LINEAR, 2x: source coordinate
// (x + 0.5) / 2 - 0.5, edges clamped), stored as 16-bit fixed point (exact: the values are
// multiples of 1/16). The blur to sigma follows as a separate pass.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const bool UPSAMPLE = true;

layout(binding = 0) uniform usamplerBuffer pixels;  // packed u8, row-major, rows src_pitch apart (Access::Texels)
layout(std430, binding = 1) writeonly buffer Dst { uvec4 dst[]; };  // 16-bit fixed point, 8 pixels each
layout(push_constant) uniform Params {
  int src_width;
  int src_height;
  int pitch;      // pixels per output row (a multiple of 8)
  int src_pitch;  // bytes from one source row to the next (a multiple of 4)
};

#include "sift/fixed16.glsl"

// Byte i & 3 of a word of packed source pixels.
float byteOf(uint word, int i) { return float((word >> ((i & 3) * 8)) & 0xffu); }

// Source pixel i (row-major, rows src_pitch apart).
float pixel(int i) { return byteOf(texelFetch(pixels, i >> 2).x, i); }

// Source columns x0 .. x0 + 5 of row y (clamped to the row): six bytes, in at most three words,
// so three fetches instead of six.
void sixColumns(int x0, int y, out float v[6]) {
  const int row = y * src_pitch;
  const int first = row + clamp(x0, 0, src_width - 1), w0 = first >> 2;
  const int last_word = (src_pitch * src_height - 1) >> 2;
  const uint word0 = texelFetch(pixels, w0).x, word1 = texelFetch(pixels, min(w0 + 1, last_word)).x,
             word2 = texelFetch(pixels, min(w0 + 2, last_word)).x;
  for (int c = 0; c < 6; ++c) {
    const int i = row + clamp(x0 + c, 0, src_width - 1) - 4 * w0;  // 0 .. 11
    v[c] = byteOf(i < 4 ? word0 : i < 8 ? word1 : word2, i);
  }
}

// Pixels 8g .. 8g+7 of row y of the doubled image. Even outputs sit 1/4 pixel left of a source
// pixel, odd ones 1/4 right, so the eight read source columns 4g-1 .. 4g+4 of two rows.
void upsampled(int g, int y, out vec4 lo, out vec4 hi) {
  const float sy = float(y) * 0.5 - 0.25;
  const int y0 = int(floor(sy));
  const float fy = sy - float(y0);
  const int ya = clamp(y0, 0, src_height - 1), yb = clamp(y0 + 1, 0, src_height - 1);
  float top[6], bottom[6];
  sixColumns(4 * g - 1, ya, top);
  sixColumns(4 * g - 1, yb, bottom);
  for (int j = 0; j < 8; ++j) {
    const int a = (j + 1) >> 1;                   // left source column: 0, 1, 1, 2, 2, 3, 3, 4
    const float fx = (j & 1) == 0 ? 0.75 : 0.25;  // sx - floor(sx)
    const float t = top[a] * (1.0 - fx) + top[a + 1] * fx;
    const float b = bottom[a] * (1.0 - fx) + bottom[a + 1] * fx;
    const float v = t * (1.0 - fy) + b * fy;
    if (j < 4)
      lo[j] = v;
    else
      hi[j - 4] = v;
  }
}

// Invocation (x, y) writes pixels 8x .. 8x+7 of row y: one uvec4 of the packed level.
void main() {
  const int w = UPSAMPLE ? src_width * 2 : src_width;
  const int h = UPSAMPLE ? src_height * 2 : src_height;
  const int x0 = int(gl_GlobalInvocationID.x) * 8, y = int(gl_GlobalInvocationID.y);
  if (x0 >= w || y >= h) return;
  vec4 lo = vec4(0.0), hi = vec4(0.0);
  if (UPSAMPLE) {
    upsampled(x0 / 8, y, lo, hi);
  } else {
    for (int c = 0; c < 4; ++c) {
      if (x0 + c < w) lo[c] = pixel(y * src_pitch + x0 + c);
      if (x0 + 4 + c < w) hi[c] = pixel(y * src_pitch + x0 + 4 + c);
    }
  }
  for (int c = 0; c < 4; ++c) {  // the row's padding
    if (x0 + c >= w) lo[c] = 0.0;
    if (x0 + 4 + c >= w) hi[c] = 0.0;
  }
  dst[(y * pitch + x0) >> 3] = uvec4(pack4(lo), pack4(hi));
}
