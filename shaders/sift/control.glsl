// The SIFT control block: counts, segment starts and indirect-dispatch arguments that the
// kernels share on the device, so no count travels to the host until the end.
#ifndef JAGUAR_SIFT_CONTROL_GLSL
#define JAGUAR_SIFT_CONTROL_GLSL

#define SIFT_MAX_OCTAVES 16

// Keypoints are appended per octave, one octave's dispatch after the other, so each
// octave's keypoints form one contiguous segment: start[o] = sum of count[p < o].
struct SiftControl {
  uint candidate_total;   // extrema that passed refinement (all octaves)
  uint oriented_total;    // keypoints with an orientation (one extremum may give several)
  uint pad0, pad1;
  uint candidate_count[SIFT_MAX_OCTAVES];
  uint oriented_count[SIFT_MAX_OCTAVES];
  uint candidate_start[SIFT_MAX_OCTAVES];
  uint oriented_start[SIFT_MAX_OCTAVES];
  uint candidate_args[SIFT_MAX_OCTAVES * 3];  // VkDispatchIndirectCommand per octave
  uint oriented_args[SIFT_MAX_OCTAVES * 3];
};

#endif
