#version 450
// The first half of SIFT's base image when the input is doubled: each source row doubled along x
// (cv::resize INTER_LINEAR, 2x: source coordinate x / 2 - 0.25, clamped to the row) and blurred
// along x (the base blur's row pass, BORDER_REFLECT_101 on the doubled row), stored as 16-bit
// fixed point at the source's height: upsample_columns.comp doubles and blurs it along y. Both
// resize and blur are linear and separable, so this is their composition without the doubled
// image: half the rows of the row pass, and no pass that writes the doubled image.
//   invocation x: source row; y: segment of 16 source pixels, 32 outputs (`segments`: split |
//   skip << 16, as gaussian_blur.glsl's). Interior segments read their window in three
//   16-byte texels and pick the pixels by constant indices; BORDER segments (the window
//   crosses a row end) reflect and clamp each index.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 5;
layout(constant_id = 4) const bool BORDER = false;

layout(binding = 0) uniform usamplerBuffer src;  // 8-bit pixels, rows padded to 16 (Access::Texels4)
layout(std430, binding = 1) writeonly buffer Dst { uvec4 dst[]; };  // 8 pixels each
layout(push_constant) uniform Params {
  int width;     // source pixels per row; the output has 2 width
  int height;    // source rows
  int segments;  // split | skip << 16
  int unused;
  float weights[28];  // the base blur's w[0 .. RADIUS]
};

#include "sift/fixed16.glsl"
#include "image/reflect.glsl"

const int OUT = 32;                // outputs per invocation
const int WINDOW = OUT + 2 * RADIUS;  // doubled pixels the outputs read

int srcPitch() { return (width + 15) & ~15; }
int dstPitch() { return (2 * width + 7) / 8 * 8; }

// Source pixel i (row-major, padded rows) of a texel t's 16.
float byteIn(uvec4 t, int i) { return float((t[(i >> 2) & 3] >> ((i & 3) * 8)) & 0xffu); }

void main() {
  const int y = int(gl_GlobalInvocationID.x);
  const int gy = int(gl_GlobalInvocationID.y);
  const int s = gy + (gy >= (segments & 0xffff) ? segments >> 16 : 0);
  if (y >= height || 16 * s >= width) return;
  const int row = y * srcPitch();
  float u[WINDOW];  // the doubled row at 32 s - RADIUS + k
  if (BORDER) {
    [[unroll]] for (int k = 0; k < WINDOW; ++k) {
      const int x = reflect101(OUT * s - RADIUS + k, 2 * width);
      const float sx = float(x) * 0.5 - 0.25;
      const int a = int(floor(sx));
      const float f = sx - float(a);
      const int i0 = row + clamp(a, 0, width - 1), i1 = row + clamp(a + 1, 0, width - 1);
      u[k] = byteIn(texelFetch(src, i0 >> 4), i0) * (1.0 - f) + byteIn(texelFetch(src, i1 >> 4), i1) * f;
    }
  } else {
    // Source pixels 16 s - 16 .. 16 s + 31: the window's, the host dispatching only segments
    // whose window needs neither reflection nor clamping.
    const int t = (row >> 4) + s;
    const uvec4 t0 = texelFetch(src, t - 1), t1 = texelFetch(src, t), t2 = texelFetch(src, t + 1);
    float p[48];
    [[unroll]] for (int i = 0; i < 16; ++i) {
      p[i] = byteIn(t0, i);
      p[16 + i] = byteIn(t1, i);
      p[32 + i] = byteIn(t2, i);
    }
    // Doubled pixel 32 s + d sits at source 16 s + d / 2 - 0.25: for d = 2e, 0.25 of pixel
    // e - 1 and 0.75 of e; for d = 2e + 1, 0.75 of e and 0.25 of e + 1 (p[16 + e] is 16 s + e).
    [[unroll]] for (int k = 0; k < WINDOW; ++k) {
      const int d = k - RADIUS, e = (d >= 0 ? d : d - 1) / 2;  // floor(d / 2)
      u[k] = (d & 1) == 0 ? p[15 + e] * 0.25 + p[16 + e] * 0.75 : p[16 + e] * 0.75 + p[17 + e] * 0.25;
    }
  }
  const int out_row = y * dstPitch(), first = OUT * s;
  [[unroll]] for (int j = 0; j < OUT; j += 8) {
    vec4 o[2];
    [[unroll]] for (int c = 0; c < 8; ++c) {
      float sum = weights[0] * u[j + c + RADIUS];
      [[unroll]] for (int k = 1; k <= RADIUS; ++k) sum += weights[k] * (u[j + c + RADIUS - k] + u[j + c + RADIUS + k]);
      o[c >> 2][c & 3] = sum;
    }
    if (first + j < dstPitch()) dst[(out_row + first + j) >> 3] = uvec4(pack4(o[0]), pack4(o[1]));
  }
}
