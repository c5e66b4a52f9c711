// SIFT descriptors of selected keypoints (OpenCV's calcSIFTDescriptor), of one octave or all: 4x4
// spatial x 8 orientation bins of Gaussian-weighted gradients, trilinear interpolation,
// clipped at 0.2, renormalised and scaled by 512 with saturation to 0..255 (integer values
// as OpenCV stores them, also in its float descriptors).
//
// One workgroup per keypoint, of exactly one subgroup: the lanes share the patch's rows and
// their histograms are summed across the lanes (laneSum). (One lane per keypoint left most lanes idle
// behind the largest patch of their group, and CPU drivers run masked lanes all the same.)
//
// The body of descriptor.comp and descriptor_paired.comp. With PAIRED_BINS (64-bit integers
// needed), a lane's histogram holds, per bin b, the sums of bin b and of bin b + 1 as two
// floats in one 64-bit word, so that a sample's two orientation shares are one update: four
// scattered updates per sample instead of eight. On CPU drivers an update at an index that
// differs per lane runs lane by lane: the eight cost about a third of the kernel, and the
// pairs save a tenth of it (lavapipe, 400x533).
#ifndef JAGUAR_SIFT_DESCRIPTOR_GLSL
#define JAGUAR_SIFT_DESCRIPTOR_GLSL
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_shuffle : require
#extension GL_EXT_control_flow_attributes : require  // [[unroll]]: a step's two samples
#include "common.glsl"
#include "sift/sift_common.glsl"
#include "sift/control.glsl"

layout(std430, binding = 6) readonly buffer Selected { SiftKeypoint selected[]; };
layout(std430, binding = 7) writeonly buffer Descriptors { float descriptors[]; };  // 128 per keypoint
layout(std430, binding = 8) readonly buffer Control { SiftControl control; };
layout(push_constant) uniform Params {
  int segment;      // the selected list's segment it describes
  uint capacity;
  uint base0;  // 4-byte texels from octave 0's level 0 to the level binding's start
};
#define OCTAVES_BINDING 9
#include "sift/octaves.glsl"

const int D = 4;                     // SIFT_DESCR_WIDTH
const int N = 8;                     // SIFT_DESCR_HIST_BINS
const float SCL_FCTR = 3.0;          // SIFT_DESCR_SCL_FCTR
const float MAG_THR = 0.2;           // SIFT_DESCR_MAG_THR
const float INT_DESCR_FCTR = 512.0;  // SIFT_INT_DESCR_FCTR
const int HIST = (D + 2) * (D + 2) * (N + 2);

layout(constant_id = 3) const bool ONE_RANGE = true;
#include "sift/levels.glsl"  // bindings 0 .. 5: the octave's Gaussian levels
#include "sift/row_gradients.glsl"

// Narrows [lo, hi] to the integers dx with a * dx in (below, above), the bounds widened by
// 1e-5 against rounding (the samples' own test, in floats, may take a point a few ulps
// outside; the bounds are a few units at most). Each column more than that is a sample a row
// that fails the test at the full cost of one: two more on each side, as this took before,
// were a tenth of the kernel on lavapipe (the same samples pass the test either way).
void columnRange(float a, float below, float above, inout int lo, inout int hi) {
  const float margin = 1e-5;
  below -= margin;
  above += margin;
  if (abs(a) < 1e-6) {
    if (!(below < 0.0 && 0.0 < above)) hi = lo - 1;  // no column satisfies it
    return;
  }
  float x0 = below / a, x1 = above / a;
  if (x0 > x1) {
    const float t = x0;
    x0 = x1;
    x1 = t;
  }
  lo = max(lo, int(floor(x0)) + 1);
  hi = min(hi, int(ceil(x1)) - 1);
}

// The sum over the subgroup's lanes, in every lane, by butterfly steps (lanes a power of two):
// on CPU drivers a shuffle by a constant lane pattern is one vector permute, where subgroupAdd
// was a loop over the lanes (this reduction of 128 sums was a twentieth of the kernel).
float laneSum(float v) {
  const uint lanes = gl_SubgroupSize;
  if (lanes > 1u) v += subgroupShuffleXor(v, 1u);
  if (lanes > 2u) v += subgroupShuffleXor(v, 2u);
  if (lanes > 4u) v += subgroupShuffleXor(v, 4u);
  if (lanes > 8u) v += subgroupShuffleXor(v, 8u);
  if (lanes > 16u) v += subgroupShuffleXor(v, 16u);
  if (lanes > 32u) v += subgroupShuffleXor(v, 32u);
  if (lanes > 64u) v += subgroupShuffleXor(v, 64u);
  return v;
}

#ifdef PAIRED_BINS
vec2 pairOf(uint64_t w) { return uintBitsToFloat(unpackUint2x32(w)); }
void addPair(inout uint64_t w, vec2 v) { w = packUint2x32(floatBitsToUint(pairOf(w) + v)); }
#endif

void main() {
  const uint i = gl_WorkGroupID.x;
  const int lane = int(gl_SubgroupInvocationID), lanes = int(gl_SubgroupSize);
  const uint index = control.lists[SIFT_SELECTED].start[segment] + i;
  if (i >= control.lists[SIFT_SELECTED].count[segment] || index >= capacity) return;
  const SiftKeypoint k = selected[index];
  useOctave(k.level_octave, 4u);

  // As calcDescriptors: the descriptor is computed at (360 - angle) on the keypoint's layer,
  // at its refined position rounded to the pixel.
  float ori = 360.0 - k.angle;
  if (abs(ori - 360.0) < 1.1920929e-07) ori = 0.0;
  const int px = cvRound(k.ox), py = cvRound(k.oy);
  const float scl = k.scale;
  float cos_t = cos(ori * (3.14159265358979323846 / 180.0));
  float sin_t = sin(ori * (3.14159265358979323846 / 180.0));
  const float bins_per_rad = float(N) / 360.0;
  const float exp_scale = -1.0 / (float(D * D) * 0.5);
  const float hist_width = SCL_FCTR * scl;
  int radius = cvRound(hist_width * 1.4142135623730951 * float(D + 1) * 0.5);
  radius = min(radius, int(sqrt(float(width) * float(width) + float(height) * float(height))));
  cos_t /= hist_width;
  sin_t /= hist_width;
  // The weight exp((c_rot^2 + r_rot^2) exp_scale), c_rot^2 + r_rot^2 = (dx^2 + dy^2) /
  // hist_width^2: the row's factor times the column's (RowWeights), not an exp per sample.
  const float weight_scale = exp_scale / (hist_width * hist_width);

#ifdef PAIRED_BINS
  uint64_t hist[HIST];  // bins b and b + 1 (bits 0..31 and 32..63)
  for (int h = 0; h < HIST; ++h) hist[h] = 0ul;
#else
  float hist[HIST];
  for (int h = 0; h < HIST; ++h) hist[h] = 0.0;
#endif
  for (int i = lane; i <= 2 * radius; i += lanes) {
    // Rows 0, -1, 1, -2, 2, ...: a lane walks one row at a time and the subgroup as long as its
    // longest, and rows dy and -dy are as long (the window is symmetric about the keypoint), so
    // each pass takes four lengths where eight consecutive rows spread over eight (about -5%
    // of the kernel on lavapipe).
    const int dy = (i & 1) != 0 ? -((i + 1) >> 1) : i >> 1;
    // Only about half of the square lies in the rotated window; visit, per row, the columns
    // where it can (plus a margin), and keep OpenCV's exact test below, so the same pixels
    // count. CPU drivers pay for skipped lanes anyway, so skipping iterations is what saves.
    int lo = -radius, hi = radius;
    // rbin, cbin in (-1, D) <=> r_rot, c_rot in (-(D + 1) / 2, (D + 1) / 2).
    const float half_window = (float(D) + 1.0) * 0.5;
    columnRange(sin_t, -half_window - float(dy) * cos_t, half_window - float(dy) * cos_t, lo, hi);
    columnRange(cos_t, -half_window + float(dy) * sin_t, half_window + float(dy) * sin_t, lo, hi);
    // OpenCV's image test (0 < r < height - 1, 0 < c < width - 1) on the row and its columns.
    const int r = py + dy;
    if (r <= 0 || r >= height - 1) continue;
    lo = max(lo, 1 - px);
    hi = min(hi, width - 2 - px);
    RowGradients walk = rowGradients(k.layer, px + lo, r);
    const float row_weight = exp(float(dy * dy) * weight_scale);
    RowWeights weights = rowWeights(weight_scale, lo);
    for (int x = lo; x <= hi; x += 2) {
      vec2 grad[2];
      nextGradients(walk, grad[0], grad[1]);
      float w[2];
      nextWeights(weights, w[0], w[1]);
      [[unroll]] for (int s = 0; s < 2; ++s) {
        const int dx = x + s;
        const float c_rot = float(dx) * cos_t - float(dy) * sin_t;
        const float r_rot = float(dx) * sin_t + float(dy) * cos_t;
        float rbin = r_rot + float(D / 2) - 0.5;
        float cbin = c_rot + float(D / 2) - 0.5;
        if (!(dx <= hi && rbin > -1.0 && rbin < float(D) && cbin > -1.0 && cbin < float(D))) continue;
        const float gx = grad[s].x, gy = grad[s].y;
        float obin = (fastAtan2Deg(gy, gx) - ori) * bins_per_rad;
        const float mag = sqrt(gx * gx + gy * gy) * (w[s] * row_weight);
        const int r0 = int(floor(rbin)), c0 = int(floor(cbin));
        int o0 = int(floor(obin));
        rbin -= float(r0);
        cbin -= float(c0);
        obin -= float(o0);
        if (o0 < 0) o0 += N;
        if (o0 >= N) o0 -= N;
        const float v_r1 = mag * rbin, v_r0 = mag - v_r1;
        const float v_rc11 = v_r1 * cbin, v_rc10 = v_r1 - v_rc11;
        const float v_rc01 = v_r0 * cbin, v_rc00 = v_r0 - v_rc01;
        const float v_rco111 = v_rc11 * obin, v_rco110 = v_rc11 - v_rco111;
        const float v_rco101 = v_rc10 * obin, v_rco100 = v_rc10 - v_rco101;
        const float v_rco011 = v_rc01 * obin, v_rco010 = v_rc01 - v_rco011;
        const float v_rco001 = v_rc00 * obin, v_rco000 = v_rc00 - v_rco001;
        const int idx = ((r0 + 1) * (D + 2) + c0 + 1) * (N + 2) + o0;
#ifdef PAIRED_BINS
        addPair(hist[idx], vec2(v_rco000, v_rco001));
        addPair(hist[idx + (N + 2)], vec2(v_rco010, v_rco011));
        addPair(hist[idx + (D + 2) * (N + 2)], vec2(v_rco100, v_rco101));
        addPair(hist[idx + (D + 3) * (N + 2)], vec2(v_rco110, v_rco111));
#else
        hist[idx] += v_rco000;
        hist[idx + 1] += v_rco001;
        hist[idx + (N + 2)] += v_rco010;
        hist[idx + (N + 3)] += v_rco011;
        hist[idx + (D + 2) * (N + 2)] += v_rco100;
        hist[idx + (D + 2) * (N + 2) + 1] += v_rco101;
        hist[idx + (D + 3) * (N + 2)] += v_rco110;
        hist[idx + (D + 3) * (N + 2) + 1] += v_rco111;
#endif
      }
    }
  }

  // Each lane folds the orientation wrap-around into its own 4 x 4 x 8 inner cells; only those
  // 128 sums cross lanes (a subgroup reduction runs lane by lane on CPU drivers: reducing all
  // 360 bins, border cells included, was a seventh of the kernel there).
  float raw[D * D * N];
  float nrm2 = 0.0;
  for (int a = 0; a < D; ++a)
    for (int b = 0; b < D; ++b) {
      const int idx = ((a + 1) * (D + 2) + (b + 1)) * (N + 2);
#ifdef PAIRED_BINS
      vec2 prev = pairOf(hist[idx + N - 1]);  // bin N - 1's second share wraps to bin 0
      for (int o = 0; o < N; ++o) {
        const vec2 cur = pairOf(hist[idx + o]);
        const float v = laneSum(cur.x + prev.y);
        prev = cur;
#else
      for (int o = 0; o < N; ++o) {
        const float v = laneSum(hist[idx + o] + (o < 2 ? hist[idx + N + o] : 0.0));
#endif
        raw[(a * D + b) * N + o] = v;
        nrm2 += v * v;
      }
    }
  const float thr = sqrt(nrm2) * MAG_THR;
  nrm2 = 0.0;
  for (int j = 0; j < D * D * N; ++j) {
    const float v = min(raw[j], thr);
    raw[j] = v;
    nrm2 += v * v;
  }
  const float scale = INT_DESCR_FCTR / max(sqrt(nrm2), 1.1920929e-07);
  for (int j = lane; j < D * D * N; j += lanes)
    descriptors[index * 128u + uint(j)] = clamp(roundEven(raw[j] * scale), 0.0, 255.0);
}

#endif
