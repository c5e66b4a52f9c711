// gaussian_blur.comp over 16-bit fixed-point images: each pixel is round(value * 256) in a
// uint16, two to a uint, four to a uvec2 (values 0 .. 255.996 in steps of 1/256, enough for a
// SIFT pyramid of 8-bit input). Arithmetic stays float, on the stored integers (the scale
// cancels in a linear filter); only storage is narrow, which halves the memory accesses.
//
// The body of gaussian_blur16.comp and gaussian_blur16_store64.comp. With STORE64 (64-bit
// integers needed) four pixels are stored as one uint64_t, eight as a u64vec2: CPU drivers
// store lane by lane and component by component, so half the components are half the store
// loop (the row pass -16%, the column pass -12% on lavapipe).
#ifndef JAGUAR_GAUSSIAN_BLUR16_GLSL
#define JAGUAR_GAUSSIAN_BLUR16_GLSL
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 7;
layout(constant_id = 4) const int OUTPUTS = 16;
layout(constant_id = 5) const bool HORIZONTAL = true;
layout(constant_id = 6) const bool INTERIOR = false;  // row pass over interior segments only
// The row pass over each row's two ends (gaussian_blur.glsl's rowEnds)
layout(constant_id = 7) const bool EDGES = false;
layout(constant_id = 8) const int OCTETS = 0;  // 1: read octets, where LOAD8 exists (gaussian_blur.glsl)

// LOAD1 (the row pass's border segments) reads Access::Texels, two pixels each; LOAD4 (the
// other variants where OUTPUTS is not a multiple of 8: GPUs) Access::Texels2, four pixels
// each; LOAD8 (the others) Access::Texels4, eight pixels each.
layout(binding = 0) uniform usamplerBuffer src;
#ifdef STORE64
layout(std430, binding = 1) writeonly buffer Dst { uint64_t dst[]; };
layout(std430, binding = 1) writeonly buffer Dst8 { u64vec2 dst8[]; };
#else
layout(std430, binding = 1) writeonly buffer Dst { uvec2 dst[]; };
layout(std430, binding = 1) writeonly buffer Dst8 { uvec4 dst8[]; };
#endif
layout(push_constant) uniform Params {
  int width;
  int height;
  int pitch;  // pixels from one row to the next; a multiple of 8
  int segments;  // split | skip << 16: see segment()
  float weights[28];
};

#include "sift/fixed16.glsl"

// The blur is linear: it runs on the stored integers, unscaled (one multiply fewer per tap).
vec4 LOAD4(int i) { return unpack4Raw(texelFetch(src, i).xy); }
float LOAD1(int i) { return pixel16Raw(texelFetch(src, i >> 1).x, i); }
#define HAS_LOAD8
void LOAD8(int i, out vec4 a, out vec4 b) {
  const uvec4 u = texelFetch(src, i);
  a = unpack4Raw(u.xy);
  b = unpack4Raw(u.zw);
}
#ifdef STORE64
void STORE4(int i, vec4 v) { dst[i] = packUint2x32(pack4Raw(v)); }
void STORE8(int i, vec4 a, vec4 b) { dst8[i] = u64vec2(packUint2x32(pack4Raw(a)), packUint2x32(pack4Raw(b))); }
#else
void STORE4(int i, vec4 v) { dst[i] = pack4Raw(v); }
void STORE8(int i, vec4 a, vec4 b) { dst8[i] = uvec4(pack4Raw(a), pack4Raw(b)); }
#endif

#include "image/gaussian_blur.glsl"

#endif
