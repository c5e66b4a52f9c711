#version 450
// Sub-pixel refinement, contrast and edge tests of detected extrema (OpenCV's
// adjustLocalExtrema, step by step). Survivors are appended to the refined list as
// keypoints. One invocation per detection of a segment of the detected list (one octave's,
// or all of them); dispatched indirectly with its count.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "sift/sift_common.glsl"
#include "sift/control.glsl"

layout(constant_id = 3) const int LAYERS = 3;  // octave layers (at most 3: five DoG layers)
layout(constant_id = 4) const bool ONE_RANGE = true;

// Bindings 0 .. 5: the octave's Gaussian levels (sift/levels.glsl); DoG layer l is
// G[l+1] - G[l], as OpenCV computes it.
layout(std430, binding = 6) readonly buffer Detected { uint detected[]; };  // as detect.comp packs them
layout(std430, binding = 7) writeonly buffer Refined { SiftKeypoint refined[]; };
layout(std430, binding = 8) buffer Control { SiftControl control; };
// One bit per layer and pixel of the octave, from word seen_word on, zero before the dispatch:
// set by the first survivor refined to that position.
layout(std430, binding = 9) buffer Seen { uint seen[]; };
layout(push_constant) uniform Params {
  int segment;       // the detected list's segment it reads, the refined list's it appends to
  int first_octave;  // -1 when the image was doubled, else 0
  float contrast_threshold;
  float edge_threshold;
  float sigma;
  uint capacity;
  uint base0;  // 4-byte texels from octave 0's level 0 to the level binding's start
};

#define OCTAVES_BINDING 10
#include "sift/octaves.glsl"
#include "sift/levels.glsl"

const int BORDER = 5;       // SIFT_IMG_BORDER
const int MAX_STEPS = 5;    // SIFT_MAX_INTERP_STEPS

float dog(int l, int x, int y) { return dog(l, y * pitch + x); }

// cv::Matx<float, 3, 3>::solve with DECOMP_LU, which OpenCV does by Cramer's rule for 3x3
// (Matx_FastSolveOp<float, 3, 1>): zeros when the determinant is exactly 0. Plain scalars
// throughout: CPU drivers put indexed local arrays in scratch memory, paid by every
// invocation of the kernel.
vec3 solve3(float a00, float a01, float a02, float a10, float a11, float a12, float a20, float a21, float a22,
            vec3 b) {
  float d = a00 * (a11 * a22 - a21 * a12) - a01 * (a10 * a22 - a20 * a12) + a02 * (a10 * a21 - a20 * a11);
  if (d == 0.0) return vec3(0.0);
  d = 1.0 / d;
  const float x0 = d * (b.x * (a11 * a22 - a12 * a21) - a01 * (b.y * a22 - a12 * b.z) + a02 * (b.y * a21 - a11 * b.z));
  const float x1 = d * (a00 * (b.y * a22 - a12 * b.z) - b.x * (a10 * a22 - a12 * a20) + a02 * (a10 * b.z - b.y * a20));
  const float x2 = d * (a00 * (a11 * b.z - b.y * a21) - a01 * (a10 * b.z - b.y * a20) + b.x * (a10 * a21 - a11 * a20));
  return vec3(x0, x1, x2);
}

void main() {
  const uint i = gl_GlobalInvocationID.x;
  const uint index = control.lists[SIFT_DETECTED].start[segment] + i;
  if (i >= control.lists[SIFT_DETECTED].count[segment] || index >= capacity) return;
  const uint packed = detected[index];
  const int c0 = int(packed & 0x1fffu), r0 = int((packed >> 13) & 0x1fffu), layer0 = int((packed >> 26) & 3u);
  useOctave(int(packed >> 28), 4u);

  // Sub-pixel refinement (adjustLocalExtrema).
  const float img_scale = 1.0 / 255.0;
  const float deriv_scale = img_scale * 0.5;
  const float second_deriv_scale = img_scale;
  const float cross_deriv_scale = img_scale * 0.25;
  int c = c0, r = r0, layer = layer0;
  float xi = 0.0, xr = 0.0, xc = 0.0;
  int step = 0;
  for (; step < MAX_STEPS; ++step) {
    const float v = dog(layer, c, r);
    const vec3 dD = vec3((dog(layer, c + 1, r) - dog(layer, c - 1, r)) * deriv_scale,
                         (dog(layer, c, r + 1) - dog(layer, c, r - 1)) * deriv_scale,
                         (dog(layer + 1, c, r) - dog(layer - 1, c, r)) * deriv_scale);
    const float v2 = v * 2.0;
    const float dxx = (dog(layer, c + 1, r) + dog(layer, c - 1, r) - v2) * second_deriv_scale;
    const float dyy = (dog(layer, c, r + 1) + dog(layer, c, r - 1) - v2) * second_deriv_scale;
    const float dss = (dog(layer + 1, c, r) + dog(layer - 1, c, r) - v2) * second_deriv_scale;
    const float dxy = (dog(layer, c + 1, r + 1) - dog(layer, c - 1, r + 1) - dog(layer, c + 1, r - 1) +
                       dog(layer, c - 1, r - 1)) * cross_deriv_scale;
    const float dxs = (dog(layer + 1, c + 1, r) - dog(layer + 1, c - 1, r) - dog(layer - 1, c + 1, r) +
                       dog(layer - 1, c - 1, r)) * cross_deriv_scale;
    const float dys = (dog(layer + 1, c, r + 1) - dog(layer + 1, c, r - 1) - dog(layer - 1, c, r + 1) +
                       dog(layer - 1, c, r - 1)) * cross_deriv_scale;
    const vec3 X = solve3(dxx, dxy, dxs, dxy, dyy, dys, dxs, dys, dss, dD);
    xi = -X.z;
    xr = -X.y;
    xc = -X.x;
    if (abs(xi) < 0.5 && abs(xr) < 0.5 && abs(xc) < 0.5) break;
    if (abs(xi) > 715827882.0 || abs(xr) > 715827882.0 || abs(xc) > 715827882.0) return;  // INT_MAX / 3
    c += cvRound(xc);
    r += cvRound(xr);
    layer += cvRound(xi);
    if (layer < 1 || layer > LAYERS || c < BORDER || c >= width - BORDER || r < BORDER || r >= height - BORDER)
      return;
  }
  if (step >= MAX_STEPS) return;

  const float v = dog(layer, c, r);
  const float dD0 = (dog(layer, c + 1, r) - dog(layer, c - 1, r)) * deriv_scale;
  const float dD1 = (dog(layer, c, r + 1) - dog(layer, c, r - 1)) * deriv_scale;
  const float dD2 = (dog(layer + 1, c, r) - dog(layer - 1, c, r)) * deriv_scale;
  const float t = dD0 * xc + dD1 * xr + dD2 * xi;
  const float contr = v * img_scale + t * 0.5;
  if (abs(contr) * float(LAYERS) < contrast_threshold) return;
  const float v2 = v * 2.0;
  const float dxx = (dog(layer, c + 1, r) + dog(layer, c - 1, r) - v2) * second_deriv_scale;
  const float dyy = (dog(layer, c, r + 1) + dog(layer, c, r - 1) - v2) * second_deriv_scale;
  const float dxy = (dog(layer, c + 1, r + 1) - dog(layer, c - 1, r + 1) - dog(layer, c + 1, r - 1) +
                     dog(layer, c - 1, r - 1)) * cross_deriv_scale;
  const float tr = dxx + dyy, det = dxx * dyy - dxy * dxy;
  if (det <= 0.0 || tr * tr * edge_threshold >= (edge_threshold + 1.0) * (edge_threshold + 1.0) * det) return;

  // Detections refined to the same position give the same keypoint (everything above depends
  // on the final position alone): the first to get here is kept, as cv::KeyPointsFilter::
  // removeDuplicatedSorted keeps one of exact duplicates.
  const uint bit = uint(layer - 1) * uint(pitch * height) + uint(r * pitch + c);
  const uint mask = 1u << (bit & 31u);
  if ((atomicOr(seen[seen_word + (bit >> 5)], mask) & mask) != 0u) return;

  SiftKeypoint k;
  const float to_input = exp2(float(octave + first_octave));  // octave pixels -> input pixels
  k.ox = float(c) + xc;
  k.oy = float(r) + xr;
  k.x = k.ox * to_input;
  k.y = k.oy * to_input;
  k.scale = sigma * pow(2.0, (float(layer) + xi) / float(LAYERS));
  k.size = k.scale * 2.0 * to_input;
  k.response = abs(contr);
  k.angle = 0.0;
  k.octave = ((octave + first_octave) & 255) | (layer << 8) | (cvRound((xi + 0.5) * 255.0) << 16);
  k.level_octave = octave;
  k.layer = layer;
  k.ix = c;
  k.iy = r;
  k.pad0 = 0.0;
  k.pad1 = 0.0;
  k.pad2 = 0.0;
  const uint slot = atomicAdd(control.lists[SIFT_REFINED].total, 1u);
  atomicAdd(control.lists[SIFT_REFINED].count[segment], 1u);
  if (slot < capacity) refined[slot] = k;
}
