// Recognizer's shortlist step: which references a frame's features are verified against, by
// voting in the vocabulary's inverted file or by the paper's Fisher vector.
#include <Eigen/Core>

#include "recognition/recognizer.hpp"

namespace jaguar {

const cv::Mat& Recognizer::FrameBytes::get() {
  if (bytes.empty() && features.size() > 0) features.descriptors.convertTo(bytes, CV_8U);
  return bytes;
}

bool Recognizer::votesBySignatures(const ShortlistOptions& options) const {
  return options.mode == RecognitionMode::Voting && database_->vocabulary() && database_->invertedFile() &&
         options.checked_votes && options.votes.signatures && options.word_alternatives == 1 &&
         database_->hasSignatures();
}

std::vector<size_t> Recognizer::shortlist(const Features& f, FrameBytes& bytes,
                                          const ShortlistOptions& options, Recognition& r,
                                          std::vector<CheckedVote>& votes) {
  const Vocabulary* vocabulary = database_->vocabulary();
  const InvertedFile* inverted = database_->invertedFile();
  r.mode = options.mode == RecognitionMode::Voting && vocabulary && inverted ? RecognitionMode::Voting
                                                                             : RecognitionMode::Paper;
  std::vector<size_t> rows;
  votes.clear();
  auto t = Clock::now();
  if (r.mode == RecognitionMode::Voting) {
    const int alternatives =
        options.checked_votes ? std::min(options.word_alternatives, vocabulary->branching()) : 1;
    // The references' signatures where the index has them, and the frame's in their words:
    // 8 bytes a feature compared instead of 128.
    const bool hamming = votesBySignatures(options);
    std::vector<uint64_t> signatures;
    const std::vector<uint32_t> words =
        device_vocabulary_
            ? device_vocabulary_->quantize(f.descriptors, alternatives, hamming ? &signatures : nullptr)
            : vocabulary->quantize(f.descriptors, alternatives, hamming ? &signatures : nullptr);
    r.times.push_back({"encode", msSince(t)});
    t = Clock::now();
    std::vector<VoteHit> hits;
    spatial_->clearTimes();  // the re-ranking may not run
    votes_device_ms_ = 0;
    if (options.checked_votes) {
      if (device_votes_ && alternatives == 1 && device_votes_->bySignatures() == hamming) {
        votes = device_votes_->collect(bytes.get(), words, options.votes, signatures);
        votes_device_ms_ = deviceMs(device_votes_->lastTimes());
      } else {
        if (descriptor_rows_.size() != database_->size()) {
          descriptor_rows_.resize(database_->size());
          for (size_t row = 0; row < descriptor_rows_.size(); ++row)
            descriptor_rows_[row] = database_->descriptors(row).data;
        }
        if (hamming && signature_rows_.size() != database_->size()) {
          signature_rows_.resize(database_->size());
          for (size_t row = 0; row < signature_rows_.size(); ++row)
            signature_rows_[row] = database_->signatures(row).data();
        }
        votes = inverted->checkedVotes(
            bytes.get(), words, [&](uint32_t row) { return descriptor_rows_[row]; }, options.votes,
            signatures,
            hamming ? SignatureRows([&](uint32_t row) { return signature_rows_[row]; }) : SignatureRows());
      }
      hits = inverted->rankVotes(
          votes, options.k, options.votes, f.keypoints,
          [&](uint32_t row) { return database_->keypoints(row).data(); }, spatial_.get());
    } else {
      hits = inverted->search(words, options.k);
    }
    for (const VoteHit& h : hits) {
      rows.push_back(h.row);
      Recognition::Candidate c;
      c.row = h.row;
      c.id = database_->reference(h.row).id;
      c.score = h.score;
      r.candidates.push_back(c);
    }
  } else {
    const std::vector<float> fv = encoder_->encode(f.descriptors);
    r.times.push_back({"encode", msSince(t)});
    t = Clock::now();
    if (f.size() > 0) {
      const Eigen::Map<const RowMatrixF> query(fv.data(), 1, Eigen::Index(fv.size()));
      const bool exact = int64_t(database_->size()) < options.exact_search_below;
      SearchResult found = exact ? SearchResult{} : lsh_.search(query, options.k);
      // Small indexes, or too few in the query's buckets (a sparse index leaves most buckets
      // empty): exact search, a few ms even at 10k references.
      if (exact || found.row(0, options.k - 1) < 0) {
        if (!exact_) exact_ = std::make_unique<CpuExactSearch>(database_->fisherVectors());
        found = exact_->search(query, options.k);
      }
      for (int j = 0; j < found.k; ++j)
        if (found.row(0, j) >= 0) {
          rows.push_back(size_t(found.row(0, j)));
          Recognition::Candidate c;
          c.row = size_t(found.row(0, j));
          c.id = database_->reference(c.row).id;
          c.distance = found.distance(0, j);
          r.candidates.push_back(c);
        }
    }
  }
  r.times.push_back({"search", msSince(t)});
  return rows;
}

}  // namespace jaguar
