#version 450
// Scale-space extremum test of one octave (the first half of OpenCV's findScaleSpaceExtrema):
// for each DoG layer 1 .. LAYERS, |D| > threshold and >= (or <=) all 26 neighbours. Hits are
// appended, packed, to the detected list; refine.comp does the expensive part on them only.
//
// CPU drivers run both sides of every branch for all lanes, masked, so a heavy rare path in
// a per-pixel kernel costs every pixel: hence the split. Loads dominate there too, so
// invocation (x, y) slides along PIXELS consecutive pixels of row y, loading each column of
// the octave's LAYERS + 2 DoG layers (3 rows each) once and testing every layer on it.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "sift/control.glsl"

layout(constant_id = 3) const int PIXELS = 8;
layout(constant_id = 4) const int LAYERS = 3;  // at most 3: five DoG layers

layout(std430, binding = 0) readonly buffer D0 { float d0[]; };
layout(std430, binding = 1) readonly buffer D1 { float d1[]; };
layout(std430, binding = 2) readonly buffer D2 { float d2[]; };
layout(std430, binding = 3) readonly buffer D3 { float d3[]; };
layout(std430, binding = 4) readonly buffer D4 { float d4[]; };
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

// Rows y-1, y, y+1 of one DoG layer at one column.
struct Triple {
  float a, b, c;
};
struct Column {
  Triple l[5];
};

Triple triple(int layer, int p) {
  switch (layer) {  // a constant after unrolling: no switch is left at run time
    case 0: return Triple(d0[p - pitch], d0[p], d0[p + pitch]);
    case 1: return Triple(d1[p - pitch], d1[p], d1[p + pitch]);
    case 2: return Triple(d2[p - pitch], d2[p], d2[p + pitch]);
    case 3: return Triple(d3[p - pitch], d3[p], d3[p + pitch]);
    default: return Triple(d4[p - pitch], d4[p], d4[p + pitch]);
  }
}

Column load(int x, int y) {
  const int p = y * pitch + x;
  Column c;
  for (int l = 0; l < LAYERS + 2; ++l) c.l[l] = triple(l, p);
  return c;
}

bool atLeast(float v, Triple t) { return v >= t.a && v >= t.b && v >= t.c; }
bool atMost(float v, Triple t) { return v <= t.a && v <= t.b && v <= t.c; }

void append(int x, int y, int layer) {
  const uint slot = atomicAdd(control.lists[SIFT_DETECTED].total, 1u);
  atomicAdd(control.lists[SIFT_DETECTED].count[octave], 1u);
  if (slot < capacity) detected[slot] = uint(x) | (uint(y) << 13) | (uint(layer) << 26);
}

void main() {
  const int y = int(gl_GlobalInvocationID.y) + BORDER;
  const int x0 = int(gl_GlobalInvocationID.x) * PIXELS + BORDER;
  if (y >= height - BORDER || x0 >= width - BORDER) return;
  Column left = load(x0 - 1, y), mid = load(x0, y);
  for (int i = 0; i < PIXELS; ++i) {
    const int x = x0 + i;
    if (x >= width - BORDER) break;
    const Column right = load(x + 1, y);
    for (int l = 1; l <= LAYERS; ++l) {
      const float v = mid.l[l].b;
      // OpenCV's test: the 8 in-layer neighbours and all 9 of the layers below and above.
      const bool is_max = v > 0.0 && atLeast(v, left.l[l]) && atLeast(v, right.l[l]) && v >= mid.l[l].a &&
                          v >= mid.l[l].c && atLeast(v, left.l[l - 1]) && atLeast(v, mid.l[l - 1]) &&
                          atLeast(v, right.l[l - 1]) && atLeast(v, left.l[l + 1]) && atLeast(v, mid.l[l + 1]) &&
                          atLeast(v, right.l[l + 1]);
      const bool is_min = v < 0.0 && atMost(v, left.l[l]) && atMost(v, right.l[l]) && v <= mid.l[l].a &&
                          v <= mid.l[l].c && atMost(v, left.l[l - 1]) && atMost(v, mid.l[l - 1]) &&
                          atMost(v, right.l[l - 1]) && atMost(v, left.l[l + 1]) && atMost(v, mid.l[l + 1]) &&
                          atMost(v, right.l[l + 1]);
      if (abs(v) > threshold && (is_max || is_min)) append(x, y, l);
    }
    left = mid;
    mid = right;
  }
}
