// Reference sets of any size with ground truth: "covers" composed from crops of source photos
// (or procedural textures) with titles and authors in TrueType fonts, and query "photos" of
// them: perspective, in-plane rotation, clutter, lighting, glare, blur, noise, JPEG
// (jaguar-synth; evaluation in jaguar-eval).
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

struct FT_FaceRec_;  // FreeType's face (ft2build.h), kept out of this header

namespace jaguar::synth {

/// Photos to crop from and fonts to write with. Loading is lazy and thread-safe; a source
/// photo that cannot be decoded is an error naming it.
class CoverMaterials {
 public:
  /// `photos`: image files (empty: procedural textures only). `fonts`: TrueType/OpenType files
  /// (empty: OpenCV's Hershey fonts).
  CoverMaterials(std::vector<std::string> photos, std::vector<std::string> fonts);
  ~CoverMaterials();
  size_t photoCount() const { return photos_.size(); }
  size_t fontCount() const { return fonts_.size(); }
  /// Photo i, decoded as BGR (its long side at most 640 px).
  cv::Mat photo(size_t i) const;
  /// Draws `text` (ASCII) with font `font` (index into the font list) at `org` (baseline left),
  /// cap height about `height` px; Hershey when there are no fonts.
  void drawText(cv::Mat& image, const std::string& text, cv::Point org, int height, cv::Scalar colour,
                size_t font) const;
  /// Width in px of `text` drawn so.
  int textWidth(const std::string& text, int height, size_t font) const;

  /// The image files of a folder, recursively, sorted (the --sources of jaguar-synth).
  static std::vector<std::string> listPhotos(const std::string& folder);
  /// The TrueType fonts of Debian's fonts-dejavu packages that are installed, sorted.
  static std::vector<std::string> systemFonts();

 private:
  struct Fonts;
  /// Font `font` (modulo the list), loaded on first use; call under ft_->mutex.
  FT_FaceRec_* face(size_t font) const;
  std::vector<std::string> photos_, fonts_;
  std::unique_ptr<Fonts> ft_;
};

struct CoverOptions {
  /// The paper's book covers.
  int width = 375, height = 500;
};

/// Cover number `index` of the set with seed `seed`: a background (a small crop of a source
/// photo, or a procedural texture), two to four framed tiles (small crops of other photos), a
/// title band with
/// one or two lines of pseudo-words and an author line, in fonts and colours drawn at random.
/// Deterministic from (seed, index) and the materials.
cv::Mat makeCover(const CoverMaterials& materials, uint64_t seed, uint64_t index,
                  const CoverOptions& options = {});
/// Its title (for the index's name column).
std::string coverTitle(uint64_t seed, uint64_t index);

struct QueryOptions {
  /// Size of the stored photo (portrait 3:4 like the paper's 400x533); jaguar-eval resizes it
  /// to each evaluated resolution.
  int width = 400, height = 533;
  /// Fraction of the frame's area the cover's quadrilateral fills.
  double min_area = 0.2, max_area = 0.8;
  /// Out-of-plane tilt, uniform in [0, max_tilt_deg], about a random axis in the cover's plane.
  double max_tilt_deg = 60;
  /// In-plane rotation, uniform in [-max_rotation_deg, max_rotation_deg] (phones are held about
  /// upright).
  double max_rotation_deg = 30;
  /// Probability of a glare spot (a bright Gaussian blob) on the cover.
  double glare_probability = 0.5;
  /// Upper bounds of the random blur sigma (px), noise sigma (grey levels) and the range of
  /// JPEG quality.
  double max_blur = 1.2, max_noise = 5;
  int min_jpeg_quality = 60, max_jpeg_quality = 92;
  void check() const;
};

struct SyntheticQuery {
  cv::Mat image;                       ///< BGR, options.width x options.height
  std::array<cv::Point2d, 4> corners;  ///< the cover's corners (top-left, top-right,
                                       ///< bottom-right, bottom-left; pixel-area corners
                                       ///< (-0.5, -0.5) ... (w - 0.5, h - 0.5)) in the photo
  cv::Matx33d H;                       ///< cover pixels -> photo pixels
};

/// A photo of `cover` on a cluttered background (crops of source photos, or procedural
/// textures), deterministic from `seed`. JPEG-compressed once at a random quality (the image
/// returned is the decoded result).
SyntheticQuery makeQuery(const cv::Mat& cover, const CoverMaterials& materials, uint64_t seed,
                         const QueryOptions& options = {});

}  // namespace jaguar::synth
