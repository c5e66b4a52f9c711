// The octave table of the SIFT kernels after the pyramid (VulkanSift's octave table): each
// octave's size, and where its levels lie in the level binding, so that one dispatch serves
// several octaves. On CPU drivers every dispatch with work costs tens of microseconds of
// thread hand-offs, and seven octaves made seven dispatches of each stage.
//
// The including shader declares push constants `segment` (the slot of the lists' per-octave
// counts that it reads and appends to: the octave itself where each octave has its own
// dispatch, 0 where one dispatch serves them all) and `base0` (the level_base of the
// dispatch's first octave, where its level binding starts), defines OCTAVES_BINDING,
// includes this before sift/levels.glsl, and calls useOctave() with each item's octave
// before it reads a level.
#ifndef JAGUAR_SIFT_OCTAVES_GLSL
#define JAGUAR_SIFT_OCTAVES_GLSL

// Row o: texel 2o = (width, height, pitch, 0), texel 2o + 1 = (level_base: 4-byte texels
// from the start of the octave's buffer to its level 0, level_texels: 4-byte texels from one
// level to the next, seen_word: refinement's first word of the octave's seen bits, 0). A texel buffer of
// uvec4 (Access::Texels4): the octave differs per lane, and a storage-buffer load at an index
// that is not a constant or a push constant runs lane by lane on CPU drivers, a gather here.
layout(binding = OCTAVES_BINDING) uniform usamplerBuffer octave_table;

// The octave being processed (useOctave), as sift/levels.glsl and the kernels read it.
int width, height, pitch, octave;
uint level_base, level_texels, seen_word;

// Makes octave o the current one; texel_bytes: of the level binding's texels (4 or 16).
void useOctave(int o, uint texel_bytes) {
  const uvec4 size = texelFetch(octave_table, 2 * o), place = texelFetch(octave_table, 2 * o + 1);
  octave = o;
  width = int(size.x);
  height = int(size.y);
  pitch = int(size.z);
  level_base = (place.x - base0) * 4u / texel_bytes;  // relative to the binding
  level_texels = place.y * 4u / texel_bytes;
  seen_word = place.z;
}

#endif
