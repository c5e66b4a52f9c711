#version 450
// Dominant orientations of refined extrema (OpenCV's calcOrientationHist and the peak search
// after it): a 36-bin histogram of Gaussian-weighted gradients, smoothed, and one keypoint
// per peak >= 0.8 of the maximum, appended to the oriented list. One invocation per extremum
// of a segment of the refined list (one octave's, or all of them); dispatched indirectly with
// its count.
//
// A patch's rows and columns grow with its extremum's scale (radius 4.5 scale: 9 to 18 in
// an octave), and a subgroup runs as long as its largest patch: CPU drivers run every lane
// through it. So each workgroup first orders its extrema by radius, and invocation j takes
// the j-th smallest: a subgroup's lanes then walk patches of about one size.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "sift/sift_common.glsl"
#include "sift/control.glsl"

layout(std430, binding = 6) readonly buffer Refined { SiftKeypoint refined[]; };
layout(std430, binding = 7) writeonly buffer Oriented { SiftKeypoint oriented[]; };
layout(std430, binding = 8) buffer Control { SiftControl control; };
layout(push_constant) uniform Params {
  int segment;      // the refined list's segment it reads, the oriented list's it appends to
  uint capacity;
  uint base0;  // 4-byte texels from octave 0's level 0 to the level binding's start
};
#define OCTAVES_BINDING 9
#include "sift/octaves.glsl"

const int BINS = 36;
const float ORI_RADIUS = 3.0 * 1.5;  // SIFT_ORI_RADIUS
const float ORI_SIG = 1.5;           // SIFT_ORI_SIG_FCTR
const float PEAK_RATIO = 0.8;        // SIFT_ORI_PEAK_RATIO

layout(constant_id = 3) const bool ONE_RANGE = true;
shared int s_radius[gl_WorkGroupSize.x];  // per invocation: its extremum's patch radius
shared uint s_order[gl_WorkGroupSize.x];  // rank -> invocation
#include "sift/levels.glsl"  // bindings 0 .. 5: the octave's Gaussian levels
#include "sift/row_gradients.glsl"

// One sample of the histogram: its bin and Gaussian-weighted magnitude.
void orientationSample(float w, vec2 g, out int bin, out float v) {
  const float ori = fastAtan2Deg(g.y, g.x);
  bin = cvRound(float(BINS) / 360.0 * ori);
  if (bin >= BINS) bin -= BINS;
  if (bin < 0) bin += BINS;
  v = w * sqrt(g.x * g.x + g.y * g.y);
}

// The patch radius of an extremum of this scale (calcOrientationHist's), in octave pixels.
int patchRadius(float scale) { return cvRound(ORI_RADIUS * scale); }

// The item of the octave's segment (from `start`, `count` long) this invocation takes: the
// workgroup's items ranked by patch radius (ties by position, missing items last), the j-th
// smallest to invocation j. Every invocation of the workgroup must call it.
uint rankedItem(uint start, uint count) {
  const uint lid = gl_LocalInvocationID.x, i = gl_GlobalInvocationID.x;
  s_radius[lid] = i < count && start + i < capacity ? patchRadius(refined[start + i].scale) : 0x7fffffff;
  barrier();
  const int r = s_radius[lid];
  uint rank = 0u;
  for (uint j = 0u; j < gl_WorkGroupSize.x; ++j) {
    const int rj = s_radius[j];
    rank += (rj < r || (rj == r && j < lid)) ? 1u : 0u;
  }
  s_order[rank] = lid;
  barrier();
  return gl_WorkGroupID.x * gl_WorkGroupSize.x + s_order[lid];
}

void main() {
  const uint start = control.lists[SIFT_REFINED].start[segment];
  const uint count = control.lists[SIFT_REFINED].count[segment];
  const uint i = rankedItem(start, count);
  const uint index = start + i;
  if (i >= count || index >= capacity) return;
  SiftKeypoint k = refined[index];
  useOctave(k.level_octave, 4u);

  const float sigma = ORI_SIG * k.scale;
  const int radius = patchRadius(k.scale);
  const float expf_scale = -1.0 / (2.0 * sigma * sigma);
  float temphist[BINS];
  for (int b = 0; b < BINS; ++b) temphist[b] = 0.0;
  // Row by row, two pixels a step; the columns are those inside the image (x in 1 .. width - 2).
  const int lo = max(-radius, 1 - k.ix), hi = min(radius, width - 2 - k.ix);
  for (int dy = -radius; dy <= radius; ++dy) {
    const int y = k.iy + dy;
    if (y <= 0 || y >= height - 1) continue;
    RowGradients g = rowGradients(k.layer, k.ix + lo, y);
    // The weight exp((dx^2 + dy^2) expf_scale), as the row's factor times the column's.
    const float row_weight = exp(float(dy * dy) * expf_scale);
    RowWeights weights = rowWeights(expf_scale, lo);
    for (int dx = lo; dx <= hi; dx += 2) {
      vec2 first, second;
      nextGradients(g, first, second);
      float w0, w1;
      nextWeights(weights, w0, w1);
      int bin;
      float v;
      orientationSample(w0 * row_weight, first, bin, v);
      temphist[bin] += v;
      orientationSample(w1 * row_weight, second, bin, v);
      temphist[bin] += dx + 1 <= hi ? v : 0.0;  // past the row's end: adds nothing
    }
  }
  float hist[BINS];
  float maxval = 0.0;
  for (int b = 0; b < BINS; ++b) {
    const float m2 = temphist[(b + BINS - 2) % BINS], m1 = temphist[(b + BINS - 1) % BINS];
    const float p1 = temphist[(b + 1) % BINS], p2 = temphist[(b + 2) % BINS];
    hist[b] = (m2 + p2) * (1.0 / 16.0) + (m1 + p1) * (4.0 / 16.0) + temphist[b] * (6.0 / 16.0);
    maxval = max(maxval, hist[b]);
  }
  const float mag_thr = maxval * PEAK_RATIO;
  for (int j = 0; j < BINS; ++j) {
    const int l = j > 0 ? j - 1 : BINS - 1;
    const int r2 = j < BINS - 1 ? j + 1 : 0;
    if (hist[j] > hist[l] && hist[j] > hist[r2] && hist[j] >= mag_thr) {
      float bin = float(j) + 0.5 * (hist[l] - hist[r2]) / (hist[l] - 2.0 * hist[j] + hist[r2]);
      bin = bin < 0.0 ? float(BINS) + bin : bin >= float(BINS) ? bin - float(BINS) : bin;
      float angle = 360.0 - (360.0 / float(BINS)) * bin;
      if (abs(angle - 360.0) < 1.1920929e-07) angle = 0.0;
      k.angle = angle;
      const uint slot = atomicAdd(control.lists[SIFT_ORIENTED].total, 1u);
      atomicAdd(control.lists[SIFT_ORIENTED].count[segment], 1u);
      if (slot < capacity) oriented[slot] = k;
    }
  }
}
