#version 450
// The first half of a first-octave level when the input is doubled: each source row doubled
// along x (cv::resize INTER_LINEAR, 2x: source coordinate x / 2 - 0.25, clamped to the row) and
// blurred along x (BORDER_REFLECT_101 on the doubled row; the base blur's sigma for level 0,
// each later level's total sigma for the others), stored as 16-bit fixed point at the source's
// height: upsample_columns.comp doubles and blurs it along y. Both resize and blur are linear
// and separable, so this is their composition without the doubled image: half the rows of the
// row pass, and no pass that writes the doubled image.
//   invocation x: source row; y: segment of 16 source pixels, 32 outputs (`segments`: split |
//   skip << 16, as gaussian_blur.glsl's). Interior segments read their window in three
//   16-byte texels and filter it polyphase: doubled pixel 2 e + q is sum_j h_q[j] src[e + j],
//   the interpolation folded into the blur's taps (RADIUS + 2 a phase, where interpolating
//   and then blurring took 2 RADIUS + 1 and the interpolation); h_1 is h_0's mirror image, so
//   the two phases are a symmetric filter's output plus and minus an antisymmetric one's
//   (`weights`), three multiply-adds a tap and pair of outputs where the phases took four. BORDER segments (the window crosses a row end) reflect and clamp each
//   index, interpolate and blur; `weights` holds the blur's w[0 .. RADIUS].
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_ARB_gpu_shader_int64 : require  // 8 pixels a store in two components
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 5;
layout(constant_id = 4) const bool BORDER = false;

layout(binding = 0) uniform usamplerBuffer src;  // 8-bit pixels, rows padded to 16 (Access::Texels4)
// 8 pixels each, as two 64-bit words: CPU drivers store lane by lane and component by component.
layout(std430, binding = 1) writeonly buffer Dst { u64vec2 dst[]; };
layout(push_constant) uniform Params {
  int width;     // source pixels per row; the output has 2 width
  int height;    // source rows
  int segments;  // split | skip << 16
  // Interior: g[0 .. K], then d[1 .. K] (VulkanSift's polyphaseSumDifferenceTaps: phase sum and
  // difference); BORDER and EDGES: the blur's w[0 .. RADIUS].
  float weights[29];
};

#include "sift/fixed16.glsl"
#include "image/reflect.glsl"

const int OUT = 32;                // outputs per invocation
const int WINDOW = OUT + 2 * RADIUS;  // doubled pixels the outputs read
const int K = RADIUS / 2 + 1;         // phase 0 reads source pixels e - K .. e + RADIUS + 1 - K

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
  float o[OUT];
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
    [[unroll]] for (int c = 0; c < OUT; ++c) {
      float sum = weights[0] * u[c + RADIUS];
      [[unroll]] for (int k = 1; k <= RADIUS; ++k) sum += weights[k] * (u[c + RADIUS - k] + u[c + RADIUS + k]);
      o[c] = sum;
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
    // Doubled pixels 32 s + 2 e and 2 e + 1 (p[16 + e] is source pixel 16 s + e): the phases sit
    // at e - 0.25 and e + 0.25, mirror images about e (h_1[j] = h_0[-j]), so they are the sum
    // and the difference of a symmetric and an antisymmetric filter.
    [[unroll]] for (int e = 0; e < OUT / 2; ++e) {
      float sum = weights[0] * p[16 + e], difference = 0.0;
      [[unroll]] for (int j = 1; j <= K; ++j) {
        sum += weights[j] * (p[16 + e + j] + p[16 + e - j]);
        difference += weights[K + j] * (p[16 + e + j] - p[16 + e - j]);
      }
      o[2 * e] = sum + difference;
      o[2 * e + 1] = sum - difference;
    }
  }
  const int out_row = y * dstPitch(), first = OUT * s;
  [[unroll]] for (int j = 0; j < OUT; j += 8)
    if (first + j < dstPitch())
      dst[(out_row + first + j) >> 3] = u64vec2(packUint2x32(pack4(vec4(o[j], o[j + 1], o[j + 2], o[j + 3]))),
                                                packUint2x32(pack4(vec4(o[j + 4], o[j + 5], o[j + 6], o[j + 7]))));
}
