// A level's gradients along a row, two pixels a step, from a sliding window of its texels
// (Access::Texels: two 16-bit pixels each), for the orientation and descriptor kernels, which
// walk their patches row by row. OpenCV's differences at pixel (x, y):
//   gx = L(x + 1, y) - L(x - 1, y),  gy = L(x, y - 1) - L(x, y + 1).
// A step fetches 3 texels for two pixels where pixel by pixel took 8 (on CPU drivers a fetch
// is a call and a gather for all lanes). The values are those of level16() differences, bit
// for bit: both are exact multiples of 1/256.
//
// The caller includes sift/levels.glsl first (and declares width, height, pitch), keeps
// 1 <= y <= height - 2 and 1 <= x <= width - 2 for the first pixel of a step; the second may
// lie past the row's end, for the caller to ignore. Fetches are clamped to the level.
#ifndef JAGUAR_SIFT_ROW_GRADIENTS_GLSL
#define JAGUAR_SIFT_ROW_GRADIENTS_GLSL

struct RowGradients {
  int level;
  int t;      // texel holding pixel x - 1 of row y
  bool odd;   // x - 1 is the second pixel of texel t
  uint m0, m1, m2;  // row y: texels t .. t + 2
  uint u0, u1;      // row y - 1: texels t, t + 1 (shifted by one row)
  uint d0, d1;      // row y + 1
};

// Texels from one row to the next.
int rowGradientRow() { return pitch >> 1; }

// Texel t of the walk's level, clamped to the level's last texel.
uint rowGradientTexel(RowGradients g, int t) { return levelTexel(g.level, min(t, ((height * pitch) >> 1) - 1)); }

// Starts the walk at pixel (x, y) of level `level`.
RowGradients rowGradients(int level, int x, int y) {
  RowGradients g;
  g.level = level;
  const int p = y * pitch + x - 1, below = rowGradientRow();
  g.t = p >> 1;
  g.odd = (p & 1) != 0;
  g.m0 = rowGradientTexel(g, g.t);
  g.m1 = rowGradientTexel(g, g.t + 1);
  g.m2 = rowGradientTexel(g, g.t + 2);
  g.u0 = rowGradientTexel(g, g.t - below);
  g.u1 = rowGradientTexel(g, g.t - below + 1);
  g.d0 = rowGradientTexel(g, g.t + below);
  g.d1 = rowGradientTexel(g, g.t + below + 1);
  return g;
}

// The gradients (gx, gy) at x and x + 1, then the walk moves on to x + 2.
void nextGradients(inout RowGradients g, out vec2 first, out vec2 second) {
  const int P0 = int(g.m0 & 0xffffu), P1 = int(g.m0 >> 16), P2 = int(g.m1 & 0xffffu), P3 = int(g.m1 >> 16);
  const int P4 = int(g.m2 & 0xffffu);
  const int U1 = int(g.u0 >> 16), U2 = int(g.u1 & 0xffffu), U3 = int(g.u1 >> 16);
  const int D1 = int(g.d0 >> 16), D2 = int(g.d1 & 0xffffu), D3 = int(g.d1 >> 16);
  const float s = 1.0 / FIXED16_SCALE;
  // x - 1 is pixel 0 of the window, or pixel 1 when odd.
  first = g.odd ? vec2(float(P3 - P1), float(U2 - D2)) * s : vec2(float(P2 - P0), float(U1 - D1)) * s;
  second = g.odd ? vec2(float(P4 - P2), float(U3 - D3)) * s : vec2(float(P3 - P1), float(U2 - D2)) * s;
  g.t += 1;
  g.m0 = g.m1;
  g.m1 = g.m2;
  g.m2 = rowGradientTexel(g, g.t + 2);
  g.u0 = g.u1;
  g.u1 = rowGradientTexel(g, g.t - rowGradientRow() + 1);
  g.d0 = g.d1;
  g.d1 = rowGradientTexel(g, g.t + rowGradientRow() + 1);
}

// exp(k * x^2) along the same walk, two pixels a step, by products instead of an exp per
// pixel: exp(k (x + 1)^2) = exp(k x^2) exp(k (2x + 1)) and exp(k (x + 2)^2) = exp(k x^2)
// exp(k (4x + 4)), each ratio itself a product that grows by exp(4k) or exp(8k) a step.
// Relative error about 1e-7 per step: the 40 steps of the widest patch stay near 1e-6.
struct RowWeights {
  float e, q, r;  // exp(k x^2), exp(k (2x + 1)), exp(k (4x + 4)) at the step's first pixel
  float q_step, r_step;  // exp(4k), exp(8k)
};

RowWeights rowWeights(float k, int x) {
  RowWeights w;
  const float fx = float(x);
  w.e = exp(k * fx * fx);
  w.q = exp(k * (2.0 * fx + 1.0));
  w.r = exp(k * (4.0 * fx + 4.0));
  w.q_step = exp(4.0 * k);
  w.r_step = exp(8.0 * k);
  return w;
}

// exp(k x^2) and exp(k (x + 1)^2), then the walk moves on to x + 2.
void nextWeights(inout RowWeights w, out float first, out float second) {
  first = w.e;
  second = w.e * w.q;
  w.e *= w.r;
  w.q *= w.q_step;
  w.r *= w.r_step;
}

#endif
