#version 450
// Batched RANSAC scoring (pipeline/homography_ransac.hpp): invocation i is hypothesis
// i % hypotheses of set i / hypotheses. It draws 4 pairs of its set, fits the homography
// through them, counts the set's pairs it maps within the threshold and raises best[set] to
// that count. Operation for operation the CPU's scoreHypothesis (pipeline/homography_ransac.cpp):
// no division, and `precise` keeps every product and sum rounded on its own (no fused
// multiply-add), so both give the same counts.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(std430, binding = 0) readonly buffer Pairs { vec4 pairs[]; };  // from.xy, to.xy
layout(std430, binding = 1) readonly buffer Sets { uint offsets[]; };  // sets + 1
layout(std430, binding = 2) buffer Best { uint best[]; };              // per set
layout(push_constant) uniform Params {
  uint sets;
  uint hypotheses;
  uint seed;
  uint min_pairs;
  float threshold2;  // squared, in the scaled coordinates
};

const float kScale = 1.0 / 1024.0;
const int kDrawAttempts = 16;

uint mixBits(uint x) {
  x ^= x >> 16;
  x *= 0x7feb352du;
  x ^= x >> 15;
  x *= 0x846ca68bu;
  x ^= x >> 16;
  return x;
}

float cross3(vec2 a, vec2 b, vec2 c) {
  precise float ux = b.x - a.x, uy = b.y - a.y, vx = c.x - a.x, vy = c.y - a.y;
  precise float p = ux * vy;
  precise float q = uy * vx;
  precise float r = p - q;
  return r;
}

// Row-major 3x3 in float[9]: Heckbert's square-to-quad times its denominator.
void squareToQuad(vec2 p0, vec2 p1, vec2 p2, vec2 p3, out float m[9]) {
  precise float dx1 = p1.x - p2.x, dx2 = p3.x - p2.x, dx3 = p0.x - p1.x + p2.x - p3.x;
  precise float dy1 = p1.y - p2.y, dy2 = p3.y - p2.y, dy3 = p0.y - p1.y + p2.y - p3.y;
  precise float den = dx1 * dy2 - dx2 * dy1;
  precise float g = dx3 * dy2 - dx2 * dy3;
  precise float h = dx1 * dy3 - dx3 * dy1;
  precise float m0 = (p1.x - p0.x) * den + g * p1.x, m1 = (p3.x - p0.x) * den + h * p3.x, m2 = p0.x * den;
  precise float m3 = (p1.y - p0.y) * den + g * p1.y, m4 = (p3.y - p0.y) * den + h * p3.y, m5 = p0.y * den;
  m[0] = m0; m[1] = m1; m[2] = m2;
  m[3] = m3; m[4] = m4; m[5] = m5;
  m[6] = g;  m[7] = h;  m[8] = den;
}

void main() {
  const uint i = flatInvocationIndex();
  if (i >= sets * hypotheses) return;
  const uint s = i / hypotheses, h = i - s * hypotheses;
  const uint first = offsets[s], n = offsets[s + 1] - first;
  if (n < max(min_pairs, 4u)) return;

  uint state = mixBits(seed ^ mixBits(s * 0x9E3779B1u + mixBits(h)));
  uint pick[4];
  for (int k = 0; k < 4; ++k) {
    bool found = false;
    for (int attempt = 0; attempt < kDrawAttempts && !found; ++attempt) {
      state = mixBits(state + 0x6D2B79F5u);
      const uint c = state % n;
      found = true;
      for (int j = 0; j < k; ++j) found = found && pick[j] != c;
      if (found) pick[k] = c;
    }
    if (!found) return;
  }
  const vec4 origin = pairs[first + pick[0]];
  vec2 a[4], b[4];
  for (int k = 0; k < 4; ++k) {
    const vec4 p = pairs[first + pick[k]];
    precise vec2 pa = (p.xy - origin.xy) * kScale;
    precise vec2 pb = (p.zw - origin.zw) * kScale;
    a[k] = pa;
    b[k] = pb;
  }
  const ivec3 triangles[4] = ivec3[4](ivec3(0, 1, 2), ivec3(0, 1, 3), ivec3(0, 2, 3), ivec3(1, 2, 3));
  for (int t = 0; t < 4; ++t) {
    const ivec3 v = triangles[t];
    precise float ca = cross3(a[v.x], a[v.y], a[v.z]);
    precise float cb = cross3(b[v.x], b[v.y], b[v.z]);
    precise float both = ca * cb;
    if (!(both > 0.0)) return;
  }
  float ma[9], mb[9];
  squareToQuad(a[0], a[1], a[2], a[3], ma);
  squareToQuad(b[0], b[1], b[2], b[3], mb);
  float adj[9];
  {
    precise float j0 = ma[4] * ma[8] - ma[5] * ma[7], j1 = ma[2] * ma[7] - ma[1] * ma[8],
                  j2 = ma[1] * ma[5] - ma[2] * ma[4];
    precise float j3 = ma[5] * ma[6] - ma[3] * ma[8], j4 = ma[0] * ma[8] - ma[2] * ma[6],
                  j5 = ma[2] * ma[3] - ma[0] * ma[5];
    precise float j6 = ma[3] * ma[7] - ma[4] * ma[6], j7 = ma[1] * ma[6] - ma[0] * ma[7],
                  j8 = ma[0] * ma[4] - ma[1] * ma[3];
    adj[0] = j0; adj[1] = j1; adj[2] = j2;
    adj[3] = j3; adj[4] = j4; adj[5] = j5;
    adj[6] = j6; adj[7] = j7; adj[8] = j8;
  }
  float H[9];
  for (int r = 0; r < 3; ++r)
    for (int k = 0; k < 3; ++k) {
      precise float p0 = mb[r * 3 + 0] * adj[0 * 3 + k];
      precise float p1 = mb[r * 3 + 1] * adj[1 * 3 + k];
      precise float p2 = mb[r * 3 + 2] * adj[2 * 3 + k];
      precise float c = (p0 + p1) + p2;
      H[r * 3 + k] = c;
    }
  // The sample's first point maps to the origin with w = H[8]: positive in front of the camera.
  if (!(H[8] != 0.0)) return;
  if (H[8] < 0.0)
    for (int k = 0; k < 9; ++k) H[k] = -H[k];
  uint inliers = 0;
  for (uint j = first; j < first + n; ++j) {
    const vec4 p = pairs[j];
    precise float x = (p.x - origin.x) * kScale, y = (p.y - origin.y) * kScale;
    precise float tx = (p.z - origin.z) * kScale, ty = (p.w - origin.w) * kScale;
    precise float X = (H[0] * x + H[1] * y) + H[2];
    precise float Y = (H[3] * x + H[4] * y) + H[5];
    precise float W = (H[6] * x + H[7] * y) + H[8];
    precise float ex = X - tx * W, ey = Y - ty * W;
    precise float e2 = ex * ex + ey * ey;
    precise float limit = threshold2 * (W * W);
    inliers += W > 0.0 && e2 <= limit ? 1u : 0u;
  }
  atomicMax(best[s], inliers);
}
