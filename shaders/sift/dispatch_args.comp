#version 450
// Segment starts and indirect-dispatch arguments per octave of one list (MODE: SIFT_DETECTED or
// SIFT_REFINED; sift/select.comp does the oriented and selected lists'), from its per-octave
// counts. One invocation: there are at most SIFT_MAX_OCTAVES numbers to add.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "sift/control.glsl"

layout(constant_id = 3) const uint MODE = 0;
layout(constant_id = 4) const uint ITEMS_PER_GROUP = 64;

layout(std430, binding = 0) buffer Control { SiftControl control; };
layout(push_constant) uniform Params {
  uint octaves;
  uint capacity;
};

void main() {
  if (gl_GlobalInvocationID.x != 0) return;
  uint start = 0;
  for (uint o = 0; o < SIFT_MAX_OCTAVES; ++o) {
    const uint n = o < octaves ? control.lists[MODE].count[o] : 0;
    // Items past the capacity were counted but not stored.
    const uint stored = start >= capacity ? 0 : min(n, capacity - start);
    control.lists[MODE].start[o] = start;
    control.lists[MODE].args[o * 3 + 0] = (stored + ITEMS_PER_GROUP - 1) / ITEMS_PER_GROUP;
    control.lists[MODE].args[o * 3 + 1] = 1;
    control.lists[MODE].args[o * 3 + 2] = 1;
    start += n;
  }
}
