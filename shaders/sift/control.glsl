// The SIFT control block: counts, segment starts and indirect-dispatch arguments that the
// kernels share on the device, so no count travels to the host until the end.
#ifndef JAGUAR_SIFT_CONTROL_GLSL
#define JAGUAR_SIFT_CONTROL_GLSL

#define SIFT_MAX_OCTAVES 16

// A list filled by appending, octave after octave (each octave's dispatch after the last),
// so each octave's items form one contiguous segment: start[o] = sum of count[p < o].
struct SiftList {
  uint total;  // items appended, including any past the capacity (counted, not stored)
  uint pad0, pad1, pad2;
  uint count[SIFT_MAX_OCTAVES];
  uint start[SIFT_MAX_OCTAVES];
  uint args[SIFT_MAX_OCTAVES * 3];  // VkDispatchIndirectCommand per octave
};

#define SIFT_DETECTED 0   // pixels that passed the 26-neighbour test
#define SIFT_REFINED 1    // extrema that passed refinement, contrast and edge tests
#define SIFT_ORIENTED 2   // keypoints with an orientation (one extremum may give several)
#define SIFT_SELECTED 3   // the strongest max_features of them (with ties), to describe

struct SiftControl {
  SiftList lists[4];
};

#endif
