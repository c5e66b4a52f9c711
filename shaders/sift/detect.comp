#version 450
// Scale-space extremum test of one DoG layer of one octave (the first half of OpenCV's
// findScaleSpaceExtrema): |D| > threshold and >= (or <=) all 26 neighbours. Hits are
// appended, packed, to the detected list; refine.comp does the expensive part on them only.
//
// CPU drivers run both sides of every branch for all lanes, masked, so a heavy rare path in
// a per-pixel kernel costs every pixel. Hence the split, and a sliding window: invocation
// (x, y) tests PIXELS consecutive pixels of row y, loading each 3x3x3 column once.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "sift/control.glsl"

layout(constant_id = 3) const int PIXELS = 8;

layout(std430, binding = 0) readonly buffer Below { float below[]; };
layout(std430, binding = 1) readonly buffer Here { float here[]; };
layout(std430, binding = 2) readonly buffer Above { float above[]; };
layout(std430, binding = 3) writeonly buffer Detected { uint detected[]; };  // x | y << 13 | layer << 26
layout(std430, binding = 4) buffer Control { SiftControl control; };
layout(push_constant) uniform Params {
  int width;
  int height;
  int pitch;
  int octave;
  int layer;
  float threshold;
  uint capacity;
};

const int BORDER = 5;  // SIFT_IMG_BORDER

struct Column {
  float b0, b1, b2, h0, h1, h2, a0, a1, a2;  // rows y-1, y, y+1 of below, here, above
};

Column load(int x, int y) {
  const int p = y * pitch + x;
  return Column(below[p - pitch], below[p], below[p + pitch], here[p - pitch], here[p], here[p + pitch],
                above[p - pitch], above[p], above[p + pitch]);
}

bool isMax(float v, Column c) {
  return v >= c.b0 && v >= c.b1 && v >= c.b2 && v >= c.h0 && v >= c.h2 && v >= c.a0 && v >= c.a1 && v >= c.a2;
}
bool isMin(float v, Column c) {
  return v <= c.b0 && v <= c.b1 && v <= c.b2 && v <= c.h0 && v <= c.h2 && v <= c.a0 && v <= c.a1 && v <= c.a2;
}
bool allAtMost(float v, Column c) {  // neighbours in a side column, the middle row included
  return isMax(v, c) && v >= c.h1;
}
bool allAtLeast(float v, Column c) { return isMin(v, c) && v <= c.h1; }

void main() {
  const int y = int(gl_GlobalInvocationID.y) + BORDER;
  const int x0 = int(gl_GlobalInvocationID.x) * PIXELS + BORDER;
  if (y >= height - BORDER || x0 >= width - BORDER) return;
  Column left = load(x0 - 1, y), mid = load(x0, y);
  for (int i = 0; i < PIXELS; ++i) {
    const int x = x0 + i;
    if (x >= width - BORDER) break;
    const Column right = load(x + 1, y);
    const float v = mid.h1;
    const bool hit = abs(v) > threshold && ((v > 0.0 && isMax(v, mid) && allAtMost(v, left) && allAtMost(v, right)) ||
                                            (v < 0.0 && isMin(v, mid) && allAtLeast(v, left) && allAtLeast(v, right)));
    if (hit) {
      const uint slot = atomicAdd(control.lists[SIFT_DETECTED].total, 1u);
      atomicAdd(control.lists[SIFT_DETECTED].count[octave], 1u);
      if (slot < capacity) detected[slot] = uint(x) | (uint(y) << 13) | (uint(layer) << 26);
    }
    left = mid;
    mid = right;
  }
}
