#include "tools/synth/dataset.hpp"

#include <ft2build.h>
#include FT_FREETYPE_H

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>
#include <numbers>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <set>
#include <stdexcept>

#include "tools/synth/synthetic_image.hpp"

namespace jaguar::synth {
namespace {

uint64_t mix(uint64_t a, uint64_t b) {
  uint64_t z = a * 0x9E3779B97F4A7C15ull + b + 0x632BE59BD9B4E019ull;
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

int randomInt(Rng& rng, int lo, int hi) { return int(rng.uniformInt(lo, hi)); }

cv::Scalar randomColour(Rng& rng) {
  const int b = randomInt(rng, 0, 255);
  const int g = randomInt(rng, 0, 255);
  const int r = randomInt(rng, 0, 255);
  return cv::Scalar(b, g, r);
}

// Syllables of the pseudo-words of titles and names.
const char* const kSyllables[] = {"ka",  "lo",  "mi",  "ren", "sa",  "tor", "vel", "an",  "dra",
                                  "mon", "ti",  "qua", "bel", "sor", "ex",  "ni",  "gal", "pha",
                                  "ro",  "zen", "li",  "mar", "cu",  "dor", "fe",  "ish", "ul",
                                  "wy",  "ha",  "ne",  "sto", "ber", "cla", "vi",  "o",   "es"};

std::string word(Rng& rng, int min_syllables, int max_syllables) {
  std::string w;
  const int n = randomInt(rng, min_syllables, max_syllables);
  for (int i = 0; i < n; ++i) w += kSyllables[rng.uniformInt(0, int64_t(std::size(kSyllables)) - 1)];
  w[0] = char(std::toupper(uint8_t(w[0])));
  return w;
}

// A random crop of `photo` with the aspect of `size`, `zoom_lo`..`zoom_hi` of the largest such
// crop's side, resized to `size`.
cv::Mat cropTo(const cv::Mat& photo, cv::Size size, Rng& rng, double zoom_lo, double zoom_hi) {
  const double aspect = double(size.width) / size.height;
  int cw = photo.cols, ch = int(std::lround(cw / aspect));
  if (ch > photo.rows) {
    ch = photo.rows;
    cw = std::max(1, int(std::lround(ch * aspect)));
  }
  const double f = rng.uniform(zoom_lo, zoom_hi);
  cw = std::max(8, int(cw * f));
  ch = std::max(8, int(ch * f));
  const int x = randomInt(rng, 0, std::max(0, photo.cols - cw));
  const int y = randomInt(rng, 0, std::max(0, photo.rows - ch));
  cv::Mat out;
  cv::resize(photo(cv::Rect(x, y, std::min(cw, photo.cols - x), std::min(ch, photo.rows - y))), out, size, 0,
             0, cv::INTER_AREA);
  return out;
}

// A crop of a random source photo, or a procedural texture without photos (or when
// `texture_share` of the draws say so).
cv::Mat material(const CoverMaterials& m, cv::Size size, Rng& rng, double zoom_lo = 0.45,
                 double zoom_hi = 1.0, double texture_share = 0.0) {
  if (m.photoCount() == 0 || rng.uniform01() < texture_share) {
    TextureOptions t;
    t.width = size.width;
    t.height = size.height;
    t.seed = rng.next();
    t.shapes = std::max(20, size.area() / 1200);
    t.text_lines = 2;
    return makeTexturedImage(t);
  }
  return cropTo(m.photo(size_t(rng.uniformInt(0, int64_t(m.photoCount()) - 1))), size, rng, zoom_lo, zoom_hi);
}

}  // namespace

// The FreeType library and one face per font, loaded on first use; drawing is serialised (a
// face keeps its size and glyph slot as state).
struct CoverMaterials::Fonts {
  std::mutex mutex;
  FT_Library library = nullptr;
  std::map<size_t, FT_Face> loaded;
  std::mutex photo_mutex;
  std::map<size_t, cv::Mat> photos;
  ~Fonts() {
    for (auto& [index, face] : loaded) FT_Done_Face(face);
    if (library) FT_Done_FreeType(library);
  }
};

namespace {

// Lays `text` (ASCII: a character a byte, as the pseudo-words are) out in `face` at `height` px
// (em), calling draw(glyph slot, pen x) for each glyph rendered anti-aliased; returns the
// advance width in px. Kerning from the font's kern table.
template <class Draw>
int layOut(FT_Face face, const std::string& text, int height, const Draw& draw) {
  if (FT_Set_Pixel_Sizes(face, 0, FT_UInt(std::max(1, height))) != 0)
    throw std::runtime_error("FreeType cannot set a font size of " + std::to_string(height) + " px");
  FT_Pos pen = 0;  // 26.6 fixed point
  FT_UInt previous = 0;
  for (const char c : text) {
    const FT_UInt glyph = FT_Get_Char_Index(face, uint8_t(c));
    if (previous && glyph && FT_HAS_KERNING(face)) {
      FT_Vector kern{};
      if (FT_Get_Kerning(face, previous, glyph, FT_KERNING_DEFAULT, &kern) == 0) pen += kern.x;
    }
    if (FT_Load_Glyph(face, glyph, FT_LOAD_RENDER) != 0) continue;
    draw(face->glyph, int(pen >> 6));
    pen += face->glyph->advance.x;
    previous = glyph;
  }
  return int((pen + 63) >> 6);
}

}  // namespace

CoverMaterials::CoverMaterials(std::vector<std::string> photos, std::vector<std::string> fonts)
    : photos_(std::move(photos)), fonts_(std::move(fonts)), ft_(std::make_unique<Fonts>()) {}

CoverMaterials::~CoverMaterials() = default;

cv::Mat CoverMaterials::photo(size_t i) const {
  {
    std::lock_guard lock(ft_->photo_mutex);
    const auto it = ft_->photos.find(i);
    if (it != ft_->photos.end()) return it->second;
  }
  cv::Mat p = cv::imread(photos_.at(i), cv::IMREAD_COLOR);
  if (p.empty()) throw std::runtime_error("cannot decode the source photo " + photos_[i]);
  const double s = 640.0 / std::max(p.cols, p.rows);
  if (s < 1) cv::resize(p, p, cv::Size(), s, s, cv::INTER_AREA);
  std::lock_guard lock(ft_->photo_mutex);
  ft_->photos.emplace(i, p);
  return p;
}

void CoverMaterials::drawText(cv::Mat& image, const std::string& text, cv::Point org, int height,
                              cv::Scalar colour, size_t font) const {
  if (fonts_.empty()) {
    const int hershey = int(font % 4);  // SIMPLEX, PLAIN, DUPLEX, COMPLEX
    const double scale = height / 22.0;
    cv::putText(image, text, org, hershey, scale, colour, std::max(1, height / 12), cv::LINE_AA);
    return;
  }
  std::lock_guard lock(ft_->mutex);
  const int channels = image.channels();
  CV_Assert(image.depth() == CV_8U && channels <= 4);
  layOut(face(font), text, height, [&](FT_GlyphSlot g, int pen_x) {
    const FT_Bitmap& b = g->bitmap;
    const int x0 = org.x + pen_x + g->bitmap_left, y0 = org.y - g->bitmap_top;
    for (int r = 0; r < int(b.rows); ++r) {
      const int y = y0 + r;
      if (y < 0 || y >= image.rows) continue;
      uint8_t* row = image.ptr<uint8_t>(y);
      for (int col = 0; col < int(b.width); ++col) {
        const int x = x0 + col;
        if (x < 0 || x >= image.cols) continue;
        const double a = b.buffer[r * b.pitch + col] / 255.0;  // coverage: anti-aliased edges
        for (int ch = 0; ch < channels; ++ch) {
          uint8_t& v = row[x * channels + ch];
          v = cv::saturate_cast<uint8_t>(v * (1 - a) + colour[ch] * a);
        }
      }
    }
  });
}

FT_Face CoverMaterials::face(size_t font) const {
  const size_t f = font % fonts_.size();
  if (!ft_->library && FT_Init_FreeType(&ft_->library) != 0)
    throw std::runtime_error("FreeType cannot start");
  FT_Face& face = ft_->loaded[f];
  if (!face && FT_New_Face(ft_->library, fonts_[f].c_str(), 0, &face) != 0) {
    ft_->loaded.erase(f);
    throw std::runtime_error("cannot load the font " + fonts_[f]);
  }
  return face;
}

int CoverMaterials::textWidth(const std::string& text, int height, size_t font) const {
  int baseline = 0;
  if (fonts_.empty())
    return cv::getTextSize(text, int(font % 4), height / 22.0, std::max(1, height / 12), &baseline).width;
  std::lock_guard lock(ft_->mutex);
  return layOut(face(font), text, height, [](FT_GlyphSlot, int) {});
}

std::vector<std::string> CoverMaterials::listPhotos(const std::string& folder) {
  namespace fs = std::filesystem;
  if (!fs::is_directory(folder)) throw std::invalid_argument("no folder " + folder);
  static const std::set<std::string> known = {".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff"};
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(folder)) {
    std::string ext = e.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return char(std::tolower(c)); });
    if (e.is_regular_file() && known.count(ext)) out.push_back(e.path().string());
  }
  std::sort(out.begin(), out.end());
  if (out.empty()) throw std::invalid_argument("no images in " + folder);
  return out;
}

std::vector<std::string> CoverMaterials::systemFonts() {
  namespace fs = std::filesystem;
  std::vector<std::string> out;
  for (const char* dir : {"/usr/share/fonts/truetype/dejavu"}) {
    if (!fs::is_directory(dir)) continue;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.path().extension() == ".ttf") out.push_back(e.path().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::string coverTitle(uint64_t seed, uint64_t index) {
  Rng rng(mix(mix(seed, index), 7));
  std::string t = word(rng, 1, 3);
  const int more = randomInt(rng, 0, 2);
  for (int i = 0; i < more; ++i) t.append(" ").append(word(rng, 1, 3));  // GCC 12 warns on " " + s
  return t;
}

cv::Mat makeCover(const CoverMaterials& m, uint64_t seed, uint64_t index, const CoverOptions& o) {
  if (o.width < 64 || o.height < 64) throw std::invalid_argument("makeCover: covers are at least 64x64");
  Rng rng(mix(seed, index));
  const cv::Size size(o.width, o.height);
  // Covers share source photos (10k covers from 1k photos), so every crop is a small, random
  // part of its photo (a fifth to a half of its side): two covers rarely show the same region
  // at the same scale, and when they do it is one tile of several.
  cv::Mat img = material(m, size, rng, 0.2, 0.5, 0.5);
  // A tint towards a random colour.
  const double keep = rng.uniform(0.65, 1.0);
  cv::addWeighted(img, keep, cv::Mat(size, CV_8UC3, randomColour(rng)), 1 - keep, 0, img);
  // Framed tiles.
  const int tiles = randomInt(rng, 2, 4);
  for (int i = 0; i < tiles; ++i) {
    const int w = randomInt(rng, o.width * 35 / 100, o.width * 65 / 100);
    const int h = randomInt(rng, o.height * 25 / 100, o.height * 45 / 100);
    const int x = randomInt(rng, 0, o.width - w), y = randomInt(rng, 0, o.height - h);
    material(m, cv::Size(w, h), rng, 0.2, 0.5).copyTo(img(cv::Rect(x, y, w, h)));
    cv::rectangle(img, cv::Rect(x, y, w, h), randomColour(rng), randomInt(rng, 2, 6));
  }
  // The title band and the text.
  const bool top = rng.uniform01() < 0.5;
  const int band_h = randomInt(rng, o.height * 18 / 100, o.height * 30 / 100);
  const int band_y =
      top ? randomInt(rng, 0, o.height / 10) : o.height - band_h - randomInt(rng, 0, o.height / 10);
  const cv::Rect band(0, band_y, o.width, band_h);
  const double opacity = rng.uniform(0.6, 1.0);
  cv::Mat region = img(band);
  cv::addWeighted(region, 1 - opacity, cv::Mat(region.size(), CV_8UC3, randomColour(rng)), opacity, 0,
                  region);
  cv::Scalar ink = randomColour(rng);
  const size_t title_font = size_t(rng.uniformInt(0, 1 << 20));
  const std::string title = coverTitle(seed, index);
  int th = randomInt(rng, o.height * 6 / 100, o.height * 11 / 100);
  while (th > 10 && m.textWidth(title, th, title_font) > o.width - 20) th = th * 9 / 10;
  const int tx = randomInt(rng, 8, std::max(8, o.width - 10 - m.textWidth(title, th, title_font)));
  m.drawText(img, title, cv::Point(tx, band_y + band_h / 2 + th / 3), th, ink, title_font);
  const std::string author = word(rng, 2, 3) + " " + word(rng, 2, 4);
  const size_t author_font = size_t(rng.uniformInt(0, 1 << 20));
  const int ah = randomInt(rng, o.height * 3 / 100, o.height * 5 / 100);
  const int ay = top ? o.height - randomInt(rng, o.height / 20, o.height / 8)
                     : randomInt(rng, o.height / 10, o.height / 5);
  m.drawText(img, author, cv::Point(randomInt(rng, 8, o.width / 3), ay), ah, randomColour(rng), author_font);
  return img;
}

void QueryOptions::check() const {
  if (width < 32 || height < 32) throw std::invalid_argument("QueryOptions: the photo is at least 32x32");
  if (!(min_area > 0 && min_area <= max_area && max_area <= 1))
    throw std::invalid_argument("QueryOptions: need 0 < min_area <= max_area <= 1");
  if (!(max_tilt_deg >= 0 && max_tilt_deg < 80))
    throw std::invalid_argument("QueryOptions: max_tilt_deg in [0, 80)");
  if (!(max_rotation_deg >= 0 && max_rotation_deg <= 180))
    throw std::invalid_argument("QueryOptions: max_rotation_deg in [0, 180]");
  if (!(glare_probability >= 0 && glare_probability <= 1))
    throw std::invalid_argument("QueryOptions: glare_probability in [0, 1]");
  if (max_blur < 0 || max_noise < 0) throw std::invalid_argument("QueryOptions: blur and noise >= 0");
  if (min_jpeg_quality < 1 || min_jpeg_quality > max_jpeg_quality || max_jpeg_quality > 100)
    throw std::invalid_argument("QueryOptions: need 1 <= min_jpeg_quality <= max_jpeg_quality <= 100");
}

SyntheticQuery makeQuery(const cv::Mat& cover, const CoverMaterials& m, uint64_t seed,
                         const QueryOptions& o) {
  o.check();
  if (cover.empty() || cover.type() != CV_8UC3)
    throw std::invalid_argument("makeQuery: the cover must be BGR");
  Rng rng(mix(seed, 0x51));
  const cv::Size frame(o.width, o.height);
  // Clutter: a background and a few other pictures lying around.
  cv::Mat background = material(m, frame, rng);
  const int pieces = randomInt(rng, 2, 4);
  for (int i = 0; i < pieces; ++i) {
    const int w = randomInt(rng, o.width / 5, o.width / 2), h = randomInt(rng, o.height / 5, o.height / 2);
    const int x = randomInt(rng, 0, o.width - w), y = randomInt(rng, 0, o.height - h);
    material(m, cv::Size(w, h), rng).copyTo(background(cv::Rect(x, y, w, h)));
  }

  // A pinhole camera looking at the tilted, rotated cover: corners in the cover's plane (unit =
  // its longer side), rotated in plane, tilted about an axis in the plane, 2 units away.
  const double w = cover.cols, h = cover.rows, unit = std::max(w, h);
  const std::array<cv::Point2d, 4> src = {cv::Point2d(-0.5, -0.5), cv::Point2d(w - 0.5, -0.5),
                                          cv::Point2d(w - 0.5, h - 0.5), cv::Point2d(-0.5, h - 0.5)};
  const double psi = rng.uniform(-o.max_rotation_deg, o.max_rotation_deg) * std::numbers::pi / 180;
  const double tilt = rng.uniform(0, o.max_tilt_deg) * std::numbers::pi / 180;
  const double axis = rng.uniform(0, 2 * std::numbers::pi);
  cv::Matx33d R;
  cv::Rodrigues(cv::Vec3d(std::cos(axis), std::sin(axis), 0) * tilt, R);
  const cv::Matx33d Rz(std::cos(psi), -std::sin(psi), 0, std::sin(psi), std::cos(psi), 0, 0, 0, 1);
  std::array<cv::Point2d, 4> q;
  for (int i = 0; i < 4; ++i) {
    const cv::Vec3d p =
        R * (Rz * cv::Vec3d((src[i].x - w / 2) / unit, (src[i].y - h / 2) / unit, 0)) + cv::Vec3d(0, 0, 2);
    q[i] = {p[0] / p[2], p[1] / p[2]};
  }
  auto area = [](const std::array<cv::Point2d, 4>& p) {
    double a = 0;
    for (int i = 0; i < 4; ++i) a += p[i].x * p[(i + 1) % 4].y - p[(i + 1) % 4].x * p[i].y;
    return std::abs(a) / 2;
  };
  double k = std::sqrt(rng.uniform(o.min_area, o.max_area) * frame.area() / area(q));
  double minx = 1e9, maxx = -1e9, miny = 1e9, maxy = -1e9;
  for (const cv::Point2d& p : q) {
    minx = std::min(minx, p.x), maxx = std::max(maxx, p.x);
    miny = std::min(miny, p.y), maxy = std::max(maxy, p.y);
  }
  // The whole cover stays in the frame (shrunk if the requested area would not fit).
  k = std::min({k, (o.width - 2) / (maxx - minx), (o.height - 2) / (maxy - miny)});
  const double tx = rng.uniform(-k * minx, o.width - 1 - k * maxx);
  const double ty = rng.uniform(-k * miny, o.height - 1 - k * maxy);
  std::vector<cv::Point2f> from, to;
  SyntheticQuery out;
  for (int i = 0; i < 4; ++i) {
    out.corners[size_t(i)] = {k * q[i].x + tx, k * q[i].y + ty};
    from.emplace_back(src[i]);
    to.emplace_back(out.corners[size_t(i)]);
  }
  out.H = cv::Matx33d(cv::getPerspectiveTransform(from, to));
  cv::Mat photo = warpImage(cover, out.H, frame, background);

  // Uneven light: a ramp across the frame, and perhaps glare on the cover.
  cv::Mat light(frame, CV_32F);
  const double dir = rng.uniform(0, 2 * std::numbers::pi), lo = rng.uniform(0.7, 1.0),
               hi = rng.uniform(1.0, 1.2);
  for (int y = 0; y < o.height; ++y)
    for (int x = 0; x < o.width; ++x) {
      const double t = ((x - o.width / 2.0) * std::cos(dir) + (y - o.height / 2.0) * std::sin(dir)) /
                           std::hypot(o.width, o.height) +
                       0.5;
      light.at<float>(y, x) = float(lo + (hi - lo) * t);
    }
  cv::Mat glare = cv::Mat::zeros(frame, CV_32F);
  if (rng.uniform01() < o.glare_probability) {
    const double a = rng.uniform01(), b = rng.uniform01();  // a point on the cover
    const cv::Point2d top = out.corners[0] + (out.corners[1] - out.corners[0]) * a;
    const cv::Point2d bottom = out.corners[3] + (out.corners[2] - out.corners[3]) * a;
    const cv::Point2d c = top + (bottom - top) * b;
    const double sigma = rng.uniform(0.04, 0.12) * std::min(o.width, o.height),
                 amplitude = rng.uniform(80, 200);
    for (int y = 0; y < o.height; ++y)
      for (int x = 0; x < o.width; ++x) {
        const double d2 = (x - c.x) * (x - c.x) + (y - c.y) * (y - c.y);
        glare.at<float>(y, x) = float(amplitude * std::exp(-d2 / (2 * sigma * sigma)));
      }
  }
  cv::Mat f;
  photo.convertTo(f, CV_32FC3);
  std::vector<cv::Mat> channels;
  cv::split(f, channels);
  for (cv::Mat& ch : channels) ch = ch.mul(light) + glare;
  cv::merge(channels, f);
  f.convertTo(photo, CV_8UC3);  // saturating

  Degradation d;
  d.gain = rng.uniform(0.75, 1.2);
  d.bias = rng.uniform(-20, 20);
  d.blur_sigma = rng.uniform(0, o.max_blur);
  d.noise_sigma = rng.uniform(0, o.max_noise);
  d.jpeg_quality = randomInt(rng, o.min_jpeg_quality, o.max_jpeg_quality);
  d.seed = rng.next();
  out.image = degrade(photo, d);
  return out;
}

}  // namespace jaguar::synth
