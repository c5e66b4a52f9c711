// 16-bit fixed-point pixels, as the SIFT pyramid stores its Gaussian levels: round(v * 256)
// in a uint16, two to a uint, four to a uvec2.
#ifndef JAGUAR_FIXED16_GLSL
#define JAGUAR_FIXED16_GLSL

const float FIXED16_SCALE = 256.0;

vec4 unpack4(uvec2 u) {
  return vec4(float(u.x & 0xffffu), float(u.x >> 16), float(u.y & 0xffffu), float(u.y >> 16)) *
         (1.0 / FIXED16_SCALE);
}

uvec2 pack4(vec4 v) {
  const uvec4 q = uvec4(clamp(roundEven(v * FIXED16_SCALE), 0.0, 65535.0));
  return uvec2(q.x | (q.y << 16), q.z | (q.w << 16));
}

// Pixel i of an image stored as uints (two pixels each).
float pixel16(uint word, int i) { return float((word >> ((i & 1) * 16)) & 0xffffu) * (1.0 / FIXED16_SCALE); }

#endif
