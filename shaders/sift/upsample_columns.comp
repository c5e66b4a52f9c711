#version 450
// The second half of SIFT's doubled base image (upsample_rows.comp has the first): the rows,
// doubled and blurred along x at the source's height, doubled along y (cv::resize INTER_LINEAR:
// source row y / 2 - 0.25, clamped) and blurred along y (BORDER_REFLECT_101 on the doubled
// column): level 0 of the first octave.
//   invocation x: 8 columns (one 16-byte texel a row); y: segment of 16 output rows. Interior
//   segments read their 16 + RADIUS + 3 source rows once and interpolate by constant indices;
//   BORDER segments reflect and clamp each window row's index and read its two source rows.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 5;
layout(constant_id = 4) const bool BORDER = false;

layout(binding = 0) uniform usamplerBuffer src;  // upsample_rows' output, 8 pixels a texel (Access::Texels4)
layout(std430, binding = 1) writeonly buffer Dst { uvec4 dst[]; };  // 8 pixels each
layout(push_constant) uniform Params {
  int width;     // pixels per row (the doubled width)
  int height;    // source rows; the output has 2 height
  int segments;  // split | skip << 16 over the segments of 16 output rows
  int unused;
  float weights[28];  // the base blur's w[0 .. RADIUS]
};

#include "sift/fixed16.glsl"
#include "image/reflect.glsl"

const int OUT = 16;                   // output rows per invocation
const int WINDOW = OUT + 2 * RADIUS;  // doubled rows the outputs read
const int EMIN = -(RADIUS + 1) / 2;   // floor(-RADIUS / 2)
const int EMAX = (OUT - 1 + RADIUS) / 2;
const int ROWS = EMAX - EMIN + 3;     // source rows 8 t + EMIN - 1 .. 8 t + EMAX + 1

int pitchTexels() { return (width + 7) / 8; }

void main() {
  const int g = int(gl_GlobalInvocationID.x);
  const int gy = int(gl_GlobalInvocationID.y);
  const int t = gy + (gy >= (segments & 0xffff) ? segments >> 16 : 0);
  if (8 * g >= width || OUT * t >= 2 * height) return;
  const int P = pitchTexels();
  vec4 lo[WINDOW], hi[WINDOW];  // columns 8 g .. 8 g + 3 and 8 g + 4 .. 8 g + 7 of the doubled rows
  if (BORDER) {
    [[unroll]] for (int k = 0; k < WINDOW; ++k) {
      const int yy = reflect101(OUT * t - RADIUS + k, 2 * height);
      const float sy = float(yy) * 0.5 - 0.25;
      const int a = int(floor(sy));
      const float f = sy - float(a);
      const uvec4 r0 = texelFetch(src, clamp(a, 0, height - 1) * P + g);
      const uvec4 r1 = texelFetch(src, clamp(a + 1, 0, height - 1) * P + g);
      lo[k] = unpack4Raw(r0.xy) * (1.0 - f) + unpack4Raw(r1.xy) * f;
      hi[k] = unpack4Raw(r0.zw) * (1.0 - f) + unpack4Raw(r1.zw) * f;
    }
  } else {
    vec4 rl[ROWS], rh[ROWS];  // source row 8 t + EMIN - 1 + i
    [[unroll]] for (int i = 0; i < ROWS; ++i) {
      const uvec4 r = texelFetch(src, (8 * t + EMIN - 1 + i) * P + g);
      rl[i] = unpack4Raw(r.xy);
      rh[i] = unpack4Raw(r.zw);
    }
    // Doubled row 16 t + d sits at source row 8 t + d / 2 - 0.25 (upsample_rows.comp).
    [[unroll]] for (int k = 0; k < WINDOW; ++k) {
      const int d = k - RADIUS, e = (d >= 0 ? d : d - 1) / 2, i = e - EMIN + 1;  // rl[i] is row 8 t + e
      lo[k] = (d & 1) == 0 ? rl[i - 1] * 0.25 + rl[i] * 0.75 : rl[i] * 0.75 + rl[i + 1] * 0.25;
      hi[k] = (d & 1) == 0 ? rh[i - 1] * 0.25 + rh[i] * 0.75 : rh[i] * 0.75 + rh[i + 1] * 0.25;
    }
  }
  [[unroll]] for (int j = 0; j < OUT; ++j) {
    const int y = OUT * t + j;
    if (y >= 2 * height) break;
    vec4 a = weights[0] * lo[j + RADIUS], b = weights[0] * hi[j + RADIUS];
    [[unroll]] for (int k = 1; k <= RADIUS; ++k) {
      a += weights[k] * (lo[j + RADIUS - k] + lo[j + RADIUS + k]);
      b += weights[k] * (hi[j + RADIUS - k] + hi[j + RADIUS + k]);
    }
    dst[y * P + g] = uvec4(pack4Raw(a), pack4Raw(b));
  }
}
