#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <opencv2/imgcodecs.hpp>

#include "index_builder/builder.hpp"
#include "retrieval/search.hpp"
#include "tests/support/generated_index.hpp"
#include "tests/support/temp_folder.hpp"
#include "tools/synth/synthetic_image.hpp"

namespace jaguar {
namespace {

namespace fs = std::filesystem;

class BuilderTest : public test::TempFolderTest {
 protected:
  static synth::TextureOptions cover(uint64_t seed) { return test::coverTexture(seed); }
  // A generated cover (distinct per seed) written as an image file.
  std::string writeCover(const std::string& name, uint64_t seed) const {
    const synth::TextureOptions t = cover(seed);
    const std::string p = path(name);
    fs::create_directories(fs::path(p).parent_path());
    EXPECT_TRUE(cv::imwrite(p, synth::makeTexturedImage(t)));
    return p;
  }
};

TEST_F(BuilderTest, ListsAFolderRecursivelyWithRelativeIds) {
  writeCover("covers/a.jpg", 1);
  writeCover("covers/sub/b.png", 2);
  std::ofstream(path("covers/notes.txt")) << "not an image";
  const auto list = listImages(path("covers"));
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[0].id, "a");
  EXPECT_EQ(list[0].name, "a.jpg");
  EXPECT_EQ(list[1].id, "sub/b");
  EXPECT_EQ(list[1].name, "b.png");
  EXPECT_THROW(listImages(path("nowhere")), std::invalid_argument);
}

TEST_F(BuilderTest, ReadsACsvWithHeaderQuotesAndRelativePaths) {
  writeCover("set/img/x.jpg", 3);
  std::ofstream(path("set/list.csv")) << "id,name,path\r\n"
                                         "x1,\"Title, with comma\",img/x.jpg\n"
                                         "x2,\"Say \"\"hi\"\"\",img/x.jpg\n";
  const auto list = listImages(path("set/list.csv"));
  ASSERT_EQ(list.size(), 2u);
  EXPECT_EQ(list[0].id, "x1");
  EXPECT_EQ(list[0].name, "Title, with comma");
  EXPECT_EQ(list[1].name, "Say \"hi\"");
  EXPECT_EQ(fs::path(list[0].path), fs::path(path("set")) / "img/x.jpg");

  std::ofstream(path("set/dup.csv")) << "a,A,img/x.jpg\na,B,img/x.jpg\n";
  try {
    listImages(path("set/dup.csv"));
    FAIL() << "duplicate ids accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("duplicate id \"a\""), std::string::npos) << e.what();
  }
  std::ofstream(path("set/bad.csv")) << "a,A\n";
  EXPECT_THROW(listImages(path("set/bad.csv")), std::invalid_argument);
}

TEST_F(BuilderTest, SkipsUnreadableImagesAndKeepsFeaturelessOnesUnsearchable) {
  std::vector<ImageSource> sources = {{"good", "good.jpg", writeCover("good.jpg", 104)},
                                      {"missing", "missing.jpg", path("missing.jpg")},
                                      {"broken", "broken.jpg", path("broken.jpg")},
                                      {"flat", "flat.png", path("flat.png")},
                                      {"tiny", "tiny.png", path("tiny.png")}};
  std::ofstream(path("broken.jpg")) << "this is not a JPEG";
  cv::imwrite(path("flat.png"), cv::Mat(200, 200, CV_8UC3, cv::Scalar(90, 120, 30)));
  cv::imwrite(path("tiny.png"), cv::Mat(8, 8, CV_8UC1, cv::Scalar(3)));
  OpenCvSift sift;
  std::vector<std::string> problems;
  size_t last_done = 0;
  const auto entries = extractReferences(
      sources, sift, 2, [&](size_t d, size_t) { last_done = d; }, problems);
  EXPECT_EQ(last_done, sources.size());
  ASSERT_EQ(entries.size(), 2u);
  EXPECT_EQ(entries[0].info.id, "good");
  EXPECT_TRUE(entries[0].info.searchable);
  EXPECT_GT(entries[0].keypoints.size(), 50u);
  EXPECT_EQ(entries[0].info.width, 240);
  EXPECT_EQ(entries[1].info.id, "flat");
  EXPECT_FALSE(entries[1].info.searchable);
  ASSERT_EQ(problems.size(), 4u) << ::testing::PrintToString(problems);
  for (const char* name : {"missing.jpg", "broken.jpg", "flat.png", "tiny.png"}) {
    EXPECT_TRUE(std::any_of(problems.begin(), problems.end(), [&](const std::string& p) {
      return p.find(name) != std::string::npos;
    })) << name;
  }
}

// Every phase of a build reports its progress under its own name, in order, each to the end.
TEST_F(BuilderTest, EveryPhaseReportsProgressUnderItsName) {
  std::vector<ImageSource> sources;
  for (int i = 0; i < 4; ++i)
    sources.push_back(
        {"cover" + std::to_string(i), "c.jpg", writeCover("p" + std::to_string(i) + ".jpg", 300 + i)});
  IndexBuildOptions options = test::smallIndexOptions();
  options.voting = true;
  IndexBackend backend("cpu", options.sift);
  struct Phase {
    std::string name, unit;
    size_t calls = 0, last_done = 0, last_total = 0;
  };
  auto phases = std::make_shared<std::vector<Phase>>();
  const PhaseProgress progress = [phases](const std::string& name, const std::string& unit) -> ProgressFn {
    phases->push_back({name, unit});
    const size_t at = phases->size() - 1;
    return [phases, at](size_t done, size_t total) {
      Phase& p = (*phases)[at];
      EXPECT_LE(done, total) << p.name;
      EXPECT_GE(done, p.last_done) << p.name;
      ++p.calls;
      p.last_done = done;
      p.last_total = total;
    };
  };
  buildIndex(sources, options, backend, progress, [](const std::string&) {});
  const std::vector<std::pair<std::string, std::string>> expected = {
      {"extracting", "images"},
      {"training the GMM", "EM iterations"},
      {"encoding Fisher vectors", "references"},
      {"training the vocabulary", "descriptors"},
      {"quantising", "references"}};
  ASSERT_EQ(phases->size(), expected.size());
  for (size_t i = 0; i < expected.size(); ++i) {
    const Phase& p = (*phases)[i];
    EXPECT_EQ(p.name, expected[i].first);
    EXPECT_EQ(p.unit, expected[i].second);
    EXPECT_GT(p.calls, 0u) << p.name;
    EXPECT_EQ(p.last_done, p.last_total) << p.name << " ends at its total";
    EXPECT_GT(p.last_total, 0u) << p.name;
  }
  EXPECT_EQ((*phases)[0].last_total, sources.size());
  EXPECT_EQ((*phases)[2].last_total, sources.size());
  EXPECT_EQ((*phases)[4].last_total, sources.size());
}

// Build -> save -> load -> search: every reference, photographed (warped), finds itself.
TEST_F(BuilderTest, BuildSaveLoadSearchRoundTrip) {
  std::vector<ImageSource> sources;
  for (int i = 0; i < 12; ++i)
    sources.push_back(
        {"cover" + std::to_string(i), "c.jpg", writeCover("c" + std::to_string(i) + ".jpg", 100 + i)});
  const IndexBuildOptions options = test::smallIndexOptions();
  IndexBackend backend("cpu", options.sift);
  std::vector<std::string> log;
  const IndexContents built =
      buildIndex(sources, options, backend, {}, [&](const std::string& line) { log.push_back(line); });
  ASSERT_EQ(built.references.size(), sources.size());
  writeIndex(path("index.jgi"), built);
  const IndexFile f = IndexFile::open(path("index.jgi"));
  ASSERT_EQ(f.size(), sources.size());
  EXPECT_EQ(f.model().features.extractor, "opencv-sift");

  CpuFisherEncoder encoder(f.model());
  OpenCvSift sift;
  CpuExactSearch exact(f.fisherVectors());
  LshIndex lsh = LshIndex::borrow(f.lshBytes(), f.fisherVectors());
  for (int i = 0; i < 12; ++i) {
    synth::WarpOptions warp;
    warp.min_scale = 0.8;
    warp.max_scale = 1.25;
    warp.seed = 200 + uint64_t(i);
    const synth::WarpedPair pair = synth::makeWarpedPair(cover(100 + uint64_t(i)), warp, {});
    const std::vector<float> q = encoder.encode(sift.extract(pair.query).descriptors);
    const Eigen::Map<const RowMatrixF> query(q.data(), 1, Eigen::Index(q.size()));
    EXPECT_EQ(exact.search(query, 1).row(0, 0), i) << "exact, cover " << i;
    EXPECT_EQ(lsh.search(query, 1).row(0, 0), i) << "lsh, cover " << i;
  }
}

// add and remove give the same index (vectors, tables, search results) as a rebuild.
TEST_F(BuilderTest, AddAndRemoveEqualARebuild) {
  OpenCvSift sift;
  std::vector<ImageSource> sources;
  for (int i = 0; i < 10; ++i)
    sources.push_back({"r" + std::to_string(i), "r", writeCover("r" + std::to_string(i) + ".jpg", 300 + i)});
  std::vector<std::string> problems;
  const std::vector<ReferenceEntry> all = extractReferences(sources, sift, 1, {}, problems);
  ASSERT_EQ(all.size(), 10u);
  std::vector<cv::Mat> descriptors;
  for (const ReferenceEntry& e : all) descriptors.push_back(e.descriptors);
  EncodingTrainingOptions training;
  training.pca_dims = 16;
  training.gmm.components = 4;
  const EncodingModel model = trainEncodingModel(descriptors, FeatureSettings::of(sift), training);
  CpuFisherEncoder encoder(model);
  LshParams lsh;
  lsh.tables = 6;

  // A rebuild of the tables keeps the centre the index was first hashed around (updates do not
  // move it: pipeline/lsh.hpp).
  std::vector<float> centre;
  auto make = [&](const std::vector<size_t>& which) {
    IndexContents c;
    c.model = model;
    for (size_t i : which) c.references.push_back(all[i]);
    c.fisher = encodeReferences(encoder, c.references);
    const VectorSet v{c.fisher.data(), c.fisher.rows(), int(c.fisher.cols())};
    if (centre.empty()) {
      c.lsh = buildLshTables(c.fisher, lsh);
      const auto kept = LshIndex::borrow(c.lsh, v).center();
      centre.assign(kept.begin(), kept.end());
    } else {
      c.lsh = LshIndex(v, lsh, centre).serialize();
    }
    return c;
  };
  IndexContents updated = make({0, 1, 2, 3, 4, 5});
  std::vector<ReferenceEntry> more(all.begin() + 6, all.end());
  addReferences(updated, more, encoder);
  removeReferences(updated, {"r1", "r4"});
  const IndexContents rebuilt = make({0, 2, 3, 5, 6, 7, 8, 9});
  ASSERT_EQ(updated.references.size(), rebuilt.references.size());
  for (size_t i = 0; i < rebuilt.references.size(); ++i)
    EXPECT_EQ(updated.references[i].info.id, rebuilt.references[i].info.id);
  EXPECT_EQ((updated.fisher - rebuilt.fisher).norm(), 0.0f);
  EXPECT_EQ(updated.lsh, rebuilt.lsh);
  EXPECT_THROW(removeReferences(updated, {"no-such-id"}), std::invalid_argument);
  EXPECT_THROW(addReferences(updated, {all[0]}, encoder), std::invalid_argument);  // id r0 exists
  EXPECT_EQ(updated.references.size(), rebuilt.references.size());
}

// Online adds through the journal serve what a rewrite would: the same rows, words, Fisher
// vectors, LSH tables and inverted file. A torn last append is ignored and the next append
// continues after the last whole one; a rewrite folds the journal in, and a journal left
// beside a newer file (a crash between the rename and the removal) is ignored.
TEST_F(BuilderTest, JournalledAddsServeWhatARewriteWould) {
  std::vector<cv::Mat> images;
  for (uint64_t seed = 700; seed < 705; ++seed) images.push_back(synth::makeTexturedImage(cover(seed)));
  const IndexFile base = test::writeIndexOf(fs::path(path("journal")), {images[0], images[1], images[2]});
  ASSERT_TRUE(base.vocabulary());
  OpenCvSift sift;
  CpuFisherEncoder encoder(base.model());
  std::vector<ReferenceEntry> added;
  for (int i = 3; i < 5; ++i)
    added.push_back(
        makeReferenceEntry("added" + std::to_string(i), "Added", images[size_t(i)], sift, base.tiltViews()));

  IndexContents rewrite = base.load();
  addReferences(rewrite, added, encoder);
  appendReferences(base, added, encoder);
  const IndexFile journalled = IndexFile::open(base.path());
  EXPECT_EQ(journalled.journalReferences(), 2u);
  const auto same = [&](const IndexFile& f, size_t expect_rows) {
    const IndexContents c = f.load();
    ASSERT_EQ(c.references.size(), expect_rows);
    for (size_t i = 0; i < expect_rows; ++i) {
      const ReferenceEntry &a = c.references[i], &b = rewrite.references[i];
      EXPECT_EQ(a.info.id, b.info.id);
      EXPECT_EQ(a.words, b.words) << a.info.id;
      ASSERT_EQ(a.keypoints.size(), b.keypoints.size());
      EXPECT_EQ(a.signatures.size(), a.keypoints.size()) << a.info.id;
      EXPECT_EQ(a.signatures, b.signatures) << a.info.id;
      EXPECT_EQ(cv::norm(a.descriptors, b.descriptors, cv::NORM_L1), 0.0) << a.info.id;
    }
    EXPECT_EQ((c.fisher - rewrite.fisher.topRows(Eigen::Index(expect_rows))).norm(), 0.0f);
    if (expect_rows == rewrite.references.size()) {
      EXPECT_EQ(c.lsh, rewrite.lsh);
      EXPECT_EQ(c.inverted, rewrite.inverted);
    }
  };
  same(journalled, 5);
  EXPECT_THROW(appendReferences(base, {added[0]}, encoder), std::runtime_error) << "an IndexFile of before";

  // The last append torn: its reference is not served; the next append follows the whole ones.
  const std::string journal = journalPath(base.path());
  fs::resize_file(journal, fs::file_size(journal) - 10);
  const IndexFile torn = IndexFile::open(base.path());
  EXPECT_EQ(torn.journalReferences(), 1u);
  EXPECT_NE(torn.journalProblem().find("are an add cut short"), std::string::npos) << torn.journalProblem();
  same(torn, 4);
  appendReferences(torn, {added[1]}, encoder);
  same(IndexFile::open(base.path()), 5);
  same(torn.refreshed(), 5);  // the journal read again, the file's mapping shared

  // A rewrite folds the journal in and removes it; an old journal put back is ignored.
  const std::string kept = path("kept.adds");
  fs::copy_file(journal, kept);
  writeIndex(base.path(), IndexFile::open(base.path()).load());
  EXPECT_FALSE(fs::exists(journal));
  fs::copy_file(kept, journal);
  const IndexFile folded = IndexFile::open(base.path());
  EXPECT_EQ(folded.journalReferences(), 0u);
  EXPECT_NE(folded.journalProblem().find("extends another version"), std::string::npos)
      << folded.journalProblem();
  same(folded, 5);

  // The next add keeps the stale journal aside and starts a new one. A damaged record that is
  // not the last is an error that names it.
  std::vector<ReferenceEntry> two = {added[0], added[1]};
  two[0].info.id = "again3";
  two[1].info.id = "again4";
  appendReferences(folded, two, encoder);
  EXPECT_EQ(fs::file_size(journal + ".stale"), fs::file_size(kept));
  EXPECT_EQ(IndexFile::open(base.path()).journalReferences(), 2u);
  {
    std::fstream f(journal, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(32 + 16 + 4);  // inside the first record's id
    f.put('#');
  }
  try {
    IndexFile::open(base.path());
    FAIL() << "a damaged journal record was served";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("record 1: corrupted"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace jaguar
