#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgproc.hpp>
#include <tuple>

#include "pipeline/vulkan_sift.hpp"
#include "runtime/error.hpp"
#include "tests/support/vulkan_test.hpp"
#include "tools/synth/synthetic_image.hpp"

namespace jaguar {
namespace {

class VulkanSiftTest : public test::VulkanTest {};

// The device's shape with `change` made to it.
SiftShape shapeWith(const std::function<void(SiftShape&)>& change) {
  SiftShape s = SiftShape::forDevice(VulkanSiftTest::context().device(), SiftOptions{});
  change(s);
  return s;
}

// The shape CPU devices take (every fusion, the polyphase kernels): where a test compares a
// part of it with the alternative, both sides then differ on every device.
void cpuShape(SiftShape& s) {
  s.blur_outputs = 16;
  s.octets = true;
  s.fuse_small_octaves = true;
  s.polyphase_base = s.polyphase_levels = true;
  s.store64 = s.paired_bins = true;
}

cv::Mat testImage(uint64_t seed, int w = 375, int h = 500) {
  synth::TextureOptions t;
  t.seed = seed;
  t.width = w;
  t.height = h;
  return synth::makeTexturedImage(t);
}

struct Agreement {
  double found = 0;            // fraction of OpenCV keypoints with a Vulkan one at the same place
  double median_distance = 0;  // between unit-normalised descriptors of those pairs
  size_t pairs = 0;
};

// Pairs each OpenCV keypoint with a Vulkan keypoint within 1 px, orientation within 5 deg.
Agreement compare(const Features& cpu, const Features& gpu) {
  std::vector<double> distances;
  size_t found = 0;
  for (size_t i = 0; i < cpu.size(); ++i) {
    const Keypoint& a = cpu.keypoints[i];
    int best = -1;
    double best_d = 1e9;
    for (size_t j = 0; j < gpu.size(); ++j) {
      const Keypoint& b = gpu.keypoints[j];
      const double d = std::hypot(a.x - b.x, a.y - b.y);
      double da = std::fabs(a.angle - b.angle);
      da = std::min(da, 360 - da);
      if (d < 1.0 && da < 5.0 && d < best_d) {
        best_d = d;
        best = static_cast<int>(j);
      }
    }
    if (best < 0) continue;
    ++found;
    cv::Mat da, db;
    cv::normalize(cpu.descriptors.row(static_cast<int>(i)), da);
    cv::normalize(gpu.descriptors.row(best), db);
    distances.push_back(cv::norm(da, db));
  }
  Agreement r;
  r.found = cpu.size() ? double(found) / cpu.size() : 0;
  r.pairs = distances.size();
  if (!distances.empty()) {
    std::nth_element(distances.begin(), distances.begin() + distances.size() / 2, distances.end());
    r.median_distance = distances[distances.size() / 2];
  }
  return r;
}

TEST_F(VulkanSiftTest, AgreesWithOpenCvOnTheSameImage) {
  VulkanSift gpu(context());
  OpenCvSift cpu;
  for (uint64_t seed : {1u, 2u}) {
    cv::Mat img = testImage(seed);
    Features a = cpu.extract(img), b = gpu.extract(img);
    Agreement ag = compare(a, b);
    std::printf(
        "seed %llu: opencv %zu, vulkan %zu keypoints; %.1f%% of opencv's found, median descriptor distance "
        "%.4f\n",
        static_cast<unsigned long long>(seed), a.size(), b.size(), 100 * ag.found, ag.median_distance);
    EXPECT_EQ(b.descriptors.rows, static_cast<int>(b.size()));
    EXPECT_GT(ag.found, 0.9);
    EXPECT_LT(ag.median_distance, 0.05);
  }
}

// Fraction of `a`'s keypoints (those that land inside `b`'s image under H) with a keypoint of
// `b` within 2 px of their mapped position.
double repeatability(const Features& a, const Features& b, const cv::Matx33d& H) {
  size_t visible = 0, repeated = 0;
  for (const Keypoint& k : a.keypoints) {
    const cv::Point2d p = synth::applyHomography(H, {k.x, k.y});
    if (p.x < 0 || p.y < 0 || p.x >= b.image_width || p.y >= b.image_height) continue;
    ++visible;
    for (const Keypoint& q : b.keypoints)
      if (std::hypot(q.x - p.x, q.y - p.y) <= 2.0) {
        ++repeated;
        break;
      }
  }
  return visible ? double(repeated) / visible : 0;
}

// Largest distance, in query pixels, between the reference's corners mapped by the true H and
// by the H that ratio matching + RANSAC recovers from the two feature sets (infinity when none
// is found). When the object overfills the frame (zoomed in), its corners lie outside and the
// error is taken at the frame's corners instead: where the object is seen.
double cornerError(const Features& ref, const Features& query, const cv::Matx33d& H, cv::Size ref_size) {
  std::vector<cv::Point2d> corners = {{0, 0},
                                      {ref_size.width - 1.0, 0},
                                      {ref_size.width - 1.0, ref_size.height - 1.0},
                                      {0, ref_size.height - 1.0}};
  const double qw = query.image_width - 1.0, qh = query.image_height - 1.0;
  for (const auto& c : corners) {
    const cv::Point2d p = synth::applyHomography(H, c);
    if (p.x < 0 || p.y < 0 || p.x > qw || p.y > qh) {
      corners.clear();
      for (cv::Point2d f : {cv::Point2d(0, 0), cv::Point2d(qw, 0), cv::Point2d(qw, qh), cv::Point2d(0, qh)})
        corners.push_back(synth::applyHomography(H.inv(), f));
      break;
    }
  }
  if (ref.size() < 4 || query.size() < 4) return INFINITY;
  cv::BFMatcher matcher(cv::NORM_L2);
  std::vector<std::vector<cv::DMatch>> knn;
  matcher.knnMatch(query.descriptors, ref.descriptors, knn, 2);
  std::vector<cv::Point2f> src, dst;
  for (const auto& m : knn)
    if (m.size() == 2 && m[0].distance < 0.8f * m[1].distance) {
      const Keypoint& r = ref.keypoints[m[0].trainIdx];
      const Keypoint& q = query.keypoints[m[0].queryIdx];
      src.emplace_back(r.x, r.y);
      dst.emplace_back(q.x, q.y);
    }
  if (src.size() < 4) return INFINITY;
  // MAGSAC++ (OpenCV's USAC): far less sensitive to the threshold and the draw than plain RANSAC.
  cv::Mat found = cv::findHomography(src, dst, cv::USAC_MAGSAC, 3.0);
  if (found.empty()) return INFINITY;
  const cv::Matx33d F(found);
  double worst = 0;
  for (cv::Point2d c :
       {cv::Point2d(0, 0), cv::Point2d(ref_size.width - 1, 0),
        cv::Point2d(ref_size.width - 1, ref_size.height - 1), cv::Point2d(0, ref_size.height - 1)})
    worst = std::max(worst, cv::norm(synth::applyHomography(F, c) - synth::applyHomography(H, c)));
  return worst;
}

TEST_F(VulkanSiftTest, RepeatabilityAndHomographyUnderWarpsMatchOpenCv) {
  VulkanSift gpu(context());
  OpenCvSift cpu;
  uint64_t seed = 20;
  // Rotation, scale 0.5-2 and perspective, as the issue asks.
  for (auto [scale, tilt] : {std::pair{0.5, 0.0}, {1.0, 0.3}, {2.0, 0.15}, {0.8, 0.4}}) {
    SCOPED_TRACE(testing::Message() << "scale " << scale << " tilt " << tilt);
    synth::TextureOptions t;
    t.seed = seed;
    synth::WarpOptions w;
    w.seed = seed++;
    w.min_scale = w.max_scale = scale;
    w.max_perspective = tilt;
    w.out_width = 640;
    w.out_height = 480;
    synth::Degradation d;
    d.noise_sigma = 2;
    d.jpeg_quality = 90;
    d.seed = seed;
    synth::WarpedPair pair = synth::makeWarpedPair(t, w, d);
    Features cr = cpu.extract(pair.reference), cq = cpu.extract(pair.query);
    Features gr = gpu.extract(pair.reference), gq = gpu.extract(pair.query);
    const double rep_cpu = repeatability(cr, cq, pair.H), rep_gpu = repeatability(gr, gq, pair.H);
    const double err_cpu = cornerError(cr, cq, pair.H, pair.reference.size());
    const double err_gpu = cornerError(gr, gq, pair.H, pair.reference.size());
    std::printf(
        "scale %.1f tilt %.2f: repeatability opencv %.3f vulkan %.3f, corner error opencv %.2f vulkan %.2f "
        "px\n",
        scale, tilt, rep_cpu, rep_gpu, err_cpu, err_gpu);
    EXPECT_NEAR(rep_gpu, rep_cpu, 0.05);
    EXPECT_GT(rep_gpu, 0.2);
    EXPECT_LT(err_gpu, 2.0);
    // Interchangeable descriptors: OpenCV's reference features against Vulkan's query ones.
    EXPECT_LT(cornerError(cr, gq, pair.H, pair.reference.size()), 2.0);
  }
}

TEST_F(VulkanSiftTest, RotatedAndUpsideDownViewsAreRecognised) {
  VulkanSift gpu(context());
  cv::Mat ref = testImage(31);
  Features fr = gpu.extract(ref);
  const double w = ref.cols, h = ref.rows;
  const struct {
    int code;
    cv::Matx33d H;  // reference pixel -> rotated pixel
  } cases[] = {
      {cv::ROTATE_90_CLOCKWISE, {0, -1, h - 1, 1, 0, 0, 0, 0, 1}},
      {cv::ROTATE_180, {-1, 0, w - 1, 0, -1, h - 1, 0, 0, 1}},  // upside down
      {cv::ROTATE_90_COUNTERCLOCKWISE, {0, 1, 0, -1, 0, w - 1, 0, 0, 1}},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(testing::Message() << "rotation code " << c.code);
    cv::Mat rotated;
    cv::rotate(ref, rotated, c.code);
    Features fq = gpu.extract(rotated);
    EXPECT_GT(repeatability(fr, fq, c.H), 0.6);
    EXPECT_LT(cornerError(fr, fq, c.H, ref.size()), 2.0);
  }
}

TEST_F(VulkanSiftTest, BadImagesAreClearErrors) {
  VulkanSift gpu(context());
  EXPECT_THROW(gpu.extract(cv::Mat()), std::invalid_argument);
  EXPECT_THROW(gpu.extract(cv::Mat(15, 200, CV_8UC1, cv::Scalar(0))), std::invalid_argument);
  EXPECT_THROW(gpu.extract(cv::Mat(64, 64, CV_16UC1, cv::Scalar(0))), std::invalid_argument);
  // A flat image: no features, a well-formed empty result.
  Features f = gpu.extract(cv::Mat(64, 64, CV_8UC1, cv::Scalar(90)));
  EXPECT_EQ(f.size(), 0u);
  EXPECT_EQ(f.descriptors.rows, 0);
  EXPECT_EQ(f.descriptors.cols, 128);
}

TEST_F(VulkanSiftTest, FullListsDropKeypointsAndSaySo) {
  VulkanSift small(context(), SiftOptions{}, 64);
  Features f = small.extract(testImage(60));
  EXPECT_GT(small.lastDropped(), 0u);
  EXPECT_LE(f.size(), 64u);
  EXPECT_EQ(f.descriptors.rows, static_cast<int>(f.size()));
  VulkanSift roomy(context());
  roomy.extract(testImage(60));
  EXPECT_EQ(roomy.lastDropped(), 0u);
}

// Detections refined to the same point are dropped on the device, before the strongest are
// kept and described (as detectAndCompute drops exact duplicates before retainBest): no two
// keypoints are equal, and a capped list is the uncapped one's strongest, ties included.
TEST_F(VulkanSiftTest, DuplicatesAreDroppedBeforeTheStrongestAreKept) {
  // Blurred noise: blobs everywhere, far more than 1000 keypoints.
  cv::Mat noise(533, 400, CV_8U), img;
  cv::RNG(61).fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::GaussianBlur(noise, img, cv::Size(), 2.0);
  cv::normalize(img, img, 0, 255, cv::NORM_MINMAX);
  SiftOptions all_options;
  all_options.max_features = 0;
  VulkanSift all(context(), all_options), capped(context());
  const Features a = all.extract(img), c = capped.extract(img);
  ASSERT_GT(a.size(), 1200u);
  for (const Features* f : {&a, &c}) {
    std::vector<Keypoint> k = f->keypoints;
    std::sort(k.begin(), k.end(), [](const Keypoint& p, const Keypoint& q) {
      return std::tie(p.x, p.y, p.size, p.angle) < std::tie(q.x, q.y, q.size, q.angle);
    });
    for (size_t i = 1; i < k.size(); ++i)
      ASSERT_FALSE(k[i].x == k[i - 1].x && k[i].y == k[i - 1].y && k[i].size == k[i - 1].size &&
                   k[i].angle == k[i - 1].angle)
          << "duplicate keypoint at " << k[i].x << ", " << k[i].y;
  }
  // a is sorted by response: the capped list is its first 1000 and their ties.
  size_t expected = 1000;
  while (expected < a.size() && a.keypoints[expected].response >= a.keypoints[999].response) ++expected;
  ASSERT_EQ(c.size(), expected);
  for (size_t i = 0; i < c.size(); ++i) ASSERT_EQ(c.keypoints[i].response, a.keypoints[i].response);
}

// Two extractions of one image by variants that must agree bit for bit (at least 100 keypoints).
void expectIdentical(const Features& a, const Features& b) {
  ASSERT_EQ(a.size(), b.size());
  ASSERT_GT(a.size(), 100u);
  for (size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a.keypoints[i].x, b.keypoints[i].x);
    ASSERT_EQ(a.keypoints[i].y, b.keypoints[i].y);
    ASSERT_EQ(a.keypoints[i].size, b.keypoints[i].size);
    ASSERT_EQ(a.keypoints[i].angle, b.keypoints[i].angle);
  }
  EXPECT_EQ(cv::norm(a.descriptors, b.descriptors, cv::NORM_INF), 0.0);
}

// extract() submits its recorded commands again for another image of the same size, and
// records anew when the size changes: every result is what a new extractor gives.
TEST_F(VulkanSiftTest, ReusedRecordingsGiveWhatNewExtractorsGive) {
  const cv::Mat a = testImage(81), b = testImage(82), c = testImage(83, 333, 251);
  auto fresh = [&](const cv::Mat& img) { return VulkanSift(context()).extract(img); };
  VulkanSift reused(context());
  reused.extract(a);
  expectIdentical(reused.extract(b), fresh(b));  // the recording of a, resubmitted
  expectIdentical(reused.extract(c), fresh(c));  // another size
  expectIdentical(reused.extract(b), fresh(b));  // and back
}

TEST_F(VulkanSiftTest, PerLayerBindingsGiveTheSameResult) {
  cv::Mat img = testImage(70);
  // Every octave takes the one-binding-per-layer kernels.
  VulkanSift one(context()), split(context(), {}, shapeWith([](SiftShape&s) { s.binding_limit = 1; }));
  expectIdentical(one.extract(img), split.extract(img));
}

// The stages after the pyramid, one dispatch for all octaves (their levels in one binding,
// the default where they fit) or one per octave (each octave's levels in a binding): the
// same keypoints and descriptors, on an image whose small octaves hold keypoints too.
TEST_F(VulkanSiftTest, PerOctaveDispatchesGiveTheSameResult) {
  cv::Mat img = toGray8(testImage(71));
  cv::RNG rng(71);
  for (int i = 0; i < 10; ++i)
    cv::circle(img, {rng.uniform(40, 335), rng.uniform(40, 460)}, rng.uniform(15, 35), rng.uniform(0, 255),
               -1);
  // Octave 0 (750 x 1000, six 16-bit levels) fits, all octaves together (a third more) do not.
  const uint64_t octave0 = 6 * uint64_t(DeviceBlur::pitchFor(750)) * 1000 * 2 + 6 * 256;
  VulkanSift all(context()), each(context(), {}, shapeWith([&](SiftShape&s) { s.binding_limit = octave0; }));
  const Features a = all.extract(img);
  expectIdentical(a, each.extract(img));
  size_t beyond = 0;  // keypoints of octaves 2.. (the doubled image's octave 0 is OpenCV's -1)
  for (const Keypoint& k : a.keypoints) beyond += static_cast<int8_t>(k.octave & 255) >= 1;
  EXPECT_GT(beyond, 10u);
}

// The small octaves built in one dispatch (sift/small_octaves.comp) give what their per-level
// kernels give, bit for bit, on an image whose small octaves hold keypoints (large blobs).
TEST_F(VulkanSiftTest, FusedSmallOctavesGiveTheSameResult) {
  cv::Mat img = toGray8(testImage(72, 333, 251));
  cv::RNG rng(72);
  for (int i = 0; i < 12; ++i)
    cv::circle(img, {rng.uniform(30, 300), rng.uniform(30, 220)}, rng.uniform(12, 30), rng.uniform(0, 255),
               -1);
  VulkanSift fused(context(), {}, shapeWith([](SiftShape&s) { s.fuse_small_octaves = true; })),
      separate(context(), {}, shapeWith([](SiftShape&s) { s.fuse_small_octaves = false; }));
  const Features a = fused.extract(img);
  expectIdentical(a, separate.extract(img));
  size_t in_small = 0;  // octaves 4.. of the doubled 666x502 image (41x31 and smaller) are fused
  for (const Keypoint& k : a.keypoints) in_small += static_cast<int8_t>(k.octave & 255) >= 3;
  EXPECT_GT(in_small, 0u);
}

// The blur's 64-bit stores (CPU devices with shaderInt64) and its 32-bit ones write the same
// pyramid: the same keypoints and descriptors, bit for bit.
TEST_F(VulkanSiftTest, SixtyFourBitBlurStoresGiveTheSameResult) {
  if (!context().device().shader_int64) GTEST_SKIP() << "no shaderInt64";
  cv::Mat img = testImage(73);
  VulkanSift wide(context(), {}, shapeWith([](SiftShape&s) { s.store64 = true; })),
      narrow(context(), {}, shapeWith([](SiftShape&s) { s.store64 = false; }));
  expectIdentical(wide.extract(img), narrow.extract(img));
}

// A variant of the extractor (set up by `variant`) and the default agree bit for bit on two
// images: one of the default size and one whose rows end in a partial octet. `both` sets up
// the two alike first.
void expectVariantIdentical(
    Context& context, uint64_t seed, const std::function<void(SiftShape&)>& variant,
    const std::function<void(SiftShape&)>& both = [](SiftShape&) {}) {
  const SiftShape standard = shapeWith(both);
  SiftShape changed = standard;
  variant(changed);
  for (const cv::Mat& img : {testImage(seed), testImage(seed + 1, 333, 251)})
    expectIdentical(VulkanSift(context, {}, changed).extract(img),
                    VulkanSift(context, {}, standard).extract(img));
}

// The blur's octet reads (CPU devices) and its quad reads write the same pyramid: the same
// keypoints and descriptors, bit for bit.
TEST_F(VulkanSiftTest, OctetBlurReadsGiveTheSameResult) {
  if (!context().device().shader_int64) GTEST_SKIP() << "no shaderInt64: no 64-bit blur stores";
  expectVariantIdentical(
      context(), 74, [](SiftShape& quads) { quads.octets = false; }, cpuShape);
}

// The pyramid as a GPU builds it (4 blur outputs per invocation, quads, 32-bit stores, every
// octave on its own) is the one CPU drivers build, bit for bit: CI has no GPU to run it on.
// Both resize the base image, then blur it, as GPUs do (usePolyphaseBase is for CPU devices).
TEST_F(VulkanSiftTest, TheGpuShapedPyramidGivesTheSameResult) {
  expectVariantIdentical(
      context(), 76,
      [](SiftShape& gpu) {
        gpu.blur_outputs = 4;
        gpu.octets = false;
        gpu.store64 = false;
        gpu.fuse_small_octaves = false;
      },
      [](SiftShape& any) {
        any.blur_outputs = 16;
        any.octets = true;
        any.store64 = VulkanSiftTest::context().device().shader_int64;
        any.fuse_small_octaves = true;
        any.polyphase_base = any.polyphase_levels = false;
      });
}

// Nearly every keypoint of `a` is in `b`, within 0.1 px and 1 degree, with nearly the same
// descriptor.
void expectNearlyTheSame(const Features& a, const Features& b) {
  ASSERT_GT(a.size(), 100u);
  std::vector<double> distances;
  for (size_t i = 0; i < a.size(); ++i)
    for (size_t j = 0; j < b.size(); ++j) {
      const Keypoint &p = a.keypoints[i], &q = b.keypoints[j];
      const float turn = std::abs(p.angle - q.angle);
      if (std::abs(p.x - q.x) < 0.1f && std::abs(p.y - q.y) < 0.1f && std::min(turn, 360 - turn) < 1.0f) {
        distances.push_back(cv::norm(a.descriptors.row(int(i)), b.descriptors.row(int(j))));
        break;
      }
    }
  EXPECT_GE(distances.size(), a.size() * 95 / 100) << "of " << a.size();
  std::nth_element(distances.begin(), distances.begin() + distances.size() / 2, distances.end());
  EXPECT_LE(distances[distances.size() / 2], 2.0);  // descriptor entries are 0 .. 255
}

// The doubled base image by the polyphase kernels (resize and blur composed) against resize,
// then blur: they round at other points (about a unit of 1/256 in the levels).
TEST_F(VulkanSiftTest, PolyphaseBaseAgreesWithResizeThenBlur) {
  if (!context().device().shader_int64) GTEST_SKIP() << "no shaderInt64: no polyphase kernels";
  for (const cv::Mat& img : {testImage(78), testImage(79, 333, 251)}) {
    VulkanSift polyphase(context(), {}, shapeWith([](SiftShape& s) {
                           s.polyphase_base = true;
                           s.polyphase_levels = false;
                         }));
    VulkanSift separate(context(), {},
                        shapeWith([](SiftShape& s) { s.polyphase_base = s.polyphase_levels = false; }));
    expectNearlyTheSame(separate.extract(img), polyphase.extract(img));
  }
}

// The first octave's levels each made from the input directly (usePolyphaseLevels, the
// default on CPU devices) against each blurred into the next: Gaussians compose, so they
// differ by rounding (once per level against at every step) and the kernels' cut tails.
TEST_F(VulkanSiftTest, PolyphaseLevelsAgreeWithBlurringEachIntoTheNext) {
  if (!context().device().shader_int64) GTEST_SKIP() << "no shaderInt64: no polyphase kernels";
  for (const cv::Mat& img : {testImage(78), testImage(79, 333, 251)}) {
    VulkanSift direct(context(), {},
                      shapeWith([](SiftShape& s) { s.polyphase_base = s.polyphase_levels = true; }));
    VulkanSift chained(context(), {}, shapeWith([](SiftShape& s) {
                         s.polyphase_base = true;
                         s.polyphase_levels = false;
                       }));
    expectNearlyTheSame(chained.extract(img), direct.extract(img));
  }
}

// Each later octave's first three levels as every second pixel of the previous octave's last
// three (useDownsampledLevels, the default) against its base alone so and two blurs from it
// (OpenCV's way): the same sigmas, so the same levels but for the blurs' rounding and aliasing.
// With and without the fused small octaves, on an image whose later octaves hold keypoints.
TEST_F(VulkanSiftTest, DownsampledLevelsAgreeWithBlurringTheBase) {
  for (bool fuse : {true, false})
    for (const cv::Mat& img : {testImage(80), testImage(81, 333, 251)}) {
      VulkanSift downsampled(context(), {}, shapeWith([&](SiftShape& s) { s.fuse_small_octaves = fuse; }));
      VulkanSift blurred(context(), {}, shapeWith([&](SiftShape& s) {
                           s.fuse_small_octaves = fuse;
                           s.downsampled_levels = false;
                         }));
      const Features a = blurred.extract(img);
      size_t later = 0;  // keypoints of octaves 1.. (the doubled image's octave 0 is OpenCV's -1)
      for (const Keypoint& k : a.keypoints) later += static_cast<int8_t>(k.octave & 255) >= 0;
      EXPECT_GT(later, a.size() / 10);
      expectNearlyTheSame(a, downsampled.extract(img));
    }
}

// The polyphase kernels' row ends and column ends by their EDGES kernels (each source pixel
// or row read once) or by the border segments (reflection and interpolation per window pixel
// or row): bit for bit the same, on heights of every remainder the column segments leave at
// the bottom, widths of every remainder of 16 (the row end's offset in its texels, the pitch's
// padding), and sizes too small for EDGES.
TEST_F(VulkanSiftTest, PolyphaseEdgesGiveTheSameResult) {
  if (!context().device().shader_int64) GTEST_SKIP() << "no shaderInt64: no polyphase kernels";
  std::vector<std::pair<int, int>> sizes = {{375, 500}, {333, 251}, {301, 206}, {150, 97},
                                            {212, 133}, {90, 122},  {300, 50},  {63, 240}};
  for (int w = 64; w < 80; ++w) sizes.push_back({w, 240});
  for (const auto& [w, h] : sizes) {
    SCOPED_TRACE(std::to_string(w) + "x" + std::to_string(h));
    SiftShape with_edges = shapeWith(cpuShape), without = with_edges;
    without.polyphase_edges = false;
    VulkanSift edges(context(), {}, with_edges), segments(context(), {}, without);
    const cv::Mat img = testImage(82, w, h);
    expectIdentical(edges.extract(img), segments.extract(img));
  }
}

// The first octave's polyphase row passes for all six levels in one dispatch, four and two,
// or one level each (as the largest inputs take them): bit for bit the same.
TEST_F(VulkanSiftTest, RowsImagesAtATimeGiveTheSameResult) {
  if (!context().device().shader_int64) GTEST_SKIP() << "no shaderInt64: no polyphase kernels";
  for (size_t levels : {4, 1})
    expectVariantIdentical(
        context(), 86, [levels](SiftShape& chunked) { chunked.rows_images_limit = levels; }, cpuShape);
}

// The second octave's first three levels written by the first octave's column kernels
// (fuseFirstDownsample) or copied by sift/downsample.comp after them: bit for bit the same.
TEST_F(VulkanSiftTest, FusedFirstDownsampleGivesTheSameResult) {
  if (!context().device().shader_int64) GTEST_SKIP() << "no shaderInt64: no polyphase kernels";
  expectVariantIdentical(
      context(), 84, [](SiftShape& copied) { copied.fuse_first_downsample = false; }, cpuShape);
}

// The two descriptor kernels (paired 64-bit bins, plain float bins) sum in another order
// only: the same keypoints, descriptors within one unit of 0..255 in a few entries.
TEST_F(VulkanSiftTest, PairedAndPlainDescriptorBinsAgree) {
  if (!context().device().shader_int64) GTEST_SKIP() << "no shaderInt64: only plain bins";
  cv::Mat img = testImage(71);
  VulkanSift paired(context(), {}, shapeWith([](SiftShape&s) { s.paired_bins = true; })),
      plain(context(), {}, shapeWith([](SiftShape&s) { s.paired_bins = false; }));
  Features a = paired.extract(img), b = plain.extract(img);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_GT(a.size(), 100u);
  for (size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a.keypoints[i].angle, b.keypoints[i].angle);
  EXPECT_LE(cv::norm(a.descriptors, b.descriptors, cv::NORM_INF), 1.0);
  EXPECT_LE(cv::countNonZero(a.descriptors != b.descriptors), static_cast<int>(a.descriptors.total() / 100));
}

// Levels are 16-bit and no DoG is stored, so the largest image extract() takes, doubled to
// 8192 x 8192, fits the smallest maxStorageBufferRange Vulkan allows (128 MiB, lavapipe's):
// no device needs the "downscale it or turn off upsampling" error for a legal image.
TEST_F(VulkanSiftTest, TheLargestImageFitsWithUpsampling) {
  ASSERT_GE(context().device().max_storage_buffer_range, 128ull << 20);
  if (context().device().max_texel_buffer_elements < (32ull << 20))
    GTEST_SKIP() << "device reads at most " << context().device().max_texel_buffer_elements << " texels";
  VulkanSift gpu(context());
  const Features f = gpu.extract(cv::Mat(4096, 4096, CV_8UC1, cv::Scalar(7)));
  EXPECT_EQ(f.size(), 0u);  // a flat image has no extrema
  EXPECT_EQ(f.image_width, 4096);
}

// Other layer counts and sigmas than OpenCV's defaults: fewer or more pyramid levels and wider
// blurs (sigma 2.4: the first octave's last level past the polyphase kernels' radius, so
// chained blurs after the polyphase base).
TEST_F(VulkanSiftTest, OtherLayerCountsAndSigmasAgreeWithOpenCv) {
  for (auto [layers, sigma] : {std::pair{2, 1.6}, {3, 2.0}, {3, 2.4}}) {
    SCOPED_TRACE(testing::Message() << layers << " layers, sigma " << sigma);
    SiftOptions options;
    options.octave_layers = layers;
    options.sigma = sigma;
    VulkanSift gpu(context(), options);
    OpenCvSift cpu(options);
    const cv::Mat img = testImage(90 + layers);
    const Features a = cpu.extract(img), b = gpu.extract(img);
    ASSERT_GT(a.size(), 50u);
    EXPECT_NEAR(double(b.size()), double(a.size()), 0.05 * a.size() + 1);
    EXPECT_GT(compare(a, b).found, 0.9);
  }
}

// One layer per octave needs a blur step past the device blur's radius: a clear error.
TEST_F(VulkanSiftTest, OneLayerPerOctaveIsAClearError) {
  SiftOptions options;
  options.octave_layers = 1;
  try {
    VulkanSift gpu(context(), options);
    FAIL() << "no error";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("1 octave layers) needs a blur radius of 45, over 27"),
              std::string::npos)
        << e.what();
  }
}

TEST_F(VulkanSiftTest, AnyAspectRatioAndSizeChangesBetweenCalls) {
  VulkanSift gpu(context());
  OpenCvSift cpu;
  for (auto [w, h] : {std::pair{16, 16}, {600, 40}, {40, 300}, {333, 251}}) {
    SCOPED_TRACE(testing::Message() << w << "x" << h);
    cv::Mat img = testImage(40 + w, w, h);
    Features a = cpu.extract(img), b = gpu.extract(img);
    // The pyramid's 16-bit levels, and the first octave's made directly from the input
    // (usePolyphaseLevels), move a few near-threshold extrema: 4% more at 333x251.
    EXPECT_NEAR(double(b.size()), double(a.size()), 0.05 * a.size() + 1);
    if (a.size()) {
      EXPECT_GT(compare(a, b).found, 0.95);
    }
  }
}

TEST_F(VulkanSiftTest, WithoutUpsamplingFindsFewerLargerFeatures) {
  SiftOptions o;
  o.upsample = false;
  VulkanSift plain(context(), o), doubled(context());
  cv::Mat img = testImage(50);
  Features a = plain.extract(img), b = doubled.extract(img);
  EXPECT_GT(a.size(), 50u);
  double mean_a = 0, mean_b = 0;
  for (const auto& k : a.keypoints) mean_a += k.size / a.size();
  for (const auto& k : b.keypoints) mean_b += k.size / b.size();
  EXPECT_GT(mean_a, mean_b);
}

}  // namespace
}  // namespace jaguar
