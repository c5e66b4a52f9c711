#version 450
// The first half of a first-octave level when the input is doubled: each source row doubled
// along x (cv::resize INTER_LINEAR, 2x: source coordinate x / 2 - 0.25, clamped to the row) and
// blurred along x (BORDER_REFLECT_101 on the doubled row; the base blur's sigma for level 0,
// each later level's total sigma for the others), stored as 16-bit fixed point at the source's
// height: upsample_columns.comp doubles and blurs it along y. Both resize and blur are linear
// and separable, so this is their composition without the doubled image: half the rows of the
// row pass, and no pass that writes the doubled image.
//   invocations over (source row, segment of 16 source pixels, 32 outputs) pairs, rows first
//   (common.glsl's lineAndRow; `segments`: split | skip << 16, as gaussian_blur.glsl's). Interior segments read their window in three
//   16-byte texels and filter it polyphase: doubled pixel 2 e + q is sum_j h_q[j] src[e + j],
//   the interpolation folded into the blur's taps (RADIUS + 2 a phase, where interpolating
//   and then blurring took 2 RADIUS + 1 and the interpolation); h_1 is h_0's mirror image, so
//   the two phases are a symmetric filter's output plus and minus an antisymmetric one's
//   (level_weights), three multiply-adds a tap and pair of outputs where the phases took four.
//   BORDER segments (the window crosses a row end) reflect and clamp each index, interpolate
//   and blur, two texel fetches per window pixel; `weights` holds the blur's w[0 .. RADIUS].
//   EDGES (VARIANT 2, one invocation a row) does what BORDER does for the outputs
//   before the interior segments and for those from `segments` on, bit for bit: four texel
//   fetches a row end, the interpolation and the reflection at compile-time places. The end is
//   read backwards from the row's last pixel, so it is interpolated and reflected as the start
//   is; its pixels sit at a byte offset of the texels that only the width gives, undone by a
//   shift in four selects per pixel, and its 8-pixel stores end at the pitch, two to six
//   pixels past the row (the mirror images of the last ones, as BORDER computes them).
//   Interior and EDGES make LEVELS levels at once (radii RADIUS, R1 .. R5, their weights in
//   level_weights), each into its own image of `dst` (rowsImage() apart): the levels share the
//   texel fetches, the unpacking and (EDGES) the shift and the interpolation, and take one
//   dispatch where they took one each. The segments split by the largest radius (SPLIT).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_ARB_gpu_shader_int64 : require  // 8 pixels a store in two components
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 5;   // level 0's (BORDER: the only level)
layout(constant_id = 4) const int VARIANT = 0;  // 0 interior, 1 BORDER, 2 EDGES
layout(constant_id = 5) const int LEVELS = 1;   // interior and EDGES: 1 .. 6
layout(constant_id = 6) const int R1 = 0;
layout(constant_id = 7) const int R2 = 0;
layout(constant_id = 8) const int R3 = 0;
layout(constant_id = 9) const int R4 = 0;
layout(constant_id = 10) const int R5 = 0;
layout(constant_id = 11) const int SPLIT = 5;  // the radius VulkanSift splits the segments by
const bool BORDER = VARIANT == 1;

layout(binding = 0) uniform usamplerBuffer src;  // 8-bit pixels, rows padded to 16 (Access::Texels4)
// 8 pixels each, as two 64-bit words: CPU drivers store lane by lane and component by component.
layout(std430, binding = 1) writeonly buffer Dst { u64vec2 dst[]; };
// Interior and EDGES: 64 a level, its interior taps (as `weights` below) from 0, its blur
// weights from 32 (BORDER takes its level's from the push constants instead).
layout(std430, binding = 2) readonly buffer LevelWeights { float level_weights[]; };
layout(push_constant) uniform Params {
  int width;     // source pixels per row; the output has 2 width
  int height;    // source rows
  int segments;  // split | skip << 16; EDGES: the first output after the interior segments
  // BORDER: the blur's w[0 .. RADIUS]. (The interior taps, in level_weights: g[0 .. K], then
  // d[1 .. K], VulkanSift's polyphaseSumDifferenceTaps: phase sum and difference.)
  float weights[29];
};

#include "sift/fixed16.glsl"
#include "image/reflect.glsl"

const int OUT = 32;                // outputs per invocation
const int WINDOW = OUT + 2 * RADIUS;  // BORDER: doubled pixels the outputs read

int srcPitch() { return (width + 15) & ~15; }
int dstPitch() { return (2 * width + 7) / 8 * 8; }
// Words (8 pixels) from one level's image to the next: each starts on 256 bytes.
int rowsImage() { return (dstPitch() * height * 2 + 255) / 256 * 16; }

// Outputs o stored 8 at a time from pixel `first` of the row that starts at pixel `row`.
void store32(int row, int first, float o[OUT]) {
  [[unroll]] for (int j = 0; j < OUT; j += 8)
    if (first + j < dstPitch())
      dst[(row + first + j) >> 3] =
          u64vec2(packUint2x32(pack4(vec4(o[j], o[j + 1], o[j + 2], o[j + 3]))),
                  packUint2x32(pack4(vec4(o[j + 4], o[j + 5], o[j + 6], o[j + 7]))));
}

int radiusOf(int l) { return l == 0 ? RADIUS : l == 1 ? R1 : l == 2 ? R2 : l == 3 ? R3 : l == 4 ? R4 : R5; }

// The levels' weights, read before any invocation returns (a storage-buffer load at a constant
// index is one load for all lanes only while every invocation runs, on llvmpipe).
float taps[6 * 29];
float blur_weights[6 * 27];
void loadWeights() {
  [[unroll]] for (int l = 0; l < LEVELS; ++l) {
    [[unroll]] for (int j = 0; j < 29; ++j) taps[29 * l + j] = level_weights[64 * l + j];
    [[unroll]] for (int j = 0; j < 27; ++j) blur_weights[27 * l + j] = level_weights[64 * l + 32 + j];
  }
}

// Source pixel i (row-major, padded rows) of a texel t's 16.
float byteIn(uvec4 t, int i) { return float((t[(i >> 2) & 3] >> ((i & 3) * 8)) & 0xffu); }

// EDGES: the outputs before the first interior segment (VulkanSift's split), and at most as many
// 8-pixel stores as follow the last one (the pitch's padding included), computed from the
// row's start or end.
const int LEFT = OUT * ((1 + (SPLIT + 1) / 2 + 15) / 16);
const int END_STORES = (2 * ((OUT - 1 + SPLIT) / 2) + 8) / 8;
const int END_OUT = 8 * END_STORES;
const int EDGE_OUT = END_OUT > LEFT ? END_OUT : LEFT;
// The outputs' windows' doubled pixels and source pixels (at most 48 for radius 26: the end's
// shift keeps 49); SPLIT is the largest radius.
const int EDGE_DOUBLED = EDGE_OUT + SPLIT;
const int EDGE_SOURCE = (EDGE_DOUBLED - 2) / 2 + 2;

// Level l's outputs at row y's start or end from the doubled pixels u (as BORDER's).
void endLevel(int l, int y, bool end, float u[EDGE_DOUBLED]) {
  const int n = end ? END_OUT : LEFT, R = radiusOf(l);
  // Output m from the start or end: the window's doubled pixels m - k reflect to k - m
  // (BORDER_REFLECT_101). Sums in BORDER's order; a pair's two terms commute exactly.
  float o[EDGE_OUT];
  [[unroll]] for (int m = 0; m < n; ++m) {
    float sum = blur_weights[27 * l] * u[m];
    [[unroll]] for (int k = 1; k <= R; ++k) sum += blur_weights[27 * l + k] * (u[abs(m - k)] + u[m + k]);
    o[m] = sum;
  }
  const int P = dstPitch(), out_row = y * P + 8 * l * rowsImage();
  if (!end) {
    [[unroll]] for (int j = 0; j < LEFT; j += 8)
      dst[(out_row + j) >> 3] = u64vec2(packUint2x32(pack4(vec4(o[j], o[j + 1], o[j + 2], o[j + 3]))),
                                        packUint2x32(pack4(vec4(o[j + 4], o[j + 5], o[j + 6], o[j + 7]))));
    return;
  }
  // The end's store g (from the pitch backwards) covers outputs x = pitch - 8 - 8 g + i, that
  // is m = 2 width - 1 - x = 8 g + 7 - i - pad (pad = pitch - 2 width: 0, 2, 4 or 6). Past the
  // row (m < 0) BORDER's reflected window gives output -m's value. at[k] is output k - 6,
  // shifted by 6 - pad in two selects.
  float at[END_OUT + 6];
  [[unroll]] for (int k = 0; k < END_OUT + 6; ++k) at[k] = o[abs(k - 6)];
  const int offset = 6 - (P - 2 * width);
  const bool t4 = (offset & 4) != 0, t2 = (offset & 2) != 0;
  [[unroll]] for (int k = 0; k + 4 < END_OUT + 6; ++k) at[k] = t4 ? at[k + 4] : at[k];
  [[unroll]] for (int k = 0; k + 2 < END_OUT + 6; ++k) at[k] = t2 ? at[k + 2] : at[k];
  const int stores = (P - segments) / 8;
  [[unroll]] for (int g = 0; g < END_STORES; ++g)
    if (g < stores)
      dst[(out_row + P - 8 - 8 * g) >> 3] =
          u64vec2(packUint2x32(pack4(vec4(at[8 * g + 7], at[8 * g + 6], at[8 * g + 5], at[8 * g + 4]))),
                  packUint2x32(pack4(vec4(at[8 * g + 3], at[8 * g + 2], at[8 * g + 1], at[8 * g]))));
}

// Row y's outputs at its start, or at its end (`end` a constant where main() calls it), of
// every level.
void rowEnd(int y, bool end) {
  const int n = end ? END_OUT : LEFT;
  const int row = y * srcPitch(), last = row + width - 1;
  // Source pixels from the row's start, or from its end backwards: q[i] is pixel i or
  // width - 1 - i. The end's four texels hold the last pixel at byte 48 + (last & 15).
  const int first_texel = end ? (last >> 4) - 3 : row >> 4;
  float b[64];
  [[unroll]] for (int t = 0; t < 4; ++t) {
    const uvec4 texel = texelFetch(src, first_texel + t);
    [[unroll]] for (int i = 0; i < 16; ++i) b[16 * t + i] = byteIn(texel, i);
  }
  if (end) {  // each shift its own loop: one chosen by an outer loop's counter put b in scratch memory
    const int shift = last & 15;
    const bool t8 = (shift & 8) != 0, t4 = (shift & 4) != 0, t2 = (shift & 2) != 0, t1 = (shift & 1) != 0;
    [[unroll]] for (int j = 0; j < 56; ++j) b[j] = t8 ? b[j + 8] : b[j];
    [[unroll]] for (int j = 0; j < 60; ++j) b[j] = t4 ? b[j + 4] : b[j];
    [[unroll]] for (int j = 0; j < 62; ++j) b[j] = t2 ? b[j + 2] : b[j];
    [[unroll]] for (int j = 0; j < 63; ++j) b[j] = t1 ? b[j + 1] : b[j];
  }
  float q[EDGE_SOURCE];
  [[unroll]] for (int i = 0; i < EDGE_SOURCE; ++i) q[i] = end ? b[48 - i] : b[i];
  // Doubled pixel d from the start or end, as BORDER interpolates it: d / 2 - 0.25 clamped,
  // so d = 0 is q[0] and 2 e + 1, 2 e + 2 weigh q[e] and q[e + 1] by 0.75, 0.25 and 0.25, 0.75
  // (exact products and sums of 8-bit values: the same floats in either direction).
  float u[EDGE_DOUBLED];
  u[0] = q[0] * 0.25 + q[0] * 0.75;
  [[unroll]] for (int d = 1; d < n + SPLIT; ++d) {
    const int e = (d - 1) >> 1;
    const float f = (d & 1) == 1 ? 0.25 : 0.75;
    u[d] = q[e] * (1.0 - f) + q[e + 1] * f;
  }
  // Each level a call with a constant: its loops then unroll by its radius.
  endLevel(0, y, end, u);
  if (LEVELS > 1) endLevel(1, y, end, u);
  if (LEVELS > 2) endLevel(2, y, end, u);
  if (LEVELS > 3) endLevel(3, y, end, u);
  if (LEVELS > 4) endLevel(4, y, end, u);
  if (LEVELS > 5) endLevel(5, y, end, u);
}

// Level l's interior outputs 32 s .. 32 s + 31 of row y from source pixels p (16 s - 16 ..).
void interiorLevel(int l, int y, int s, float p[48]) {
  const int K = radiusOf(l) / 2 + 1;  // phase 0 reads source pixels e - K .. e + radius + 1 - K
  // Doubled pixels 32 s + 2 e and 2 e + 1 (p[16 + e] is source pixel 16 s + e): the phases sit
  // at e - 0.25 and e + 0.25, mirror images about e (h_1[j] = h_0[-j]), so they are the sum
  // and the difference of a symmetric and an antisymmetric filter.
  float o[OUT];
  [[unroll]] for (int e = 0; e < OUT / 2; ++e) {
    float sum = taps[29 * l] * p[16 + e], difference = 0.0;
    [[unroll]] for (int j = 1; j <= K; ++j) {
      sum += taps[29 * l + j] * (p[16 + e + j] + p[16 + e - j]);
      difference += taps[29 * l + K + j] * (p[16 + e + j] - p[16 + e - j]);
    }
    o[2 * e] = sum + difference;
    o[2 * e + 1] = sum - difference;
  }
  store32(y * dstPitch() + 8 * l * rowsImage(), OUT * s, o);
}

// The interior segments s end where the window's last source pixel, 16 s + EMAX + 1, leaves one
// before the row's end (VulkanSift's splitSegments).
const int EMAX = (OUT - 1 + SPLIT) / 2;

void main() {
  if (VARIANT != 1) loadWeights();
  // Invocations over (source row, segment) pairs, rows first; EDGES: the rows alone.
  const ivec2 item = lineAndRow(height);
  const int y = item.x;
  if (VARIANT == 2) {
    if (item.y == 0) {
      rowEnd(y, false);
      rowEnd(y, true);
    }
    return;
  }
  const int gy = item.y;
  const int s = gy + (gy >= (segments & 0xffff) ? segments >> 16 : 0);
  if (16 * s >= width || (!BORDER && 16 * s + EMAX + 2 > width)) return;
  const int row = y * srcPitch();
  if (BORDER) {
    float u[WINDOW];  // the doubled row at 32 s - RADIUS + k
    [[unroll]] for (int k = 0; k < WINDOW; ++k) {
      const int x = reflect101(OUT * s - RADIUS + k, 2 * width);
      const float sx = float(x) * 0.5 - 0.25;
      const int a = int(floor(sx));
      const float f = sx - float(a);
      const int i0 = row + clamp(a, 0, width - 1), i1 = row + clamp(a + 1, 0, width - 1);
      u[k] = byteIn(texelFetch(src, i0 >> 4), i0) * (1.0 - f) + byteIn(texelFetch(src, i1 >> 4), i1) * f;
    }
    float o[OUT];
    [[unroll]] for (int c = 0; c < OUT; ++c) {
      float sum = weights[0] * u[c + RADIUS];
      [[unroll]] for (int k = 1; k <= RADIUS; ++k) sum += weights[k] * (u[c + RADIUS - k] + u[c + RADIUS + k]);
      o[c] = sum;
    }
    store32(y * dstPitch(), OUT * s, o);
    return;
  }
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
  interiorLevel(0, y, s, p);
  if (LEVELS > 1) interiorLevel(1, y, s, p);
  if (LEVELS > 2) interiorLevel(2, y, s, p);
  if (LEVELS > 3) interiorLevel(3, y, s, p);
  if (LEVELS > 4) interiorLevel(4, y, s, p);
  if (LEVELS > 5) interiorLevel(5, y, s, p);
}
