// The body of gaussian_blur.comp (float storage) and gaussian_blur16.comp (16-bit fixed
// point): the including file declares bindings 0 (source texels) and 1 (destination), the
// specialization constants, the push constants, and
//   float LOAD1(int i)            -> pixel i of the source
//   vec4 LOAD4(int i)             -> pixels 4i .. 4i+3 of the source
//   optionally, with HAS_LOAD8 defined:
//   void LOAD8(int i, out vec4 a, out vec4 b) -> pixels 8i .. 8i+3 and 8i+4 .. 8i+7
//   void STORE4(int i, vec4 v)    -> stores v as pixels 4i .. 4i+3
//   void STORE8(int i, vec4 a, vec4 b) -> stores a, b as pixels 8i .. 8i+7
#ifndef JAGUAR_GAUSSIAN_BLUR_GLSL
#define JAGUAR_GAUSSIAN_BLUR_GLSL
#extension GL_EXT_control_flow_attributes : require  // [[unroll]]: the windows stay in registers

#include "image/reflect.glsl"

const int WINDOW = OUTPUTS + 2 * RADIUS;

// The segment of OUTPUTS pixels (rows) or rows (columns) this invocation computes. A dispatch
// may cover a subset of a line's segments: `segments` packs split | skip << 16, and workgroup
// rows y >= split compute segment y + skip (the row pass's interior and border dispatches).
int segment() {
  const int y = int(gl_GlobalInvocationID.y);
  return y + (y >= (segments & 0xffff) ? segments >> 16 : 0);
}

// Pixels are read in chunks of CHUNK: octets (LOAD8, half the fetches) where the including file
// defines LOAD8 (HAS_LOAD8) and OCTETS asks for them (the host does where the row segments
// hold whole octets: OUTPUTS a multiple of 8), else quads (LOAD4). The host binds the source as texels of a chunk each for every variant but the
// row border's.
#ifdef HAS_LOAD8
const int CHUNK = 4 + 4 * OCTETS;
#else
const int CHUNK = 4;
#endif
void loadChunk(int i, out vec4 v[2]) {
#ifdef HAS_LOAD8
  if (CHUNK == 8) {
    LOAD8(i, v[0], v[1]);
    return;
  }
#endif
  v[0] = LOAD4(i);
  v[1] = vec4(0.0);
}

// Chunk-aligned margin of the interior and end-segment variants' windows: they read whole chunks.
const int MARGIN4 = (RADIUS + CHUNK - 1) & ~(CHUNK - 1);

// The end-segment variant (EDGE_PAD >= 0): EDGE_SEGMENTS segments at each end of a row, read
// in chunks (their pixels and a margin) from a chunk-aligned start.
const int EDGE_QUADS = (EDGE_SEGMENTS * OUTPUTS + MARGIN4) / CHUNK;

// Window entry k of the row's segment t (pixels t OUTPUTS ..) as an index into the quads read
// from pixel 0: pixel k - RADIUS + t OUTPUTS, reflected at 0 (the host guarantees width >=
// EDGE_SEGMENTS OUTPUTS + RADIUS, so the row's other end is out of reach).
int leftEdgeIndex(int t, int k) { return abs(t * OUTPUTS + k - RADIUS); }
// Window entry k of the segment t from the row's end (t = 0: pixels pitch - OUTPUTS .. pitch -
// 1) as an index into the quads read from pixel pitch - EDGE_SEGMENTS OUTPUTS - MARGIN4: pixel
// x = pitch - (t + 1) OUTPUTS - RADIUS + k, reflected at width - 1 = pitch - EDGE_PAD - 1
// (2 (width - 1) - x where x >= width). Constants given t, k and the specialization constants.
int rightEdgeIndex(int t, int k) {
  const int from_end = (t + 1) * OUTPUTS + RADIUS - k;  // pitch - x
  const int skip = EDGE_SEGMENTS * OUTPUTS + MARGIN4;    // pitch - the first pixel read
  return from_end > EDGE_PAD ? skip - from_end : skip - 2 * EDGE_PAD - 2 + from_end;
}

// The window of segment `first` (OUTPUTS pixels of the row starting at `row`) -> the row pass's
// outputs there.
void rowOutputs(int row, int first, float window[WINDOW]);

void horizontalPass() {
  const int y = int(gl_GlobalInvocationID.x);
  if (EDGE_PAD >= 0) {
    // Workgroup row 0 computes each row's first EDGE_SEGMENTS segments, row 1 its last ones;
    // one path for both (CPU drivers run both sides of a branch), a select per window entry.
    const bool left = gl_GlobalInvocationID.y == 0;
    if (y >= height) return;
    const int row = y * pitch;
    const int q0 = (row + (left ? 0 : pitch - EDGE_SEGMENTS * OUTPUTS - MARGIN4)) / CHUNK;
    float px[CHUNK * EDGE_QUADS];
    [[unroll]] for (int q = 0; q < EDGE_QUADS; ++q) {
      vec4 v[2];
      loadChunk(q0 + q, v);
      [[unroll]] for (int c = 0; c < CHUNK; ++c) px[CHUNK * q + c] = v[c >> 2][c & 3];
    }
    [[unroll]] for (int t = 0; t < EDGE_SEGMENTS; ++t) {
      float window[WINDOW];
      [[unroll]] for (int k = 0; k < WINDOW; ++k) window[k] = left ? px[leftEdgeIndex(t, k)] : px[rightEdgeIndex(t, k)];
      rowOutputs(row, left ? t * OUTPUTS : pitch - (t + 1) * OUTPUTS, window);
    }
    return;
  }
  const int first = segment() * OUTPUTS;
  if (y >= height || first >= width) return;
  const int row = y * pitch;
  float window[WINDOW];
  if (INTERIOR) {
    // MARGIN4 <= first and first + OUTPUTS + MARGIN4 <= width (the host dispatches only such
    // segments here): no reflection, and the window comes in chunks, a quarter or an eighth of
    // the fetches.
    const int q0 = (row + first - MARGIN4) / CHUNK;
    [[unroll]] for (int q = 0; q < (OUTPUTS + 2 * MARGIN4) / CHUNK; ++q) {
      vec4 v[2];
      loadChunk(q0 + q, v);
      [[unroll]] for (int c = 0; c < CHUNK; ++c) {
        const int k = CHUNK * q + c - (MARGIN4 - RADIUS);
        if (k >= 0 && k < WINDOW) window[k] = v[c >> 2][c & 3];
      }
    }
  } else {
    [[unroll]] for (int k = 0; k < WINDOW; ++k) window[k] = LOAD1(row + reflect101(first - RADIUS + k, width));
  }
  rowOutputs(row, first, window);
}

void rowOutputs(int row, int first, float window[WINDOW]) {
  // Stores of 8 pixels where OUTPUTS allows (each store is a loop over lanes on CPU drivers).
  const int STEP = OUTPUTS % 8 == 0 ? 8 : 4;
  [[unroll]] for (int j = 0; j < OUTPUTS; j += STEP) {
    vec4 out8[2];
    [[unroll]] for (int c = 0; c < STEP; ++c) {
      float sum = weights[0] * window[j + c + RADIUS];
      [[unroll]] for (int k = 1; k <= RADIUS; ++k) sum += weights[k] * (window[j + c + RADIUS - k] + window[j + c + RADIUS + k]);
      out8[c >> 2][c & 3] = sum;
    }
    // The row's padding absorbs the overhang. (A guard, not a continue or break: on CPU
    // drivers a jump out of an unrolled loop costs more than the sums past the end.)
    if (first + j < pitch) {
      if (STEP == 8)
        STORE8((row + first + j) >> 3, out8[0], out8[1]);
      else
        STORE4((row + first + j) >> 2, out8[0]);
    }
  }
}

void verticalPass() {
  // Invocation x: columns CHUNK x .. CHUNK x + CHUNK - 1, as one vec4 or two per row.
  const int group = int(gl_GlobalInvocationID.x);
  const int first = segment() * OUTPUTS;
  if (group * CHUNK >= width || first >= height) return;
  const int cpitch = pitch / CHUNK;
  vec4 window[CHUNK / 4][WINDOW];
  // One path for interior and border rows: CPU drivers would run both sides of a test.
  [[unroll]] for (int k = 0; k < WINDOW; ++k) {
    vec4 v[2];
    loadChunk(reflect101(first - RADIUS + k, height) * cpitch + group, v);
    [[unroll]] for (int h = 0; h < CHUNK / 4; ++h) window[h][k] = v[h];
  }
  [[unroll]] for (int j = 0; j < OUTPUTS; ++j) {
    vec4 sum[2];
    [[unroll]] for (int h = 0; h < CHUNK / 4; ++h) {
      sum[h] = weights[0] * window[h][j + RADIUS];
      [[unroll]] for (int k = 1; k <= RADIUS; ++k) sum[h] += weights[k] * (window[h][j + RADIUS - k] + window[h][j + RADIUS + k]);
    }
    if (first + j < height) {  // a guard, as in the horizontal pass
      if (CHUNK == 8)
        STORE8((first + j) * cpitch + group, sum[0], sum[1]);
      else
        STORE4((first + j) * cpitch + group, sum[0]);
    }
  }
}

void main() {
  if (HORIZONTAL)
    horizontalPass();
  else
    verticalPass();
}

#endif
