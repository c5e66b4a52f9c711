#version 450
// The next octave's base: every second pixel of the layer blurred to twice the octave's
// sigma (cv::resize INTER_NEAREST to half size, as OpenCV's SIFT does).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(std430, binding = 0) readonly buffer Src { uvec2 src[]; };  // 16-bit fixed point, 4 pixels each
layout(std430, binding = 1) writeonly buffer Dst { uvec2 dst[]; };
layout(push_constant) uniform Params {
  int src_pitch;
  int dst_width;
  int dst_height;
  int dst_pitch;
};

#include "sift/fixed16.glsl"

// Invocation (x, y) writes pixels 4x .. 4x+3 of row y, from pixels 8x, 8x+2, ... of row 2y.
void main() {
  const int x0 = int(gl_GlobalInvocationID.x) * 4, y = int(gl_GlobalInvocationID.y);
  if (x0 >= dst_width || y >= dst_height) return;
  const int s0 = (2 * y * src_pitch + 2 * x0) >> 2;
  dst[(y * dst_pitch + x0) >> 2] = everySecond(src[s0], x0 + 2 < dst_width ? src[s0 + 1] : uvec2(0u));
}
