#version 450
// The second half of a first-octave level when the input is doubled (upsample_rows.comp has the
// first): the rows, doubled and blurred along x at the source's height, doubled along y
// (cv::resize INTER_LINEAR: source row y / 2 - 0.25, clamped) and blurred along y
// (BORDER_REFLECT_101 on the doubled column).
//   invocations over (8 columns: one 16-byte texel a row, segment of 16 output rows) pairs,
//   columns first (common.glsl's lineAndRow). Interior
//   segments read their 8 + 2 K source rows once and filter them polyphase, as
//   upsample_rows.comp does (`weights`: the phases' sum and difference taps); BORDER segments
//   reflect and clamp each window row's index, read its two source rows, interpolate and blur
//   (`weights`: w[0 .. RADIUS]).
//   EDGES (VARIANT 2; segment 0 the top, 1 the bottom) does what BORDER does for all the rows before
//   the interior segments (TOP of them) or after them (from `segments` on), bit for bit, where
//   the interior segments leave the column's ends apart: each source row read once, the
//   interpolation and the reflection at compile-time places (the bottom mirrored: a column read
//   upwards from its end is interpolated and reflected as the top is), where BORDER reads two
//   source rows per window row and reflects and interpolates each.
//   HALF (levels L .. L + 2 of the first octave, VulkanSift::useDownsampledLevels): every
//   second pixel of every second row also goes to `half_level`, the next octave's level (its
//   width the source's, its pitch that rounded up to 8), as sift/downsample.comp would copy it.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_ARB_gpu_shader_int64 : require  // 8 pixels a store in two components
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 5;
layout(constant_id = 4) const int VARIANT = 0;  // 0 interior, 1 BORDER, 2 EDGES
layout(constant_id = 5) const bool HALF = false;
const bool BORDER = VARIANT == 1;

layout(binding = 0) uniform usamplerBuffer src;  // upsample_rows' output, 8 pixels a texel (Access::Texels4)
// 8 pixels each, as two 64-bit words: CPU drivers store lane by lane and component by component.
layout(std430, binding = 1) writeonly buffer Dst { u64vec2 dst[]; };
layout(std430, binding = 2) writeonly buffer Half { uint64_t half_level[]; };  // HALF: 4 pixels each
layout(push_constant) uniform Params {
  int width;     // pixels per row (the doubled width)
  int height;    // source rows; the output has 2 height
  int segments;  // split | skip << 16 over the segments of 16 output rows; EDGES: the bottom's first row
  // Interior: g[0 .. K], then d[1 .. K] (VulkanSift's polyphaseSumDifferenceTaps: phase sum and
  // difference); BORDER and EDGES: the blur's w[0 .. RADIUS].
  float weights[29];
};

#include "sift/fixed16.glsl"
#include "image/reflect.glsl"

const int OUT = 16;                   // output rows per invocation
const int WINDOW = OUT + 2 * RADIUS;  // doubled rows the outputs read
const int K = RADIUS / 2 + 1;         // phase 0 reads source rows e - K .. e + RADIUS + 1 - K
const int ROWS = 8 + 2 * K;           // source rows 8 t - K .. 8 t + 7 + K
// EDGES: the rows before the first interior segment (VulkanSift's split of the segments), and
// at most as many after the last one; their window (output rows 0 .. EDGE + RADIUS - 1 from
// the end) and its source rows.
const int TOP = 16 * (1 + ((RADIUS + 1) / 2) / 8);
const int BOTTOM = 2 * ((15 + RADIUS) / 2) + 2;  // at most, for any height
const int EDGE = TOP > BOTTOM ? TOP : BOTTOM;
const int EDGE_WINDOW = EDGE + RADIUS;
const int EDGE_ROWS = (EDGE_WINDOW - 1) / 2 + 2;

int pitchTexels() { return (width + 7) / 8; }

// Eight raw 16-bit pixels as the two 64-bit words of a store.
u64vec2 packed8(vec4 a, vec4 b) { return u64vec2(packUint2x32(pack4Raw(a)), packUint2x32(pack4Raw(b))); }

// Output row y of columns 8 g .. 8 g + 7 (a, b): stored, and with HALF its even pixels of an
// even row into the next octave's level (pixels 4 g .. 4 g + 3 of row y / 2).
void store(int y, int g, int P, vec4 a, vec4 b) {
  dst[y * P + g] = packed8(a, b);
  if (HALF && (y & 1) == 0) {
    const int half_pitch = (width / 2 + 7) / 8 * 8;
    half_level[((y >> 1) * half_pitch >> 2) + g] = packUint2x32(pack4Raw(vec4(a.x, a.z, b.x, b.z)));
  }
}

void edges(int g, int P, bool bottom) {
  vec4 sl[EDGE_ROWS], sh[EDGE_ROWS];  // source rows from the end: s[i] is row i or height - 1 - i
  [[unroll]] for (int i = 0; i < EDGE_ROWS; ++i) {
    const int row = clamp(bottom ? height - 1 - i : i, 0, height - 1);
    const uvec4 r = texelFetch(src, row * P + g);
    sl[i] = unpack4Raw(r.xy);
    sh[i] = unpack4Raw(r.zw);
  }
  // Doubled row d from the end (d = 0: the first or last row), as BORDER interpolates it:
  // d / 2 - 0.25 clamped, so row 0 is s[0] and rows 2 e + 1, 2 e + 2 weigh s[e] and s[e + 1] by
  // 0.75, 0.25 and 0.25, 0.75.
  vec4 lo[EDGE_WINDOW], hi[EDGE_WINDOW];
  lo[0] = sl[0] * 0.25 + sl[0] * 0.75;
  hi[0] = sh[0] * 0.25 + sh[0] * 0.75;
  [[unroll]] for (int d = 1; d < EDGE_WINDOW; ++d) {
    const int e = (d - 1) >> 1;
    const float f = (d & 1) == 1 ? 0.25 : 0.75;
    lo[d] = sl[e] * (1.0 - f) + sl[e + 1] * f;
    hi[d] = sh[e] * (1.0 - f) + sh[e + 1] * f;
  }
  // Output row m from the end: the window's rows m - k reflect (BORDER_REFLECT_101) to k - m.
  // BORDER sums the row above (m - k at the top, m + k at the bottom) first.
  const int rows = bottom ? 2 * height - segments : TOP;
  [[unroll]] for (int m = 0; m < EDGE; ++m) {
    if (m >= rows) break;
    vec4 a = weights[0] * lo[m], b = weights[0] * hi[m];
    [[unroll]] for (int k = 1; k <= RADIUS; ++k) {
      const int near = abs(m - k), far = m + k;
      a += weights[k] * (bottom ? lo[far] + lo[near] : lo[near] + lo[far]);
      b += weights[k] * (bottom ? hi[far] + hi[near] : hi[near] + hi[far]);
    }
    store(bottom ? 2 * height - 1 - m : m, g, P, a, b);
  }
}

// The interior segments t end where the window's last source row, 8 t + EMAX + 1, leaves one
// before the column's end (VulkanSift's splitSegments).
const int EMAX = (OUT - 1 + RADIUS) / 2;

void main() {
  // Invocations over (8 columns, segment of 16 output rows) pairs, columns first; EDGES:
  // segment 0 the top, 1 the bottom.
  const ivec2 item = lineAndRow(pitchTexels());
  const int g = item.x;
  const int gy = item.y;
  if (VARIANT == 2) {
    if (gy < 2) edges(g, pitchTexels(), gy == 1);
    return;
  }
  const int t = gy + (gy >= (segments & 0xffff) ? segments >> 16 : 0);
  if (8 * g >= width || OUT * t >= 2 * height || (VARIANT == 0 && 8 * t + EMAX + 2 > height)) return;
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
      store(y, g, P, a, b);
    }
  } else {
    vec4 rl[ROWS], rh[ROWS];  // source row 8 t - K + i
    [[unroll]] for (int i = 0; i < ROWS; ++i) {
      const uvec4 r = texelFetch(src, (8 * t - K + i) * P + g);
      rl[i] = unpack4Raw(r.xy);
      rh[i] = unpack4Raw(r.zw);
    }
    // Output rows 16 t + 2 e and 2 e + 1: the phases' sum and difference, as upsample_rows.comp
    // (source row 8 t + e + j is rl[e + K + j]).
    [[unroll]] for (int e = 0; e < OUT / 2; ++e) {
      const int c = e + K;
      vec4 sl = weights[0] * rl[c], dl = vec4(0.0);
      [[unroll]] for (int j = 1; j <= K; ++j) {
        sl += weights[j] * (rl[c + j] + rl[c - j]);
        dl += weights[K + j] * (rl[c + j] - rl[c - j]);
      }
      vec4 sh = weights[0] * rh[c], dh = vec4(0.0);
      [[unroll]] for (int j = 1; j <= K; ++j) {
        sh += weights[j] * (rh[c + j] + rh[c - j]);
        dh += weights[K + j] * (rh[c + j] - rh[c - j]);
      }
      const int y = OUT * t + 2 * e;
      if (y < 2 * height) store(y, g, P, sl + dl, sh + dh);
      if (y + 1 < 2 * height) store(y + 1, g, P, sl - dl, sh - dh);
    }
  }
}
