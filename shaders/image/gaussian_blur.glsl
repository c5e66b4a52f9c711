// The body of gaussian_blur.comp (float storage) and gaussian_blur16.comp (16-bit fixed
// point): the including file declares bindings 0-3, the specialization constants, the push
// constants, and
//   vec4 LOAD4(int i)             -> pixels 4i .. 4i+3 of the source
//   vec4 STORE4(int i, vec4 v)    -> stores v as pixels 4i .. 4i+3, returns the stored value
//   vec4 LOAD_PREV4(int i)        -> the same pixels of the previous level (WRITE_DOG)
#ifndef JAGUAR_GAUSSIAN_BLUR_GLSL
#define JAGUAR_GAUSSIAN_BLUR_GLSL


// BORDER_REFLECT_101 for any line length (periodic with period 2 (n - 1)).
int reflect101(int i, int n) {
  if (n == 1) return 0;
  const int period = 2 * (n - 1);
  const int m = ((i % period) + period) % period;
  return m < n ? m : period - m;
}

float at(int i) { return LOAD4(i >> 2)[i & 3]; }

const int WINDOW = OUTPUTS + 2 * RADIUS;

void horizontalPass() {
  const int y = int(gl_GlobalInvocationID.x);
  const int first = int(gl_GlobalInvocationID.y) * OUTPUTS;
  if (y >= height || first >= width) return;
  const int row = y * pitch;
  float window[WINDOW];
  // Interior segments load aligned vec4s: first is a multiple of 4, so the window starts
  // SKEW floats into its first vec4.
  const int SKEW = (4 - RADIUS % 4) % 4;
  const int VECS = (SKEW + WINDOW + 3) / 4;
  if (first - RADIUS - SKEW >= 0 && first - RADIUS - SKEW + 4 * VECS <= width) {
    const int v0 = (row + first - RADIUS - SKEW) >> 2;
    vec4 v[VECS];
    for (int k = 0; k < VECS; ++k) v[k] = LOAD4(v0 + k);
    for (int k = 0; k < WINDOW; ++k) window[k] = v[(k + SKEW) >> 2][(k + SKEW) & 3];
  } else {
    for (int k = 0; k < WINDOW; ++k) window[k] = at(row + reflect101(first - RADIUS + k, width));
  }
  for (int j = 0; j < OUTPUTS; j += 4) {
    vec4 out4;
    for (int c = 0; c < 4; ++c) {
      float sum = weights[0] * window[j + c + RADIUS];
      for (int k = 1; k <= RADIUS; ++k) sum += weights[k] * (window[j + c + RADIUS - k] + window[j + c + RADIUS + k]);
      out4[c] = sum;
    }
    if (first + j < pitch) STORE4((row + first + j) >> 2, out4);  // the row's padding absorbs the overhang
  }
}

void verticalPass() {
  const int group = int(gl_GlobalInvocationID.x);  // columns 4 group .. 4 group + 3
  const int first = int(gl_GlobalInvocationID.y) * OUTPUTS;
  if (group * 4 >= width || first >= height) return;
  const int vpitch = pitch >> 2;
  vec4 window[WINDOW];
  if (first - RADIUS >= 0 && first + OUTPUTS + RADIUS <= height) {
    for (int k = 0; k < WINDOW; ++k) window[k] = LOAD4((first - RADIUS + k) * vpitch + group);
  } else {
    for (int k = 0; k < WINDOW; ++k) window[k] = LOAD4(reflect101(first - RADIUS + k, height) * vpitch + group);
  }
  for (int j = 0; j < OUTPUTS; ++j) {
    if (first + j >= height) break;
    vec4 sum = weights[0] * window[j + RADIUS];
    for (int k = 1; k <= RADIUS; ++k) sum += weights[k] * (window[j + RADIUS - k] + window[j + RADIUS + k]);
    const int p = (first + j) * vpitch + group;
    const vec4 stored = STORE4(p, sum);
    if (WRITE_DOG) dog[p] = stored - LOAD_PREV4(p);
  }
}

void main() {
  if (HORIZONTAL)
    horizontalPass();
  else
    verticalPass();
}

#endif
