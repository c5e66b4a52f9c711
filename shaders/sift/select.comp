#version 450
// Keeps the max_features strongest oriented keypoints, ties with the last one included, as
// cv::KeyPointsFilter::retainBest does, so that descriptors are computed for those alone.
// One workgroup (one subgroup on CPU devices, 256 invocations on GPUs): an exact radix select
// (4 passes of 8 bits) finds the bits of the max_features-th largest response (responses are
// positive floats, so their bits order like the values); then each octave's keypoints at or
// above it are copied, octave after octave, to the selected list. It also does
// sift/dispatch_args.comp's work for the lists it reads and writes (the oriented list's
// segment starts, the selected list's starts and the descriptors' indirect arguments, one
// workgroup per keypoint): two dispatches fewer.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "sift/sift_common.glsl"
#include "sift/control.glsl"

layout(std430, binding = 0) readonly buffer Oriented { SiftKeypoint oriented[]; };
layout(std430, binding = 1) writeonly buffer Selected { SiftKeypoint selected[]; };
layout(std430, binding = 2) buffer Control { SiftControl control; };
layout(push_constant) uniform Params {
  uint octaves;
  uint capacity;
  uint max_features;  // 0 keeps all
};

const uint GROUP = gl_WorkGroupSize.x;  // CPU devices: one subgroup, whose barriers cost nothing
shared uint histogram[256];
shared uint s_prefix, s_mask, s_remaining, s_count, s_base;

void main() {
  const uint lid = gl_LocalInvocationID.x;
  const uint n = min(control.lists[SIFT_ORIENTED].total, capacity);
  uint threshold = 0u;
  if (max_features > 0u && n > max_features) {
    if (lid == 0u) {
      s_prefix = 0u;
      s_mask = 0u;
      s_remaining = max_features;
    }
    barrier();
    for (int shift = 24; shift >= 0; shift -= 8) {
      for (uint b = lid; b < 256u; b += GROUP) histogram[b] = 0u;
      barrier();
      const uint prefix = s_prefix, mask = s_mask;
      for (uint i = lid; i < n; i += GROUP) {
        const uint bits = floatBitsToUint(oriented[i].response);
        if ((bits & mask) == prefix) atomicAdd(histogram[(bits >> uint(shift)) & 255u], 1u);
      }
      barrier();
      if (lid == 0u) {
        uint remaining = s_remaining;
        int digit = 255;
        for (; digit > 0; --digit) {
          if (histogram[digit] >= remaining) break;
          remaining -= histogram[digit];
        }
        s_prefix = prefix | (uint(digit) << uint(shift));
        s_mask = mask | (255u << uint(shift));
        s_remaining = remaining;
      }
      barrier();
    }
    threshold = s_prefix;
  }

  if (lid == 0u) s_base = 0u;
  barrier();
  uint start = 0u;  // of segment o of the oriented list
  for (uint o = 0u; o < octaves; ++o) {
    if (lid == 0u) s_count = 0u;
    barrier();
    if (o > 0u) start += control.lists[SIFT_ORIENTED].count[o - 1u];
    const uint end = min(start + control.lists[SIFT_ORIENTED].count[o], n);
    const uint base = s_base;
    for (uint i = start + lid; i < end; i += GROUP) {
      const SiftKeypoint k = oriented[i];
      if (floatBitsToUint(k.response) >= threshold) selected[base + atomicAdd(s_count, 1u)] = k;
    }
    barrier();
    if (lid == 0u) {
      control.lists[SIFT_ORIENTED].start[o] = start;
      control.lists[SIFT_SELECTED].count[o] = s_count;
      control.lists[SIFT_SELECTED].start[o] = base;
      control.lists[SIFT_SELECTED].args[o * 3u + 0u] = s_count;  // within the capacity: at most n in all
      control.lists[SIFT_SELECTED].args[o * 3u + 1u] = 1u;
      control.lists[SIFT_SELECTED].args[o * 3u + 2u] = 1u;
      s_base += s_count;
    }
    barrier();
  }
  if (lid == 0u) {
    control.lists[SIFT_SELECTED].total = s_base;
    for (uint o = octaves; o < SIFT_MAX_OCTAVES; ++o) {
      control.lists[SIFT_SELECTED].start[o] = s_base;
      control.lists[SIFT_SELECTED].args[o * 3u + 0u] = 0u;
      control.lists[SIFT_SELECTED].args[o * 3u + 1u] = 1u;
      control.lists[SIFT_SELECTED].args[o * 3u + 2u] = 1u;
    }
  }
}
