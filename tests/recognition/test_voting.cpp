// Issue 9's gain, guarded on generated data: covers photographed small, tilted and in clutter
// (tools/synth, procedural textures) are recognised far more often with descriptor-level voting
// than with the paper's Fisher-vector shortlist, with no wrong answers in either mode.
#include <gtest/gtest.h>

#include <cstdio>
#include <functional>
#include <opencv2/imgcodecs.hpp>

#include "index_builder/builder.hpp"
#include "recognition/recognizer.hpp"
#include "tests/support/generated_index.hpp"
#include "tests/support/temp_folder.hpp"
#include "tools/synth/dataset.hpp"

namespace jaguar {
namespace {

constexpr int kCovers = 40, kQueries = 24;

class VotingTest : public test::TempFolderTest {
 protected:
  // Covers makeCover(materials, set, first + i) for i < count, written as <prefix><i>.png with
  // id <prefix><i>.
  std::vector<ImageSource> writeCovers(const synth::CoverMaterials& materials, uint64_t set, int count,
                                       uint64_t first = 0, const std::string& prefix = "cover") const {
    std::vector<ImageSource> out;
    for (int i = 0; i < count; ++i) {
      const std::string p = path(prefix + std::to_string(i) + ".png");
      cv::imwrite(p, synth::makeCover(materials, set, first + uint64_t(i)));
      out.push_back({prefix + std::to_string(i), "Cover", p});
    }
    return out;
  }
  // The index (test::smallIndexOptions, OpenCV SIFT) of writeCovers(materials, set, count).
  IndexFile coverIndex(const synth::CoverMaterials& materials, uint64_t set, int count) const {
    const std::vector<ImageSource> sources = writeCovers(materials, set, count);
    IndexBuildOptions options = test::smallIndexOptions();
    IndexBackend backend("cpu", options.sift);
    writeIndex(path("index.jgi"), buildIndex(sources, options, backend, {}, [](const std::string&) {}));
    return IndexFile::open(path("index.jgi"));
  }

  // Photos of covers makeCover(materials, set, (j * stride) % covers) for j < queries
  // (makeQuery with `q` and seed first_seed + j; `look`, when given, changes each cover first).
  struct Photos {
    uint64_t set = 0;
    int covers = 0, queries = 0, stride = 7;
    uint64_t first_seed = 0;
    synth::QueryOptions q;
    std::function<cv::Mat(const cv::Mat&)> look;
  };
  struct Tally {
    int correct = 0, wrong = 0;
    int equalised = 0;  // answers found by an equalised retry
    int fisher = 0;     // answers found by the Fisher retry (voting, RecognizeOptions::fisher_retry)
  };
  // Every photo recognised once with each of `variants` (at their K): what each answered.
  static std::vector<Tally> tally(Recognizer& recognizer, const synth::CoverMaterials& materials,
                                  const Photos& p, const std::vector<RecognizeOptions>& variants) {
    std::vector<Tally> out(variants.size());
    for (int j = 0; j < p.queries; ++j) {
      const int shown = (j * p.stride) % p.covers;
      const cv::Mat cover = synth::makeCover(materials, p.set, uint64_t(shown));
      const synth::SyntheticQuery sq =
          synth::makeQuery(p.look ? p.look(cover) : cover, materials, p.first_seed + uint64_t(j), p.q);
      for (size_t m = 0; m < variants.size(); ++m) {
        const Recognition r = recognizer.recognize(sq.image, variants[m]);
        EXPECT_EQ(r.mode, r.fisher ? RecognitionMode::Paper : variants[m].shortlist.mode);
        EXPECT_TRUE(!r.fisher || (r.match && variants[m].retry.fisher));
        if (!r.match) continue;
        r.match->id == "cover" + std::to_string(shown) ? ++out[m].correct : ++out[m].wrong;
        out[m].equalised += r.equalised;
        out[m].fisher += r.fisher;
      }
    }
    return out;
  }
};

TEST_F(VotingTest, BeatsThePaperShortlistOnCoversInClutter) {
  const synth::CoverMaterials materials({}, {});  // procedural textures, Hershey fonts
  const IndexFile index = coverIndex(materials, 3, kCovers);
  ASSERT_NE(index.vocabulary(), nullptr);
  Recognizer recognizer(index, nullptr);

  // The cover fills 15-30% of a cluttered frame, up to 50 degrees of tilt.
  synth::QueryOptions q;
  q.min_area = 0.15;
  q.max_area = 0.3;
  q.max_tilt_deg = 50;
  // Paper, voting with checked votes and both re-rankings (the default), plain tf-idf voting,
  // checked votes without the re-rankings (the spatial one needs the geometric one's bins),
  // checked votes without the spatial re-ranking.
  constexpr int kModes = 5;
  std::vector<RecognizeOptions> variants(kModes);
  for (int m = 0; m < kModes; ++m) {
    RecognizeOptions& o = variants[size_t(m)];
    o.shortlist.mode = m == 0 ? RecognitionMode::Paper : RecognitionMode::Voting;
    o.shortlist.checked_votes = m != 2;
    o.shortlist.votes.geometry = m != 3;
    if (m == 4) o.shortlist.votes.spatial = 0;
    o.shortlist.k = 1;
  }
  const std::vector<Tally> t = tally(recognizer, materials, {3, kCovers, kQueries, 7, 1000, q, {}}, variants);
  std::printf(
      "top-1 at K = 1 of %d cluttered queries among %d covers: paper %d, voting %d, unchecked tf-idf voting "
      "%d, voting without re-ranking %d, without the spatial one %d (wrong: %d, %d, %d, %d, %d; by the "
      "Fisher retry: %d, %d, %d, %d)\n",
      kQueries, kCovers, t[0].correct, t[1].correct, t[2].correct, t[3].correct, t[4].correct, t[0].wrong,
      t[1].wrong, t[2].wrong, t[3].wrong, t[4].wrong, t[1].fisher, t[2].fisher, t[3].fisher, t[4].fisher);
  for (int m = 0; m < kModes; ++m) EXPECT_EQ(t[size_t(m)].wrong, 0) << m;
  // Voting well above the paper's shortlist and no worse than any variant with a part off (the
  // test prints each count).
  EXPECT_GE(t[1].correct, t[0].correct + kQueries / 3);
  EXPECT_GE(t[1].correct, kQueries * 5 / 6);
  EXPECT_GE(t[1].correct, t[2].correct);
  EXPECT_GE(t[1].correct, t[3].correct);
  EXPECT_GE(t[1].correct, t[4].correct);
}

// The spatial re-ranking (CheckedVoteOptions::spatial) where the votes alone are weakest:
// covers filling 5-10% of a cluttered frame, under up to 60 degrees of tilt, among 60 covers.
TEST_F(VotingTest, SpatialRerankingFindsSmallCoversInClutter) {
  constexpr int kSmallCovers = 60, kSmallQueries = 30;
  const synth::CoverMaterials materials({}, {});
  const IndexFile index = coverIndex(materials, 7, kSmallCovers);
  Recognizer recognizer(index, nullptr);
  synth::QueryOptions q;
  q.min_area = 0.05;
  q.max_area = 0.1;
  q.max_tilt_deg = 60;
  // Votes checked by descriptors (an index without signatures), without and with the spatial
  // re-ranking; then the default: checked by signatures, which find these covers' votes
  // without it.
  RecognizeOptions without, with, signed_votes;
  without.shortlist.k = with.shortlist.k = signed_votes.shortlist.k = 1;
  without.shortlist.votes.signatures = with.shortlist.votes.signatures = false;
  without.shortlist.votes.spatial = 0;
  const std::vector<Tally> t = tally(recognizer, materials, {7, kSmallCovers, kSmallQueries, 11, 3000, q, {}},
                                     {without, with, signed_votes});
  std::printf(
      "small covers in clutter, top-1 at K = 1 of %d among %d, votes checked by descriptors: %d without the "
      "spatial re-ranking, %d with (wrong: %d, %d; by the Fisher retry: %d, %d); by signatures: %d (wrong "
      "%d)\n",
      kSmallQueries, kSmallCovers, t[0].correct, t[1].correct, t[0].wrong, t[1].wrong, t[0].fisher,
      t[1].fisher, t[2].correct, t[2].wrong);
  EXPECT_EQ(t[1].wrong, 0);
  EXPECT_EQ(t[2].wrong, 0);
  // A gain beyond one query's chance (the counts are printed above).
  EXPECT_GE(t[1].correct, t[0].correct + 2);
  EXPECT_GE(t[2].correct, t[1].correct);
}

// The equalised retries (RecognizeOptions::equalised_retry_scales) where they pay: dark,
// low-contrast covers (a quarter of their contrast, like a DVD behind its tinted case) filling
// 10-25% of a cluttered frame, whose features lose the frame's 1000 strongest to the clutter's.
TEST_F(VotingTest, TheEqualisedRetriesFindDarkCoversInClutter) {
  constexpr int kDarkCovers = 40, kDarkQueries = 20;
  const synth::CoverMaterials materials({}, {});
  const IndexFile index = coverIndex(materials, 11, kDarkCovers);
  Recognizer recognizer(index, nullptr);
  synth::QueryOptions q;
  q.min_area = 0.1;
  q.max_area = 0.25;
  const auto dark = [](const cv::Mat& cover) {
    cv::Mat out;
    cover.convertTo(out, -1, 0.25, 0);
    return out;
  };
  RecognizeOptions without, with;
  without.shortlist.k = with.shortlist.k = 1;
  without.retry.equalised_scales.clear();
  without.retry.fisher = with.retry.fisher = false;  // the equalised tries' gain alone
  const std::vector<Tally> t =
      tally(recognizer, materials, {11, kDarkCovers, kDarkQueries, 7, 5000, q, dark}, {without, with});
  std::printf(
      "dark covers in clutter, top-1 at K = 1 of %d among %d: %d without the equalised retries, %d with "
      "(wrong: %d, %d), %d answered equalised\n",
      kDarkQueries, kDarkCovers, t[0].correct, t[1].correct, t[0].wrong, t[1].wrong, t[1].equalised);
  EXPECT_EQ(t[0].equalised, 0);
  EXPECT_EQ(t[1].wrong, 0);
  EXPECT_EQ(t[1].correct, t[0].correct + t[1].equalised) << "only equalised tries gained";
  // Most dark covers are found only by the equalised tries (the counts are printed above).
  EXPECT_GE(t[1].correct, t[0].correct + 4);
}

TEST_F(VotingTest, IndexWithoutVocabularyFallsBackToThePaperShortlist) {
  const synth::CoverMaterials materials({}, {});
  const std::vector<ImageSource> sources = writeCovers(materials, 4, 4);
  IndexBuildOptions options = test::smallIndexOptions();
  options.voting = false;
  IndexBackend backend("cpu", options.sift);
  IndexContents contents = buildIndex(sources, options, backend, {}, [](const std::string&) {});
  writeIndex(path("index.jgi"), contents);
  const IndexFile plain = IndexFile::open(path("index.jgi"));
  EXPECT_EQ(plain.vocabulary(), nullptr);
  Recognizer recognizer(plain, nullptr);
  const cv::Mat cover = cv::imread(sources[2].path);
  Recognition r = recognizer.recognize(cover);  // default mode: voting
  EXPECT_EQ(r.mode, RecognitionMode::Paper);
  ASSERT_TRUE(r.match);
  EXPECT_EQ(r.match->id, "cover2");

  // jaguar-index vocab: the same index with a vocabulary, from its own descriptors.
  IndexContents loaded = plain.load();
  VocabularyOptions v;
  v.branching = 4;
  v.depth = 3;
  buildVocabulary(loaded, v, {}, {});
  writeIndex(path("voting.jgi"), loaded);
  const IndexFile voting = IndexFile::open(path("voting.jgi"));
  ASSERT_NE(voting.vocabulary(), nullptr);
  EXPECT_EQ(voting.vocabulary()->branching(), 4);
  for (size_t i = 0; i < voting.size(); ++i) EXPECT_EQ(voting.words(i).size(), voting.keypoints(i).size());
  Recognizer voter(voting, nullptr);
  r = voter.recognize(cover);
  EXPECT_EQ(r.mode, RecognitionMode::Voting);
  ASSERT_TRUE(r.match);
  EXPECT_EQ(r.match->id, "cover2");
  ASSERT_FALSE(r.candidates.empty());
  EXPECT_GT(r.candidates[0].score, 0.3f);

  // Adding and removing references keeps the inverted file in step.
  removeReferences(loaded, {"cover2"});
  writeIndex(path("removed.jgi"), loaded);
  const IndexFile removed = IndexFile::open(path("removed.jgi"));
  ASSERT_NE(removed.invertedFile(), nullptr);
  EXPECT_EQ(removed.invertedFile()->rows(), 3u);
  Recognizer after(removed, nullptr);
  r = after.recognize(cover);
  EXPECT_FALSE(r.match && r.match->id == "cover2");
}

}  // namespace
}  // namespace jaguar

namespace jaguar {
namespace {

// Tilted views (IndexBuildOptions::tilt_views): covers photographed at steep angles are found
// more often, and the setting survives the file and reaches additions.
TEST_F(VotingTest, TiltedViewsHelpSteepPhotosAndStayInTheIndex) {
  constexpr int kTiltCovers = 30, kTiltQueries = 24;
  const synth::CoverMaterials materials({}, {});
  const std::vector<ImageSource> sources = writeCovers(materials, 5, kTiltCovers);
  IndexBuildOptions options = test::smallIndexOptions();
  IndexBackend backend("cpu", options.sift);
  int correct[2] = {0, 0};
  size_t features[2] = {0, 0};
  for (int v = 0; v < 2; ++v) {
    options.tilt_views = v == 0 ? 0 : 4;
    const std::string file = path("index" + std::to_string(v) + ".jgi");
    writeIndex(file, buildIndex(sources, options, backend, {}, [](const std::string&) {}));
    const IndexFile index = IndexFile::open(file);
    EXPECT_EQ(index.tiltViews(), options.tilt_views);
    for (size_t r = 0; r < index.size(); ++r) {
      features[v] += index.keypoints(r).size();
      for (const Keypoint& k : index.keypoints(r)) {  // mapped back inside the reference
        ASSERT_GE(k.x, 0);
        ASSERT_LE(k.x, float(index.reference(r).width - 1));
      }
    }
    Recognizer recognizer(index, nullptr);
    synth::QueryOptions q;
    q.min_area = 0.2;
    q.max_area = 0.4;
    q.max_tilt_deg = 70;
    for (int j = 0; j < kTiltQueries; ++j) {
      const int shown = (j * 7) % kTiltCovers;
      const synth::SyntheticQuery sq =
          synth::makeQuery(synth::makeCover(materials, 5, uint64_t(shown)), materials, 2000 + uint64_t(j), q);
      // The views alone: the retries find some steep views without them.
      RecognizeOptions o = RecognizeOptions{}.withoutRetries();
      o.shortlist.k = 1;
      const Recognition r = recognizer.recognize(sq.image, o);
      if (r.match) {
        EXPECT_EQ(r.match->id, "cover" + std::to_string(shown)) << "query " << j;
        correct[v] += r.match->id == "cover" + std::to_string(shown);
      }
    }
  }
  std::printf(
      "steep cluttered queries (tilt up to 70 degrees), top-1 of %d: %d without tilted views, %d with 4 "
      "(%zu and %zu reference features)\n",
      kTiltQueries, correct[0], correct[1], features[0], features[1]);
  EXPECT_GT(features[1], 2 * features[0]);
  // The tilted views find a quarter of the queries more (the counts are printed above).
  EXPECT_GE(correct[1], correct[0] + kTiltQueries / 4);
  EXPECT_GE(correct[1], kTiltQueries * 5 / 6);

  // jaguar-index add: an addition gets the index's views too.
  IndexContents contents = IndexFile::open(path("index1.jgi")).load();
  EXPECT_EQ(contents.tilt_views, 4);
  const cv::Mat extra = synth::makeCover(materials, 5, 99);
  OpenCvSift sift(contents.model.features.sift);
  const ReferenceEntry plain = makeReferenceEntry("extra", "Extra", extra, sift);
  const ReferenceEntry tilted = makeReferenceEntry("extra", "Extra", extra, sift, contents.tilt_views);
  EXPECT_GT(tilted.keypoints.size(), 2 * plain.keypoints.size());
  EXPECT_THROW(makeReferenceEntry("x", "X", extra, sift, kMaxTiltViews + 1), std::invalid_argument);

  // The CPU extractor is cloned to extract the views in parallel; an extractor that cannot be
  // cloned (as the device's) takes them one after another. Both give the same entry.
  struct Sequential : FeatureExtractor {
    OpenCvSift inner;
    explicit Sequential(const SiftOptions& o) : inner(o) {}
    Features extract(const cv::Mat& image) override { return inner.extract(image); }
    std::string name() const override { return inner.name(); }
    const SiftOptions& options() const override { return inner.options(); }
  } sequential(contents.model.features.sift);
  const ReferenceEntry one_by_one =
      makeReferenceEntry("extra", "Extra", extra, sequential, contents.tilt_views);
  ASSERT_EQ(one_by_one.keypoints.size(), tilted.keypoints.size());
  for (size_t i = 0; i < tilted.keypoints.size(); ++i) {
    EXPECT_EQ(one_by_one.keypoints[i].x, tilted.keypoints[i].x) << i;
    EXPECT_EQ(one_by_one.keypoints[i].angle, tilted.keypoints[i].angle) << i;
  }
  EXPECT_EQ(cv::norm(one_by_one.descriptors, tilted.descriptors, cv::NORM_INF), 0.0);
}

// jaguar-index merge: the references of an index built apart (here without a vocabulary) join
// an index with one, are quantised in its vocabulary, and are recognised by voting.
TEST_F(VotingTest, MergedReferencesAreQuantisedAndRecognised) {
  const synth::CoverMaterials materials({}, {});
  IndexBuildOptions options = test::smallIndexOptions();
  IndexBackend backend("cpu", options.sift);
  const auto quiet = [](const std::string&) {};
  IndexContents index = buildIndex(writeCovers(materials, 3, 8, 0, "base"), options, backend, {}, quiet);
  options.voting = false;
  IndexContents other = buildIndex(writeCovers(materials, 3, 4, 100, "extra"), options, backend, {}, quiet);
  ASSERT_TRUE(other.vocabulary.empty());

  IndexContents tilted = other;
  tilted.tilt_views = 2;
  EXPECT_THROW(checkMergeable(index, tilted, ExtractorPolicy::RequireSame, "a", "b"), std::invalid_argument);
  IndexContents other_sift = other;
  other_sift.model.features.sift.contrast_threshold = 0.03;
  EXPECT_THROW(checkMergeable(index, other_sift, ExtractorPolicy::AllowOther, "a", "b"),
               std::invalid_argument);
  checkMergeable(index, other, ExtractorPolicy::RequireSame, "a", "b");
  addReferences(index, other.references, *backend.encoder(index.model));
  EXPECT_THROW(addReferences(index, other.references, *backend.encoder(index.model)), std::invalid_argument);
  writeIndex(path("merged.jgi"), index);

  const IndexFile merged = IndexFile::open(path("merged.jgi"));
  ASSERT_EQ(merged.size(), 12u);
  EXPECT_EQ(merged.words(11).size(), merged.keypoints(11).size());
  Recognizer recognizer(merged, nullptr);
  synth::QueryOptions q;
  q.min_area = 0.3;
  q.max_area = 0.5;
  q.max_tilt_deg = 30;
  for (int i = 0; i < 4; ++i) {
    const synth::SyntheticQuery sq =
        synth::makeQuery(synth::makeCover(materials, 3, 100 + uint64_t(i)), materials, 500 + uint64_t(i), q);
    const Recognition r = recognizer.recognize(sq.image, RecognizeOptions{});
    EXPECT_EQ(r.mode, RecognitionMode::Voting);
    ASSERT_TRUE(r.match) << i;
    EXPECT_EQ(r.match->id, "extra" + std::to_string(i));
  }
}

}  // namespace
}  // namespace jaguar
