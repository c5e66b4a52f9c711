#version 450
// Scale-space extremum test of one octave (the first half of OpenCV's findScaleSpaceExtrema):
// for each DoG layer 1 .. LAYERS, |D| > threshold and >= (or <=) all 26 neighbours. Hits are
// appended, packed, to the detected list; refine.comp does the expensive part on them only.
//
// CPU drivers run both sides of every branch for all lanes, masked, so a heavy rare path in
// a per-pixel kernel costs every pixel: hence the split, and hence an invocation gathers its
// hits in a bit mask and appends them once (two atomics and a store per pixel and layer were
// a tenth of the kernel on lavapipe). Loads dominate too: the Gaussian levels are read as
// texels (one vector gather on lavapipe) of two pixels, and invocation (x, y) slides along
// PIXELS consecutive pixels of row y, loading each pair of columns of the octave's levels
// once (3 rows each) and testing every layer on them. Every loop has a constant trip count and unrolls: an array
// indexed by a loop counter that stays a variable lives in scratch memory on CPU drivers,
// read lane by lane (it tripled this kernel's time).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "sift/control.glsl"

layout(constant_id = 3) const int PIXELS = 8;  // even: columns are read in pairs
layout(constant_id = 4) const int LAYERS = 3;  // at most 3: six Gaussian levels, five DoG layers
layout(constant_id = 5) const bool ONE_RANGE = true;

layout(std430, binding = 6) writeonly buffer Detected { uint detected[]; };  // x | y << 13 | layer << 26
layout(std430, binding = 7) buffer Control { SiftControl control; };
layout(push_constant) uniform Params {
  int width;
  int height;
  int pitch;
  int octave;
  float threshold;
  uint capacity;
  uint level_texels;  // ONE_RANGE: texels from one Gaussian level to the next in binding 0
};

#include "sift/levels.glsl"

const int BORDER = 5;  // SIFT_IMG_BORDER: odd, so x0 - 1 and every pair start are even

// What the test needs of a column, per DoG layer: row y, and the largest and smallest of
// rows y-1 .. y+1. Each column is reduced once and serves three pixels.
struct Column {
  float v[5], hi[5], lo[5];
};

// Two adjacent columns.
struct Pair {
  Column a, b;
};

// Columns x and x + 1, x even: rows y-1 .. y+1 of each level are one texel each.
Pair load(int x, int y) {
  const int t = (y * pitch + x) >> 1, row = pitch >> 1;
  Pair c;
  uint below0 = levelTexel(0, t - row), below1 = levelTexel(0, t), below2 = levelTexel(0, t + row);
  [[unroll]] for (int l = 0; l < LAYERS + 2; ++l) {
    const uint above0 = levelTexel(l + 1, t - row), above1 = levelTexel(l + 1, t), above2 = levelTexel(l + 1, t + row);
    // Exact differences of the stored values, both columns at once.
    const vec2 d0 = (vec2(above0 & 0xffffu, above0 >> 16) - vec2(below0 & 0xffffu, below0 >> 16)) * (1.0 / FIXED16_SCALE);
    const vec2 d1 = (vec2(above1 & 0xffffu, above1 >> 16) - vec2(below1 & 0xffffu, below1 >> 16)) * (1.0 / FIXED16_SCALE);
    const vec2 d2 = (vec2(above2 & 0xffffu, above2 >> 16) - vec2(below2 & 0xffffu, below2 >> 16)) * (1.0 / FIXED16_SCALE);
    c.a.v[l] = d1.x;
    c.a.hi[l] = max(max(d0.x, d1.x), d2.x);
    c.a.lo[l] = min(min(d0.x, d1.x), d2.x);
    c.b.v[l] = d1.y;
    c.b.hi[l] = max(max(d0.y, d1.y), d2.y);
    c.b.lo[l] = min(min(d0.y, d1.y), d2.y);
    below0 = above0;
    below1 = above1;
    below2 = above2;
  }
  return c;
}

// Tests pixel x0 + i (columns left, mid, right) in every layer; sets its bits of hits.
void test(Column left, Column mid, Column right, int i, bool inside, inout uint hits) {
  [[unroll]] for (int l = 1; l <= LAYERS; ++l) {
    const float v = mid.v[l];
    // OpenCV's test: v >= (or <=) its 8 in-layer neighbours and all 9 of the layers below
    // and above, not strictly; the same as v >= the largest of the 3x3x3 block, v itself
    // included (16 max and min per pixel and layer instead of 52 comparisons).
    const float hi = max(max(max(left.hi[l - 1], mid.hi[l - 1]), max(right.hi[l - 1], left.hi[l])),
                         max(max(mid.hi[l], right.hi[l]), max(max(left.hi[l + 1], mid.hi[l + 1]), right.hi[l + 1])));
    const float lo = min(min(min(left.lo[l - 1], mid.lo[l - 1]), min(right.lo[l - 1], left.lo[l])),
                         min(min(mid.lo[l], right.lo[l]), min(min(left.lo[l + 1], mid.lo[l + 1]), right.lo[l + 1])));
    const bool is_max = v > 0.0 && v >= hi, is_min = v < 0.0 && v <= lo;
    if (inside && abs(v) > threshold && (is_max || is_min)) hits |= 1u << uint(i * LAYERS + l - 1);
  }
}

// Appends one invocation's hits: bit i * LAYERS + l - 1 for pixel x0 + i, layer l.
void append(int x0, int y, uint hits) {
  const uint n = uint(bitCount(hits));
  uint slot = atomicAdd(control.lists[SIFT_DETECTED].total, n);
  atomicAdd(control.lists[SIFT_DETECTED].count[octave], n);
  while (hits != 0u) {
    const int bit = findLSB(hits);
    hits &= hits - 1u;
    const int x = x0 + bit / LAYERS, layer = bit % LAYERS + 1;
    if (slot < capacity) detected[slot] = uint(x) | (uint(y) << 13) | (uint(layer) << 26);
    ++slot;
  }
}

void main() {
  const int y = int(gl_GlobalInvocationID.y) + BORDER;
  const int x0 = int(gl_GlobalInvocationID.x) * PIXELS + BORDER;
  if (y >= height - BORDER || x0 >= width - BORDER) return;
  // Pixels x0 + 2j and x0 + 2j + 1 take columns x0 + 2j - 1 .. x0 + 2j + 2: the pair before and
  // the pair after. Columns past the row's end read its padding or the next row, unused.
  Pair before = load(x0 - 1, y);
  uint hits = 0u;
  [[unroll]] for (int j = 0; j < PIXELS / 2; ++j) {
    const Pair after = load(x0 + 2 * j + 1, y);
    test(before.a, before.b, after.a, 2 * j, x0 + 2 * j < width - BORDER, hits);
    test(before.b, after.a, after.b, 2 * j + 1, x0 + 2 * j + 1 < width - BORDER, hits);
    before = after;
  }
  if (hits != 0u) append(x0, y, hits);
}
