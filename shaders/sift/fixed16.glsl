// 16-bit fixed-point pixels, as the SIFT pyramid stores its Gaussian levels: round(v * 256)
// in a uint16, two to a uint, four to a uvec2.
#ifndef JAGUAR_FIXED16_GLSL
#define JAGUAR_FIXED16_GLSL

const float FIXED16_SCALE = 256.0;

// The stored integers round(v * 256) as floats: for kernels whose arithmetic is linear (the
// blur), which then skip the scaling both ways, a multiply per input on CPU drivers.
vec4 unpack4Raw(uvec2 u) { return vec4(float(u.x & 0xffffu), float(u.x >> 16), float(u.y & 0xffffu), float(u.y >> 16)); }
// round-half-even(raw), clamped to 0 .. 65535, packed. Rounded by adding 2^23: a float in
// [2^23, 2^24) has unit steps, so the sum is rounded to even and its low mantissa bits are the
// integer. The same values as uint(roundEven(clamp(raw))), without a float-to-int conversion:
// CPU drivers store lane by lane and LLVM moves the conversion into that loop, one scalar
// conversion per pixel and lane.
uvec2 pack4Raw(vec4 raw) {
  const uvec4 q = floatBitsToUint(clamp(raw, 0.0, 65535.0) + 8388608.0) & 0xffffu;
  return uvec2(q.x | (q.y << 16), q.z | (q.w << 16));
}
float pixel16Raw(uint word, int i) { return float((word >> ((i & 1) * 16)) & 0xffffu); }

vec4 unpack4(uvec2 u) { return unpack4Raw(u) * (1.0 / FIXED16_SCALE); }
uvec2 pack4(vec4 v) { return pack4Raw(v * FIXED16_SCALE); }

// Pixels 0 and 2 of quad a, then of quad b: every second pixel, as the next octave's base
// takes them (the stored integers, moved).
uvec2 everySecond(uvec2 a, uvec2 b) { return uvec2((a.x & 0xffffu) | (a.y << 16), (b.x & 0xffffu) | (b.y << 16)); }

// Pixel i of an image stored as uints (two pixels each).
float pixel16(uint word, int i) { return pixel16Raw(word, i) * (1.0 / FIXED16_SCALE); }

#endif
