// Gaussian layers 1..3 of an octave for the keypoint kernels (orientation, descriptor), 16-bit
// fixed point, two pixels per uint. With ONE_RANGE, binding 0 spans all three and a layer is an
// offset into it (push constant layer_words: uints from one layer to the next): CPU drivers run
// every side of a branch, so choosing among three bindings per pixel cost three loads. Without
// it (layers too large for one binding), bindings 0..2 hold one layer each. All are texel
// buffers (Access::Texels): one vector gather per read on lavapipe.
// The including shader declares its push constants (with layer_words) first.
#ifndef JAGUAR_SIFT_LAYERS_GLSL
#define JAGUAR_SIFT_LAYERS_GLSL

#include "sift/fixed16.glsl"

layout(constant_id = 3) const bool ONE_RANGE = true;
layout(binding = 0) uniform usamplerBuffer g1;
layout(binding = 1) uniform usamplerBuffer g2;
layout(binding = 2) uniform usamplerBuffer g3;

// Pixel i (row-major, pitch included) of Gaussian layer `layer` (1..3).
float gauss(int layer, int i) {
  if (ONE_RANGE) return pixel16(texelFetch(g1, int(uint(layer - 1) * layer_words) + (i >> 1)).x, i);
  if (layer == 1) return pixel16(texelFetch(g1, i >> 1).x, i);
  if (layer == 2) return pixel16(texelFetch(g2, i >> 1).x, i);
  return pixel16(texelFetch(g3, i >> 1).x, i);
}

#endif
