#version 450
// gaussian_blur.comp over 16-bit fixed-point images: each pixel is round(value * 256) in a
// uint16, two to a uint, four to a uvec2 (values 0 .. 255.996 in steps of 1/256, enough for a
// SIFT pyramid of 8-bit input). Arithmetic stays float; only storage is narrow, which halves
// the memory accesses, the cost that dominates on CPU drivers. The DoG output stays float:
// dst - prev as stored.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 7;
layout(constant_id = 4) const int OUTPUTS = 16;
layout(constant_id = 5) const bool HORIZONTAL = true;
layout(constant_id = 6) const bool WRITE_DOG = false;

layout(binding = 0) uniform usamplerBuffer src;  // two pixels per texel, Access::Texels
layout(std430, binding = 1) writeonly buffer Dst { uvec2 dst[]; };
layout(binding = 2) uniform usamplerBuffer prev_level;  // WRITE_DOG only
layout(std430, binding = 3) writeonly buffer Dog { vec4 dog[]; };           // WRITE_DOG only
layout(push_constant) uniform Params {
  int width;
  int height;
  int pitch;  // pixels from one row to the next; a multiple of 4
  int unused;
  float weights[28];
};

#include "sift/fixed16.glsl"

vec4 fetch4(usamplerBuffer t, int i) { return unpack4(uvec2(texelFetch(t, 2 * i).x, texelFetch(t, 2 * i + 1).x)); }
vec4 LOAD4(int i) { return fetch4(src, i); }
float LOAD1(int i) { return pixel16(texelFetch(src, i >> 1).x, i); }
vec4 STORE4(int i, vec4 v) {
  const uvec2 q = pack4(v);
  dst[i] = q;
  return unpack4(q);
}
vec4 LOAD_PREV4(int i) { return fetch4(prev_level, i); }

#include "image/gaussian_blur.glsl"
