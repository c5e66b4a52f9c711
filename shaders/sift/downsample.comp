#version 450
// The next octave's first levels: every second pixel of the previous octave's levels
// (cv::resize INTER_NEAREST to half size, as OpenCV's SIFT takes the next octave's base from
// the layer blurred to twice the octave's sigma). Source level z goes to level z, z < levels:
// with VulkanSift::useDownsampledLevels three (the previous octave's last three levels hold the
// next one's first three blurs; see vulkan_sift.hpp), else one. Each invocation does them all:
// a tenth faster on lavapipe than one level per workgroup along z.
//
// The source is read as 16-byte texels (8 pixels a fetch): on CPU drivers a storage-buffer load
// runs lane by lane, component by component, where a texel fetch is one gather.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(binding = 0) uniform usamplerBuffer src;  // 16-bit fixed point, 8 pixels a texel (Access::Texels4)
layout(std430, binding = 1) writeonly buffer Dst { uvec4 dst[]; };  // 8 pixels each
layout(push_constant) uniform Params {
  int src_pitch;
  int dst_width;
  int dst_height;
  int dst_pitch;
  int src_stride;  // 8-pixel units from one source level to the next
  int dst_stride;  // the same for the destination
  int levels;
};

#include "sift/fixed16.glsl"

// Invocation (x, y) writes pixels 8x .. 8x+7 of row y, from pixels 16x, 16x+2, ... of row 2y.
// Pixels past the row's end (its padding) take whatever the source's padding holds, or 0 where
// the second texel would lie past the source row: no kernel reads a padding pixel's value.
void main() {
  const int x0 = int(gl_GlobalInvocationID.x) * 8, y = int(gl_GlobalInvocationID.y);
  if (x0 >= dst_width || y >= dst_height) return;
  for (int z = 0; z < levels; ++z) {
    const int t0 = z * src_stride + ((2 * y * src_pitch + 2 * x0) >> 3);
    const uvec4 a = texelFetch(src, t0), b = x0 + 4 < dst_width ? texelFetch(src, t0 + 1) : uvec4(0u);
    dst[z * dst_stride + ((y * dst_pitch + x0) >> 3)] =
        uvec4(everySecond(a.xy, a.zw), everySecond(b.xy, b.zw));
  }
}
