// Gaussian layers 1..3 of an octave for the keypoint kernels (orientation, descriptor), 16-bit
// fixed point, two pixels per uint. With ONE_RANGE, binding 0 spans all three and a layer is an
// offset into it (push constant layer_words: uints from one layer to the next): CPU drivers run
// every side of a branch, so choosing among three bindings per pixel cost three loads. Without
// it (layers too large for one binding), bindings 0..2 hold one layer each.
// The including shader declares its push constants (with layer_words) first.
#ifndef JAGUAR_SIFT_LAYERS_GLSL
#define JAGUAR_SIFT_LAYERS_GLSL

#include "sift/fixed16.glsl"

layout(constant_id = 3) const bool ONE_RANGE = true;
layout(std430, binding = 0) readonly buffer G1 { uint g1[]; };
layout(std430, binding = 1) readonly buffer G2 { uint g2[]; };
layout(std430, binding = 2) readonly buffer G3 { uint g3[]; };

// Pixel i (row-major, pitch included) of Gaussian layer `layer` (1..3).
float gauss(int layer, int i) {
  if (ONE_RANGE) return pixel16(g1[uint(layer - 1) * layer_words + uint(i >> 1)], i);
  if (layer == 1) return pixel16(g1[i >> 1], i);
  if (layer == 2) return pixel16(g2[i >> 1], i);
  return pixel16(g3[i >> 1], i);
}

#endif
