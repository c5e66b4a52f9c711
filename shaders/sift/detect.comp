#version 450
// Scale-space extremum test of one octave (the first half of OpenCV's findScaleSpaceExtrema):
// for each DoG layer 1 .. LAYERS, |D| > threshold and >= (or <=) all 26 neighbours. Hits are
// appended, packed, to the detected list; refine.comp does the expensive part on them only.
//
// CPU drivers run both sides of every branch for all lanes, masked, so a heavy rare path in
// a per-pixel kernel costs every pixel: hence the split, and hence an invocation gathers its
// hits in a bit mask and appends them once (two atomics and a store per pixel and layer were
// a tenth of the kernel on lavapipe). Loads dominate too: the Gaussian levels are read as
// 16-byte texels of eight pixels (each fetch is a call on lavapipe), and invocation (x, y)
// tests PIXELS consecutive pixels of row y, loading the octave's levels at each run of eight
// columns once (3 rows each) and testing every layer on them. Every array index is a constant (loops
// unroll, main() is written out): an array indexed by a loop counter that stays a variable
// lives in scratch memory on CPU drivers, read lane by lane (it tripled this kernel's time).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "sift/control.glsl"

layout(constant_id = 3) const int LAYERS = 3;  // at most 3: six Gaussian levels, five DoG layers
layout(constant_id = 4) const bool ONE_RANGE = true;
const int PIXELS = 8;  // per invocation, written out in main()

// x | y << 13 | layer << 26 | octave << 28
layout(std430, binding = 6) writeonly buffer Detected { uint detected[]; };
layout(std430, binding = 7) buffer Control { SiftControl control; };
// One dispatch per octave, its parameters push constants: each invocation reads them, and
// CPU drivers would load them from the later stages' octave table (sift/octaves.glsl) lane by
// lane (as a storage buffer: detection about 5.3 -> 6.1 ms on lavapipe at 400x533). Octaves 1-6 in
// one dispatch, their parameters picked from push-constant arrays, were slower still.
layout(push_constant) uniform Params {
  int width;
  int height;
  int pitch;
  int octave;
  int segment;  // the detected list's count it appends to
  float threshold;
  uint capacity;
  uint level_texels;  // ONE_RANGE: texels from one Gaussian level to the next in binding 0
};
const uint level_base = 0u;  // binding 0 starts at the octave's level 0

#include "sift/levels.glsl"

const int BORDER = 5;  // SIFT_IMG_BORDER; x0 - 1 = 8 gid starts a 16-byte texel

// What the test needs of a column, per DoG layer: row y, and the largest and smallest of
// rows y-1 .. y+1 (for the tested layers 1 .. LAYERS, after load(): of rows y-1 .. y+1 in
// layers l-1 .. l+1). Each column is reduced once and serves three pixels. DoG values are the
// differences of the stored integers (round(value * 256)), compared as integers: the same
// decisions as on the scaled floats (exact, and the scale does not change an order or a sign),
// without a conversion or a multiply per pixel and level.
struct Column {
  int v[5], hi[5], lo[5];
};

// Columns 4h .. 4h + 3 of a 16-byte texel (h a constant after unrolling).
uvec2 half8(uvec4 t, int h) { return h == 0 ? t.xy : t.zw; }

// The four stored integers of a texel pair.
ivec4 raw4(uvec2 u) { return ivec4(uvec4(u.x & 0xffffu, u.x >> 16, u.y & 0xffffu, u.y >> 16)); }

// Eight adjacent columns.
struct Oct {
  Column c[8];
};

// Columns x .. x + 7, x a multiple of 8: rows y-1 .. y+1 of each level are one 16-byte texel each.
Oct load(int x, int y) {
  const int t = (y * pitch + x) >> 3, row = pitch >> 3;
  Oct q;
  uvec4 below0 = levelTexel4(0, t - row), below1 = levelTexel4(0, t), below2 = levelTexel4(0, t + row);
  [[unroll]] for (int l = 0; l < LAYERS + 2; ++l) {
    const uvec4 above0 = levelTexel4(l + 1, t - row), above1 = levelTexel4(l + 1, t),
                above2 = levelTexel4(l + 1, t + row);
    [[unroll]] for (int h = 0; h < 2; ++h) {
      // Differences of the stored integers, four columns at once.
      const ivec4 d0 = raw4(half8(above0, h)) - raw4(half8(below0, h));
      const ivec4 d1 = raw4(half8(above1, h)) - raw4(half8(below1, h));
      const ivec4 d2 = raw4(half8(above2, h)) - raw4(half8(below2, h));
      const ivec4 hi = max(max(d0, d1), d2), lo = min(min(d0, d1), d2);
      [[unroll]] for (int k = 0; k < 4; ++k) {
        q.c[4 * h + k].v[l] = d1[k];
        q.c[4 * h + k].hi[l] = hi[k];
        q.c[4 * h + k].lo[l] = lo[k];
      }
    }
    below0 = above0;
    below1 = above1;
    below2 = above2;
  }
  // Each tested layer's bound over its 3 x 3 x 3 block is the largest (smallest) of three
  // columns' bounds over layers l - 1 .. l + 1: those reduced here, once per column, serve the
  // three pixels that read the column (2 operations a pixel and layer where 8 were).
  [[unroll]] for (int c = 0; c < 8; ++c) {
    const int hi0 = q.c[c].hi[0], lo0 = q.c[c].lo[0];
    int hi_prev = hi0, lo_prev = lo0;
    [[unroll]] for (int l = 1; l <= LAYERS; ++l) {
      const int hi_l = q.c[c].hi[l], lo_l = q.c[c].lo[l];
      q.c[c].hi[l] = max(max(hi_prev, hi_l), q.c[c].hi[l + 1]);
      q.c[c].lo[l] = min(min(lo_prev, lo_l), q.c[c].lo[l + 1]);
      hi_prev = hi_l;
      lo_prev = lo_l;
    }
  }
  return q;
}

// Tests pixel x0 + i (columns left, mid, right) in every layer; sets its bits of hits.
void test(Column left, Column mid, Column right, int i, bool inside, int raw_threshold, inout uint hits) {
  [[unroll]] for (int l = 1; l <= LAYERS; ++l) {
    const int v = mid.v[l];
    // OpenCV's test: v >= (or <=) its 8 in-layer neighbours and all 9 of the layers below
    // and above, not strictly; the same as v >= the largest of the 3x3x3 block, v itself
    // included (the columns' bounds over the three layers, from load()).
    const int hi = max(max(left.hi[l], mid.hi[l]), right.hi[l]);
    const int lo = min(min(left.lo[l], mid.lo[l]), right.lo[l]);
    const bool is_max = v > 0 && v >= hi, is_min = v < 0 && v <= lo;
    if (inside && abs(v) > raw_threshold && (is_max || is_min)) hits |= 1u << uint(i * LAYERS + l - 1);
  }
}

// Appends one invocation's hits: bit i * LAYERS + l - 1 for pixel x0 + i, layer l.
void append(int x0, int y, uint hits) {
  const uint n = uint(bitCount(hits));
  uint slot = atomicAdd(control.lists[SIFT_DETECTED].total, n);
  atomicAdd(control.lists[SIFT_DETECTED].count[segment], n);
  while (hits != 0u) {
    const int bit = findLSB(hits);
    hits &= hits - 1u;
    const int x = x0 + bit / LAYERS, layer = bit % LAYERS + 1;
    if (slot < capacity)
      detected[slot] = uint(x) | (uint(y) << 13) | (uint(layer) << 26) | (uint(octave) << 28);
    ++slot;
  }
}

void main() {
  // Invocations over (run of PIXELS, row) pairs of the rows inside the border, runs first.
  const ivec2 item = lineAndRow((width + 1) / PIXELS);
  const int y = item.y + BORDER;
  const int x0 = item.x * PIXELS + 1;
  if (y >= height - BORDER || x0 >= width - BORDER) return;
  // Pixel x0 + i takes columns x0 + i - 1 .. x0 + i + 1: column k = x0 - 1 + k of a, b
  // below. Written out, so that every index is a constant. Columns past the row's end read
  // its padding or the next row; their pixels are not tested, nor those inside the border.
  const int last = width - BORDER;  // pixels BORDER <= x < last are tested
  const Oct a = load(x0 - 1, y), b = load(x0 + 7, y);
  uint hits = 0u;
  // |D| > threshold as integers: |raw| / 256 > t exactly when |raw| > floor(256 t).
  const int t = int(floor(threshold * FIXED16_SCALE));
  test(a.c[0], a.c[1], a.c[2], 0, x0 >= BORDER && x0 < last, t, hits);
  test(a.c[1], a.c[2], a.c[3], 1, x0 + 1 >= BORDER && x0 + 1 < last, t, hits);
  test(a.c[2], a.c[3], a.c[4], 2, x0 + 2 >= BORDER && x0 + 2 < last, t, hits);
  test(a.c[3], a.c[4], a.c[5], 3, x0 + 3 >= BORDER && x0 + 3 < last, t, hits);
  test(a.c[4], a.c[5], a.c[6], 4, x0 + 4 < last, t, hits);
  test(a.c[5], a.c[6], a.c[7], 5, x0 + 5 < last, t, hits);
  test(a.c[6], a.c[7], b.c[0], 6, x0 + 6 < last, t, hits);
  test(a.c[7], b.c[0], b.c[1], 7, x0 + 7 < last, t, hits);
  if (hits != 0u) append(x0, y, hits);
}
