// Gaussian levels 0 .. LAYERS + 2 of an octave (16-bit fixed point, two pixels per texel) for
// the SIFT kernels after the pyramid. DoG layer l is level l + 1 minus level l, computed where
// it is read (detect, refine): the difference of two stored levels is exact, the same float
// the pyramid used to store, and not storing it saved a float write and a load per pixel of
// every level's column pass. With ONE_RANGE, binding 0 spans all levels (of one octave or
// of several) and a level is an offset (level_texels from one level to the next, from the
// octave's level_base), so a level chosen per lane costs one read; without it (levels too
// large for one binding), bindings 0 .. 5 hold one level each.
// The including shader declares ONE_RANGE (a bool specialization constant) and level_base
// and level_texels first (sift/octaves.glsl, or detect.comp's push constants).
#ifndef JAGUAR_SIFT_LEVELS_GLSL
#define JAGUAR_SIFT_LEVELS_GLSL

#include "sift/fixed16.glsl"

layout(binding = 0) uniform usamplerBuffer g0;
layout(binding = 1) uniform usamplerBuffer g1;
layout(binding = 2) uniform usamplerBuffer g2;
layout(binding = 3) uniform usamplerBuffer g3;
layout(binding = 4) uniform usamplerBuffer g4;
layout(binding = 5) uniform usamplerBuffer g5;

// Texel t of Gaussian level `level` (level_texels counts texels of the view's format).
uvec4 levelFetch(int level, int t) {
  if (ONE_RANGE) return texelFetch(g0, int(level_base) + level * int(level_texels) + t);
  switch (level) {  // a constant after unrolling where the caller's level is
    case 0: return texelFetch(g0, t);
    case 1: return texelFetch(g1, t);
    case 2: return texelFetch(g2, t);
    case 3: return texelFetch(g3, t);
    case 4: return texelFetch(g4, t);
    default: return texelFetch(g5, t);
  }
}

// Texel t (pixels 2t and 2t + 1) of a level, the levels bound as Access::Texels.
uint levelTexel(int level, int t) { return levelFetch(level, t).x; }

// Texel pair t (pixels 4t .. 4t + 3) of a level, the levels bound as Access::Texels2: half
// the fetches where a kernel reads runs of four pixels.
uvec2 levelTexel2(int level, int t) { return levelFetch(level, t).xy; }

// Texel quadruple t (pixels 8t .. 8t + 7) of a level, the levels bound as Access::Texels4.
uvec4 levelTexel4(int level, int t) { return levelFetch(level, t); }

// Pixel i (row-major, pitch included) of a level, the levels bound as Access::Texels.
float level16(int level, int i) { return pixel16(levelTexel(level, i >> 1), i); }

// DoG layer `layer` at pixel i.
float dog(int layer, int i) { return level16(layer + 1, i) - level16(layer, i); }

#endif
