#version 450
// The last, small octaves of the SIFT pyramid in one dispatch of one workgroup: for each
// octave, its first COPIED levels (as downsample.comp takes them) and the blurs of the others
// up to level LEVELS (gaussian_blur16.comp's row and column passes, border path), with
// barriers between the passes. Octaves 4 .. 8 of a
// 400x533 frame hold about 4,400 pixels a level, but as separate kernels they were 55
// dispatches, each costing lavapipe more than its work (about 35 us each, 1.9 ms in all).
//
// The results are those of the separate kernels, bit for bit: the same operations in the same
// order, every blur taking RADIUS = the largest level radius with the weights past a level's
// own radius zero (x + 0 * y == x), reading and writing the same 16-bit integers.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require  // [[unroll]]: the windows stay in registers
#include "common.glsl"

layout(constant_id = 3) const int RADIUS = 13;  // the largest radius of the LEVELS blurs
layout(constant_id = 4) const int LEVELS = 5;   // blurs per octave: levels 1 .. LEVELS
layout(constant_id = 5) const int SOURCE = 3;   // the first level downsampled into the next octave
layout(constant_id = 6) const int COPIED = 1;   // levels downsampled: SOURCE .. SOURCE + COPIED - 1
const int OUTPUTS = 16;                         // row pass: pixels per item
const int MAX_OCTAVES = 6;

// The previous octave's levels SOURCE .. SOURCE + COPIED - 1, src_stride quads apart.
layout(std430, binding = 0) readonly buffer Src { uvec2 src[]; };
// All small octaves' levels, then the row pass's scratch image; as quads and as words.
layout(std430, binding = 1) coherent buffer Quads { uvec2 quads[]; };
layout(std430, binding = 1) coherent buffer Words { uint words[]; };
layout(std430, binding = 2) readonly buffer Weights { float weights[]; };  // [LEVELS][RADIUS + 1]
layout(push_constant) uniform Params {
  int src_pitch;
  int count;       // small octaves
  int tmp;         // the scratch image's first quad
  int src_stride;
  ivec4 octaves[MAX_OCTAVES];  // width, height, first quad, quads from one level to the next
};

#include "sift/fixed16.glsl"
#include "image/reflect.glsl"

int pitchOf(int width) { return (width + 7) / 8 * 8; }  // DeviceBlur::pitchFor

void sync() {
  memoryBarrierBuffer();
  barrier();
}

// Pixel i (row-major, pitch included) of the image starting at quad q.
float pixelAt(int q, int i) { return pixel16Raw(words[2 * q + (i >> 1)], i); }

void main() {
  const int t = int(gl_LocalInvocationID.x), T = int(gl_WorkGroupSize.x);
  for (int o = 0; o < count; ++o) {
    const int w = octaves[o].x, h = octaves[o].y, base = octaves[o].z, stride = octaves[o].w;
    const int pitch = pitchOf(w), row_quads = pitch / 4;

    // Levels 0 .. COPIED - 1: every second pixel of the previous octave's levels from SOURCE
    // on (downsample.comp).
    for (int item = t; item < row_quads * h * COPIED; item += T) {
      const int c = item / (row_quads * h), rest = item - c * (row_quads * h);
      const int y = rest / row_quads, x0 = (rest - y * row_quads) * 4;
      if (x0 >= w) continue;
      uvec2 a, b = uvec2(0u);
      if (o == 0) {
        const int s0 = c * src_stride + ((2 * y * src_pitch + 2 * x0) >> 2);
        a = src[s0];
        if (x0 + 2 < w) b = src[s0 + 1];
      } else {
        const int prev_pitch = pitchOf(octaves[o - 1].x);
        const int s0 = octaves[o - 1].z + (SOURCE + c) * octaves[o - 1].w + ((2 * y * prev_pitch + 2 * x0) >> 2);
        a = quads[s0];
        if (x0 + 2 < w) b = quads[s0 + 1];
      }
      quads[base + c * stride + ((y * pitch + x0) >> 2)] = everySecond(a, b);
    }
    sync();

    for (int l = COPIED; l <= LEVELS; ++l) {
      float wk[RADIUS + 1];
      [[unroll]] for (int k = 0; k <= RADIUS; ++k) wk[k] = weights[(l - 1) * (RADIUS + 1) + k];
      const int from = base + (l - 1) * stride, to = base + l * stride;

      // Rows: level l - 1 -> scratch, OUTPUTS pixels per item (gaussian_blur.glsl's border path).
      const int segments = (w + OUTPUTS - 1) / OUTPUTS;
      for (int item = t; item < segments * h; item += T) {
        const int y = item / segments, first = (item - y * segments) * OUTPUTS;
        float window[OUTPUTS + 2 * RADIUS];
        [[unroll]] for (int k = 0; k < OUTPUTS + 2 * RADIUS; ++k)
          window[k] = pixelAt(from, y * pitch + reflect101(first - RADIUS + k, w));
        [[unroll]] for (int j = 0; j < OUTPUTS; j += 4) {
          vec4 out4;
          [[unroll]] for (int c = 0; c < 4; ++c) {
            float sum = wk[0] * window[j + c + RADIUS];
            [[unroll]] for (int k = 1; k <= RADIUS; ++k)
              sum += wk[k] * (window[j + c + RADIUS - k] + window[j + c + RADIUS + k]);
            out4[c] = sum;
          }
          if (first + j < pitch) quads[tmp + ((y * pitch + first + j) >> 2)] = pack4Raw(out4);
        }
      }
      sync();

      // Columns: scratch -> level l, a quad of columns and OUTPUTS rows per item.
      const int used_quads = (w + 3) / 4, row_segments = (h + OUTPUTS - 1) / OUTPUTS;
      for (int item = t; item < used_quads * row_segments; item += T) {
        const int s = item / used_quads, q = item - s * used_quads, first = s * OUTPUTS;
        vec4 window[OUTPUTS + 2 * RADIUS];
        [[unroll]] for (int k = 0; k < OUTPUTS + 2 * RADIUS; ++k)
          window[k] = unpack4Raw(quads[tmp + reflect101(first - RADIUS + k, h) * row_quads + q]);
        [[unroll]] for (int j = 0; j < OUTPUTS; ++j) {
          if (first + j >= h) break;
          vec4 sum = wk[0] * window[j + RADIUS];
          [[unroll]] for (int k = 1; k <= RADIUS; ++k) sum += wk[k] * (window[j + RADIUS - k] + window[j + RADIUS + k]);
          quads[to + (first + j) * row_quads + q] = pack4Raw(sum);
        }
      }
      sync();
    }
  }
}
