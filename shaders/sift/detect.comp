#version 450
// Scale-space extremum test of one octave (the first half of OpenCV's findScaleSpaceExtrema):
// for each DoG layer 1 .. LAYERS, |D| > threshold and >= (or <=) all 26 neighbours. Hits are
// appended, packed, to the detected list; refine.comp does the expensive part on them only.
//
// CPU drivers run both sides of every branch for all lanes, masked, so a heavy rare path in
// a per-pixel kernel costs every pixel: hence the split, and hence an invocation gathers its
// hits in a bit mask and appends them once (two atomics and a store per pixel and layer were
// a tenth of the kernel on lavapipe). Loads dominate too: the Gaussian levels are read as
// texels (one vector gather on lavapipe), and invocation (x, y) slides along PIXELS
// consecutive pixels of row y, loading each column of the octave's levels once (3 rows each)
// and testing every layer on it. Every loop has a constant trip count and unrolls: an array
// indexed by a loop counter that stays a variable lives in scratch memory on CPU drivers,
// read lane by lane (it tripled this kernel's time).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "sift/control.glsl"

layout(constant_id = 3) const int PIXELS = 8;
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

const int BORDER = 5;  // SIFT_IMG_BORDER

// What the test needs of a column, per DoG layer: row y, and the largest and smallest of
// rows y-1 .. y+1. Each column is reduced once and serves three pixels.
struct Column {
  float v[5], hi[5], lo[5];
};

// Rows y-1, y, y+1 at one column.
struct Triple {
  float a, b, c;
};

Triple levelRows(int lv, int p) {
  const int up = p - pitch, down = p + pitch;
  return Triple(pixel16(levelTexel(lv, up >> 1), up), pixel16(levelTexel(lv, p >> 1), p),
                pixel16(levelTexel(lv, down >> 1), down));
}

// Column x.
Column load(int x, int y) {
  const int p = y * pitch + x;
  Column c;
  Triple below = levelRows(0, p);
  [[unroll]] for (int l = 0; l < LAYERS + 2; ++l) {
    const Triple above = levelRows(l + 1, p);
    const float d0 = above.a - below.a, d1 = above.b - below.b, d2 = above.c - below.c;
    c.v[l] = d1;
    c.hi[l] = max(max(d0, d1), d2);
    c.lo[l] = min(min(d0, d1), d2);
    below = above;
  }
  return c;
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
  Column left = load(x0 - 1, y), mid = load(x0, y);
  uint hits = 0u;
  [[unroll]] for (int i = 0; i < PIXELS; ++i) {
    const bool inside = x0 + i < width - BORDER;
    const Column right = load(x0 + i + 1, y);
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
    left = mid;
    mid = right;
  }
  if (hits != 0u) append(x0, y, hits);
}
