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

// Invocations cover (line, segment) pairs, lines first (lineAndRow): rows and their segments of
// OUTPUTS pixels in the row pass, column chunks and their segments of OUTPUTS rows in the
// column pass, rows and their two ends in the end-segment variant. A dispatch may cover a
// subset of a line's segments: `segments` packs split | skip << 16, and segment indices
// y >= split mean segment y + skip (the row pass's interior and border dispatches).
int segment(int y) { return y + (y >= (segments & 0xffff) ? segments >> 16 : 0); }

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

// Chunk-aligned margin of the interior variant's windows: it reads whole chunks.
const int MARGIN4 = (RADIUS + CHUNK - 1) & ~(CHUNK - 1);

// The end-segment variant (EDGES): the first and the last EDGE_OUT pixels of each row (up to the
// pitch), from EDGE_PIXELS read in chunks at the row's start or up to its pitch. Both ends are
// computed inwards from the row's end pixel as r[m], m = 0, 1, ... (pixel m, or pixel width - 1 -
// m): BORDER_REFLECT_101 reflects r at 0 alike, so output m is w0 r[m] + sum_k wk (r[|m - k|] +
// r[m + k]), the other variants' sums (a pair's two terms commute exactly). The host guarantees
// width >= EDGE_NEED, so a row's other end is out of reach. Nothing here depends on the image's
// size: the last pixel sits pitch - width (0 .. 7) before the pitch, which a shift of r in
// three selects per pixel undoes, and three more move the outputs to the stores' places.
const int EDGE_SEGMENTS = 2;
const int EDGE_OUT = EDGE_SEGMENTS * OUTPUTS;
const int EDGE_NEED = EDGE_OUT + RADIUS;                             // r[0 .. EDGE_NEED - 1]
const int EDGE_PIXELS = (EDGE_NEED + 7 + CHUNK - 1) / CHUNK * CHUNK;  // the shift takes up to 7

// The row pass's outputs `o` (OUTPUTS of them from pixel `first` of the row at `row`), stored.
void storeOutputs(int row, int first, float o[OUTPUTS]);

void rowEnds(int y, bool left) {
  const int row = y * pitch;
  const int q0 = (row + (left ? 0 : pitch - EDGE_PIXELS)) / CHUNK;
  float px[EDGE_PIXELS];
  [[unroll]] for (int q = 0; q < EDGE_PIXELS / CHUNK; ++q) {
    vec4 v[2];
    loadChunk(q0 + q, v);
    [[unroll]] for (int c = 0; c < CHUNK; ++c) px[CHUNK * q + c] = v[c >> 2][c & 3];
  }
  // r[m]: pixel m, or pixel pitch - 1 - pad - m, pad = pitch - width.
  const int pad = left ? 0 : pitch - width;
  float r[EDGE_PIXELS];
  [[unroll]] for (int j = 0; j < EDGE_PIXELS; ++j) r[j] = left ? px[j] : px[EDGE_PIXELS - 1 - j];
  const bool p4 = (pad & 4) != 0, p2 = (pad & 2) != 0, p1 = (pad & 1) != 0;
  [[unroll]] for (int j = 0; j + 4 < EDGE_PIXELS; ++j) r[j] = p4 ? r[j + 4] : r[j];
  [[unroll]] for (int j = 0; j + 2 < EDGE_PIXELS; ++j) r[j] = p2 ? r[j + 2] : r[j];
  [[unroll]] for (int j = 0; j + 1 < EDGE_PIXELS; ++j) r[j] = p1 ? r[j + 1] : r[j];
  float o[EDGE_OUT];
  [[unroll]] for (int m = 0; m < EDGE_OUT; ++m) {
    float sum = weights[0] * r[m];
    [[unroll]] for (int k = 1; k <= RADIUS; ++k) sum += weights[k] * (r[abs(m - k)] + r[m + k]);
    o[m] = sum;
  }
  // The right end's pixel x = pitch - EDGE_OUT + i is output m = EDGE_OUT - 1 - pad - i; past the
  // row (m < 0, the pitch's padding) the reflected window gives output -m's value. a[n] is
  // output n - 7, b[i] = a[i + 7 - pad] pixel x's.
  float b[EDGE_OUT + 7];
  [[unroll]] for (int n = 0; n < EDGE_OUT + 7; ++n) b[n] = o[abs(n - 7)];
  const int shift = 7 - pad;
  const bool s4 = (shift & 4) != 0, s2 = (shift & 2) != 0, s1 = (shift & 1) != 0;
  [[unroll]] for (int n = 0; n + 4 < EDGE_OUT + 7; ++n) b[n] = s4 ? b[n + 4] : b[n];
  [[unroll]] for (int n = 0; n + 2 < EDGE_OUT + 7; ++n) b[n] = s2 ? b[n + 2] : b[n];
  [[unroll]] for (int n = 0; n + 1 < EDGE_OUT + 7; ++n) b[n] = s1 ? b[n + 1] : b[n];
  [[unroll]] for (int t = 0; t < EDGE_SEGMENTS; ++t) {
    float seg[OUTPUTS];
    [[unroll]] for (int i = 0; i < OUTPUTS; ++i)
      seg[i] = left ? o[t * OUTPUTS + i] : b[EDGE_OUT - 1 - t * OUTPUTS - i];
    storeOutputs(row, left ? t * OUTPUTS : pitch - EDGE_OUT + t * OUTPUTS, seg);
  }
}

// The window of segment `first` (OUTPUTS pixels of the row starting at `row`) -> the row pass's
// outputs there.
void rowOutputs(int row, int first, float window[WINDOW]);

void horizontalPass() {
  const ivec2 item = lineAndRow(height);
  const int y = item.x;
  if (EDGES) {
    // Segment 0 is each row's start, 1 its end; one path for both (CPU drivers run both sides
    // of a branch), a select per pixel.
    if (item.y < 2) rowEnds(y, item.y == 0);
    return;
  }
  const int first = segment(item.y) * OUTPUTS;
  // The interior variant's segments end MARGIN4 before the row's end (the host's split).
  if (first >= width || (INTERIOR && first + OUTPUTS + MARGIN4 > width)) return;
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
  float o[OUTPUTS];
  [[unroll]] for (int j = 0; j < OUTPUTS; ++j) {
    float sum = weights[0] * window[j + RADIUS];
    [[unroll]] for (int k = 1; k <= RADIUS; ++k) sum += weights[k] * (window[j + RADIUS - k] + window[j + RADIUS + k]);
    o[j] = sum;
  }
  storeOutputs(row, first, o);
}

void storeOutputs(int row, int first, float o[OUTPUTS]) {
  // Stores of 8 pixels where OUTPUTS allows (each store is a loop over lanes on CPU drivers).
  const int STEP = OUTPUTS % 8 == 0 ? 8 : 4;
  [[unroll]] for (int j = 0; j < OUTPUTS; j += STEP) {
    // The row's padding absorbs the overhang. (A guard, not a continue or break: on CPU
    // drivers a jump out of an unrolled loop costs more than the sums past the end.)
    if (first + j < pitch) {
      if (STEP == 8)
        STORE8((row + first + j) >> 3, vec4(o[j], o[j + 1], o[j + 2], o[j + 3]),
               vec4(o[j + 4], o[j + 5], o[j + 6], o[j + 7]));
      else
        STORE4((row + first + j) >> 2, vec4(o[j], o[j + 1], o[j + 2], o[j + 3]));
    }
  }
}

void verticalPass() {
  // Invocation (x, s): columns CHUNK x .. CHUNK x + CHUNK - 1, as one vec4 or two per row, of
  // the segment s of rows.
  const ivec2 item = lineAndRow((width + CHUNK - 1) / CHUNK);
  const int group = item.x;
  const int first = segment(item.y) * OUTPUTS;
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
