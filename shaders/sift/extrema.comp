#version 450
// Scale-space extrema of one octave: DoG layers from the Gaussian levels, 26-neighbour
// extremum test, sub-pixel refinement, contrast and edge tests (OpenCV's
// findScaleSpaceExtrema and adjustLocalExtrema, step by step). Survivors are appended to
// the candidate list. Invocation (x, y, z) tests pixel (x, y) of DoG layer z + 1.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "sift/sift_common.glsl"
#include "sift/control.glsl"

layout(constant_id = 3) const int LAYERS = 3;  // octave layers (at most 3: six Gaussian levels)

layout(std430, binding = 0) readonly buffer G0 { float g0[]; };
layout(std430, binding = 1) readonly buffer G1 { float g1[]; };
layout(std430, binding = 2) readonly buffer G2 { float g2[]; };
layout(std430, binding = 3) readonly buffer G3 { float g3[]; };
layout(std430, binding = 4) readonly buffer G4 { float g4[]; };
layout(std430, binding = 5) readonly buffer G5 { float g5[]; };
layout(std430, binding = 6) writeonly buffer Candidates { SiftKeypoint candidates[]; };
layout(std430, binding = 7) buffer Control { SiftControl control; };
layout(push_constant) uniform Params {
  int width;
  int height;
  int octave;        // pyramid octave index
  int first_octave;  // -1 when the image was doubled, else 0
  float threshold;   // floor(0.5 * contrast_threshold / LAYERS * 255)
  float contrast_threshold;
  float edge_threshold;
  float sigma;
  uint capacity;
};

const int BORDER = 5;       // SIFT_IMG_BORDER
const int MAX_STEPS = 5;    // SIFT_MAX_INTERP_STEPS

float gauss(int level, int i) {
  switch (level) {
    case 0: return g0[i];
    case 1: return g1[i];
    case 2: return g2[i];
    case 3: return g3[i];
    case 4: return g4[i];
    default: return g5[i];
  }
}

// DoG layer l (0 .. LAYERS + 1) at (x, y), computed as OpenCV stores it: G[l+1] - G[l].
float dog(int l, int x, int y) {
  const int i = y * width + x;
  return gauss(l + 1, i) - gauss(l, i);
}

// OpenCV's LU with partial pivoting on the 3x3 Hessian; false when singular.
bool solve3(inout float A[9], inout float b[3]) {
  const float eps = 1.1920929e-07 * 10.0;
  for (int i = 0; i < 3; ++i) {
    int k = i;
    for (int j = i + 1; j < 3; ++j)
      if (abs(A[j * 3 + i]) > abs(A[k * 3 + i])) k = j;
    if (abs(A[k * 3 + i]) < eps) return false;
    if (k != i) {
      for (int j = i; j < 3; ++j) {
        const float t = A[i * 3 + j];
        A[i * 3 + j] = A[k * 3 + j];
        A[k * 3 + j] = t;
      }
      const float t = b[i];
      b[i] = b[k];
      b[k] = t;
    }
    const float d = -1.0 / A[i * 3 + i];
    for (int j = i + 1; j < 3; ++j) {
      const float alpha = A[j * 3 + i] * d;
      for (int c = i + 1; c < 3; ++c) A[j * 3 + c] += alpha * A[i * 3 + c];
      b[j] += alpha * b[i];
    }
  }
  for (int i = 2; i >= 0; --i) {
    float s = b[i];
    for (int k = i + 1; k < 3; ++k) s -= A[i * 3 + k] * b[k];
    b[i] = s / A[i * 3 + i];
  }
  return true;
}

void main() {
  const int c0 = int(gl_GlobalInvocationID.x), r0 = int(gl_GlobalInvocationID.y);
  const int layer0 = int(gl_GlobalInvocationID.z) + 1;
  if (c0 < BORDER || c0 >= width - BORDER || r0 < BORDER || r0 >= height - BORDER || layer0 > LAYERS) return;

  const float val = dog(layer0, c0, r0);
  if (!(abs(val) > threshold)) return;
  bool extremum = true;
  for (int dl = -1; dl <= 1 && extremum; ++dl)
    for (int dy = -1; dy <= 1 && extremum; ++dy)
      for (int dx = -1; dx <= 1; ++dx) {
        if (dl == 0 && dy == 0 && dx == 0) continue;
        const float n = dog(layer0 + dl, c0 + dx, r0 + dy);
        if (val > 0.0 ? !(val >= n) : !(val <= n)) {
          extremum = false;
          break;
        }
      }
  if (!extremum) return;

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
    const float dD[3] = float[3]((dog(layer, c + 1, r) - dog(layer, c - 1, r)) * deriv_scale,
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
    float H[9] = float[9](dxx, dxy, dxs, dxy, dyy, dys, dxs, dys, dss);
    float X[3] = dD;
    if (!solve3(H, X)) X = float[3](0.0, 0.0, 0.0);  // cv::Matx::solve gives zeros when singular
    xi = -X[2];
    xr = -X[1];
    xc = -X[0];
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
  const uint slot = atomicAdd(control.candidate_total, 1u);
  atomicAdd(control.candidate_count[octave], 1u);
  if (slot < capacity) candidates[slot] = k;
}
