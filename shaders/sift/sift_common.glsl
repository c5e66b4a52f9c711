// Shared by the SIFT kernels: the keypoint record and OpenCV's numeric conventions.
#ifndef JAGUAR_SIFT_COMMON_GLSL
#define JAGUAR_SIFT_COMMON_GLSL

// A keypoint as the kernels pass it along (64 bytes, std430). The first six fields are the
// result in input-image coordinates with OpenCV's conventions; the rest locate it in the
// pyramid for the orientation and descriptor stages.
struct SiftKeypoint {
  float x, y;         // input-image position
  float size;         // cv::KeyPoint::size
  float response;     // |contrast|
  float angle;        // degrees, as cv::KeyPoint::angle
  int octave;         // packed as OpenCV: octave & 255 | layer << 8 | sub-layer << 16
  int level_octave;   // pyramid octave (0 = first, upsampled or not)
  int layer;          // pyramid layer 1..octave_layers after refinement
  float ox, oy;       // refined position in octave coordinates
  int ix, iy;         // integer (pre-offset) position in octave coordinates
  float scale;        // scale in octave units: sigma * 2^((layer + sub) / layers)
  float pad0, pad1, pad2;
};

// cvRound: round half to even, as the default floating-point mode does.
int cvRound(float v) { return int(roundEven(v)); }

// cv::fastAtan2 (degrees, [0, 360)): the same polynomial, so that orientation bins agree.
float fastAtan2Deg(float y, float x) {
  const float p1 = 0.9997878412794807 * 57.29577951308232;
  const float p3 = -0.3258083974640975 * 57.29577951308232;
  const float p5 = 0.1555786518463281 * 57.29577951308232;
  const float p7 = -0.04432655554792128 * 57.29577951308232;
  const float ax = abs(x), ay = abs(y);
  // OpenCV's two cases (ay / ax or ax / ay) as one division and one polynomial: CPU drivers
  // run both sides of a branch, so the if/else cost two of each per call.
  const float c = min(ax, ay) / (max(ax, ay) + 2.220446049250313e-16);
  const float c2 = c * c;
  const float t = (((p7 * c2 + p5) * c2 + p3) * c2 + p1) * c;
  float a = ax >= ay ? t : 90.0 - t;
  if (x < 0.0) a = 180.0 - a;
  if (y < 0.0) a = 360.0 - a;
  return a;
}

#endif
