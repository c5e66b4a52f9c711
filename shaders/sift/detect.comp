#version 450
// Scale-space extremum test of one octave (the first half of OpenCV's findScaleSpaceExtrema):
// for each DoG layer 1 .. LAYERS, |D| > threshold and >= (or <=) all 26 neighbours. Hits are
// appended, packed, to the detected list; refine.comp does the expensive part on them only.
//
// CPU drivers run both sides of every branch for all lanes, masked, so a heavy rare path in
// a per-pixel kernel costs every pixel: hence the split, and hence an invocation gathers its
// hits in a bit mask and appends them once (two atomics and a store per pixel and layer were
// a tenth of the kernel on lavapipe). Loads dominate too: the DoG layers are read as texels
// (one vector gather on lavapipe), and invocation (x, y) slides along PIXELS consecutive
// pixels of row y, loading each column of the octave's LAYERS + 2 DoG layers (3 rows each)
// once and testing every layer on it.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "sift/control.glsl"

layout(constant_id = 3) const int PIXELS = 8;
layout(constant_id = 4) const int LAYERS = 3;  // at most 3: five DoG layers

// DoG layers 0 .. LAYERS + 1, float bits (Access::Texels).
layout(binding = 0) uniform usamplerBuffer d0;
layout(binding = 1) uniform usamplerBuffer d1;
layout(binding = 2) uniform usamplerBuffer d2;
layout(binding = 3) uniform usamplerBuffer d3;
layout(binding = 4) uniform usamplerBuffer d4;
layout(std430, binding = 5) writeonly buffer Detected { uint detected[]; };  // x | y << 13 | layer << 26
layout(std430, binding = 6) buffer Control { SiftControl control; };
layout(push_constant) uniform Params {
  int width;
  int height;
  int pitch;
  int octave;
  float threshold;
  uint capacity;
};

const int BORDER = 5;  // SIFT_IMG_BORDER

// Rows y-1, y, y+1 of one DoG layer at one column, as loaded.
struct Triple {
  float a, b, c;
};
// What the test needs of a column, per DoG layer: row y, and the largest and smallest of
// rows y-1 .. y+1. Each column is reduced once and serves three pixels.
struct Column {
  float v[5], hi[5], lo[5];
};

Triple triple(usamplerBuffer d, int p) {
  return Triple(uintBitsToFloat(texelFetch(d, p - pitch).x), uintBitsToFloat(texelFetch(d, p).x),
                uintBitsToFloat(texelFetch(d, p + pitch).x));
}
Triple triple(int layer, int p) {
  switch (layer) {  // a constant after unrolling: no switch is left at run time
    case 0: return triple(d0, p);
    case 1: return triple(d1, p);
    case 2: return triple(d2, p);
    case 3: return triple(d3, p);
    default: return triple(d4, p);
  }
}

Column load(int x, int y) {
  const int p = y * pitch + x;
  Column c;
  for (int l = 0; l < LAYERS + 2; ++l) {
    const Triple t = triple(l, p);
    c.v[l] = t.b;
    c.hi[l] = max(max(t.a, t.b), t.c);
    c.lo[l] = min(min(t.a, t.b), t.c);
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
  for (int i = 0; i < PIXELS; ++i) {
    const int x = x0 + i;
    if (x >= width - BORDER) break;
    const Column right = load(x + 1, y);
    for (int l = 1; l <= LAYERS; ++l) {
      const float v = mid.v[l];
      // OpenCV's test: v >= (or <=) its 8 in-layer neighbours and all 9 of the layers below
      // and above, not strictly; the same as v >= the largest of the 3x3x3 block, v itself
      // included (16 max and min per pixel and layer instead of 52 comparisons).
      const float hi = max(max(max(left.hi[l - 1], mid.hi[l - 1]), max(right.hi[l - 1], left.hi[l])),
                           max(max(mid.hi[l], right.hi[l]), max(max(left.hi[l + 1], mid.hi[l + 1]), right.hi[l + 1])));
      const float lo = min(min(min(left.lo[l - 1], mid.lo[l - 1]), min(right.lo[l - 1], left.lo[l])),
                           min(min(mid.lo[l], right.lo[l]), min(min(left.lo[l + 1], mid.lo[l + 1]), right.lo[l + 1])));
      const bool is_max = v > 0.0 && v >= hi, is_min = v < 0.0 && v <= lo;
      if (abs(v) > threshold && (is_max || is_min)) hits |= 1u << uint(i * LAYERS + l - 1);
    }
    left = mid;
    mid = right;
  }
  if (hits != 0u) append(x0, y, hits);
}
