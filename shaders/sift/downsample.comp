#version 450
// The next octave's base: every second pixel of the layer blurred to twice the octave's
// sigma (cv::resize INTER_NEAREST to half size, as OpenCV's SIFT does).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(std430, binding = 0) readonly buffer Src { float src[]; };
layout(std430, binding = 1) writeonly buffer Dst { float dst[]; };
layout(push_constant) uniform Params {
  int src_pitch;
  int dst_width;
  int dst_height;
  int dst_pitch;
};

void main() {
  const int x = int(gl_GlobalInvocationID.x), y = int(gl_GlobalInvocationID.y);
  if (x >= dst_width || y >= dst_height) return;
  dst[y * dst_pitch + x] = src[(2 * y) * src_pitch + 2 * x];
}
