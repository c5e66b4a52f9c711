#version 450
// Segment starts and indirect-dispatch arguments per octave, from the per-octave counts:
// MODE 0 for the candidates (before orientation), 1 for the oriented keypoints (before
// descriptors). One invocation: there are at most SIFT_MAX_OCTAVES numbers to add.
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
    const uint n = o < octaves ? (MODE == 0 ? control.candidate_count[o] : control.oriented_count[o]) : 0;
    // Items past the capacity were counted but not stored.
    const uint stored = start >= capacity ? 0 : min(n, capacity - start);
    const uint groups = (stored + ITEMS_PER_GROUP - 1) / ITEMS_PER_GROUP;
    if (MODE == 0) {
      control.candidate_start[o] = start;
      control.candidate_args[o * 3 + 0] = groups;
      control.candidate_args[o * 3 + 1] = 1;
      control.candidate_args[o * 3 + 2] = 1;
    } else {
      control.oriented_start[o] = start;
      control.oriented_args[o * 3 + 0] = groups;
      control.oriented_args[o * 3 + 1] = 1;
      control.oriented_args[o * 3 + 2] = 1;
    }
    start += n;
  }
}
