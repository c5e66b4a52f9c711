#version 450
// One pass of a separable Gaussian blur of a float image, along x (HORIZONTAL) or y, with
// OpenCV's BORDER_REFLECT_101 so results match cv::GaussianBlur. Rows are `pitch` floats
// apart, pitch a multiple of 8, so that the image is read and written as vec4s (pairs of them
// where the row pass stores 8 pixels at once).
//
// On CPU drivers (lavapipe) memory access dominates: the inputs are read as texels (one
// vector gather on lavapipe, where a storage-buffer load runs lane by lane with a branch
// each), and each invocation computes OUTPUTS (a multiple of 4) outputs from one window of
// OUTPUTS + 2 RADIUS inputs; RADIUS and OUTPUTS are specialization constants, so the loops
// unroll and the window lives in registers.
//   horizontal: invocations over (row, segment of OUTPUTS pixels along the row) pairs;
//   vertical:   over (group of 4 or 8 columns, segment of OUTPUTS rows) pairs,
// lines first, as one 1D grid (common.glsl's lineAndRow): no constant depends on the image's size.
// Every window index of a row goes through the border reflection (CPU drivers run both sides
// of a branch, so a border test would add its loads to the interior's), except in the
// INTERIOR variant: the host dispatches it over the segments whose window needs none, which
// it then reads as quads. The end-segment variant (EDGES) computes each row's first
// and last two segments from chunks too, reflected at compile-time places once the row's end
// is shifted into place (gaussian_blur.glsl); the border variant, which reflects every index,
// serves rows too short for that.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 7;
layout(constant_id = 4) const int OUTPUTS = 16;
layout(constant_id = 5) const bool HORIZONTAL = true;
layout(constant_id = 6) const bool INTERIOR = false;  // row pass over interior segments only
// The row pass over each row's two ends (gaussian_blur.glsl's rowEnds)
layout(constant_id = 7) const bool EDGES = false;
layout(constant_id = 8) const int OCTETS = 0;  // 1: read octets, where LOAD8 exists (gaussian_blur.glsl)

layout(binding = 0) uniform usamplerBuffer src;  // float bits, Access::Texels
layout(std430, binding = 1) writeonly buffer Dst { vec4 dst[]; };
layout(push_constant) uniform Params {
  int width;
  int height;
  int pitch;  // floats from one row to the next; a multiple of 8
  int segments;  // split | skip << 16: see segment()
  float weights[28];
};

vec4 LOAD4(int i) {
  return uintBitsToFloat(uvec4(texelFetch(src, 4 * i).x, texelFetch(src, 4 * i + 1).x, texelFetch(src, 4 * i + 2).x,
                               texelFetch(src, 4 * i + 3).x));
}
float LOAD1(int i) { return uintBitsToFloat(texelFetch(src, i).x); }
void STORE4(int i, vec4 v) { dst[i] = v; }
void STORE8(int i, vec4 a, vec4 b) {
  dst[2 * i] = a;
  dst[2 * i + 1] = b;
}

#include "image/gaussian_blur.glsl"
