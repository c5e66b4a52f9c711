#version 450
// The second half of a first-octave level when the input is doubled (upsample_rows.comp has the
// first): the rows, doubled and blurred along x at the source's height, doubled along y
// (cv::resize INTER_LINEAR: source row y / 2 - 0.25, clamped) and blurred along y
// (BORDER_REFLECT_101 on the doubled column).
//   invocation x: 8 columns (one 16-byte texel a row); y: segment of 16 output rows. Interior
//   segments read their 8 + 2 K source rows once and filter them polyphase, as
//   upsample_rows.comp does (`weights`: h_0); BORDER segments reflect and clamp each window
//   row's index, read its two source rows, interpolate and blur (`weights`: w[0 .. RADIUS]).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_ARB_gpu_shader_int64 : require  // 8 pixels a store in two components
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 5;
layout(constant_id = 4) const bool BORDER = false;

layout(binding = 0) uniform usamplerBuffer src;  // upsample_rows' output, 8 pixels a texel (Access::Texels4)
// 8 pixels each, as two 64-bit words: CPU drivers store lane by lane and component by component.
layout(std430, binding = 1) writeonly buffer Dst { u64vec2 dst[]; };
layout(push_constant) uniform Params {
  int width;     // pixels per row (the doubled width)
  int height;    // source rows; the output has 2 height
  int segments;  // split | skip << 16 over the segments of 16 output rows
  int unused;
  float weights[28];  // interior: h_0[j + K], j = -K .. RADIUS + 1 - K; BORDER: w[0 .. RADIUS]
};

#include "sift/fixed16.glsl"
#include "image/reflect.glsl"

const int OUT = 16;                   // output rows per invocation
const int WINDOW = OUT + 2 * RADIUS;  // doubled rows the outputs read
const int K = RADIUS / 2 + 1;         // phase 0 reads source rows e - K .. e + RADIUS + 1 - K
const int TAPS = RADIUS + 2;
const int ROWS = 8 + 2 * K;           // source rows 8 t - K .. 8 t + 7 + K

int pitchTexels() { return (width + 7) / 8; }

// Eight raw 16-bit pixels as the two 64-bit words of a store.
u64vec2 packed8(vec4 a, vec4 b) { return u64vec2(packUint2x32(pack4Raw(a)), packUint2x32(pack4Raw(b))); }

void main() {
  const int g = int(gl_GlobalInvocationID.x);
  const int gy = int(gl_GlobalInvocationID.y);
  const int t = gy + (gy >= (segments & 0xffff) ? segments >> 16 : 0);
  if (8 * g >= width || OUT * t >= 2 * height) return;
  const int P = pitchTexels();
  if (BORDER) {
    vec4 lo[WINDOW], hi[WINDOW];  // columns 8 g .. 8 g + 3 and 8 g + 4 .. 8 g + 7 of the doubled rows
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
    [[unroll]] for (int j = 0; j < OUT; ++j) {
      const int y = OUT * t + j;
      if (y >= 2 * height) break;
      vec4 a = weights[0] * lo[j + RADIUS], b = weights[0] * hi[j + RADIUS];
      [[unroll]] for (int k = 1; k <= RADIUS; ++k) {
        a += weights[k] * (lo[j + RADIUS - k] + lo[j + RADIUS + k]);
        b += weights[k] * (hi[j + RADIUS - k] + hi[j + RADIUS + k]);
      }
      dst[y * P + g] = packed8(a, b);
    }
  } else {
    vec4 rl[ROWS], rh[ROWS];  // source row 8 t - K + i
    [[unroll]] for (int i = 0; i < ROWS; ++i) {
      const uvec4 r = texelFetch(src, (8 * t - K + i) * P + g);
      rl[i] = unpack4Raw(r.xy);
      rh[i] = unpack4Raw(r.zw);
    }
    // Output row 16 t + 2 e + q: phase q's taps over source rows 8 t + e + j (rl[e + K + j]).
    [[unroll]] for (int j = 0; j < OUT; ++j) {
      const int y = OUT * t + j, e = j >> 1;
      if (y >= 2 * height) break;
      vec4 a = vec4(0.0), b = vec4(0.0);
      [[unroll]] for (int i = 0; i < TAPS; ++i) {
        const int r = e + K + ((j & 1) == 0 ? i - K : K - i);
        a += weights[i] * rl[r];
        b += weights[i] * rh[r];
      }
      dst[y * P + g] = packed8(a, b);
    }
  }
}
