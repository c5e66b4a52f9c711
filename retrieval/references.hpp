// What recognition needs to know of the references, whatever stores them (the memory-mapped
// index file of index_builder/ implements it).
#pragma once

#include <opencv2/core.hpp>
#include <span>
#include <string>

#include "pipeline/encoding.hpp"
#include "pipeline/features.hpp"
#include "retrieval/inverted_file.hpp"
#include "retrieval/search.hpp"
#include "retrieval/vocabulary.hpp"

namespace jaguar {

/// What the index knows of a reference besides its features.
struct ReferenceInfo {
  std::string id;    ///< unique; what recognition answers
  std::string name;  ///< for people (a file name, a title)
  int width = 0, height = 0;
  /// False for a reference without features (e.g. a flat colour): its Fisher vector is zero,
  /// near every query under L2, so searches must never return it.
  bool searchable = true;
  /// What the owner attached (JSON text, compact; empty for none), returned with every match.
  std::string metadata;
};

/// Largest metadata a reference may carry (bytes of JSON text).
constexpr size_t kMaxMetadataBytes = 64 * 1024;

/// Read-only access to the references: row r of every view is reference r.
class ReferenceDatabase {
 public:
  virtual ~ReferenceDatabase() = default;
  virtual size_t size() const = 0;
  virtual const ReferenceInfo& reference(size_t i) const = 0;
  virtual const EncodingModel& model() const = 0;
  /// Fisher vectors, one row per reference.
  virtual VectorSet fisherVectors() const = 0;
  /// The serialised LSH tables over fisherVectors() (pipeline/lsh.hpp).
  virtual std::span<const uint8_t> lshBytes() const = 0;
  /// Keypoints of reference i, in its own pixel coordinates.
  virtual std::span<const Keypoint> keypoints(size_t i) const = 0;
  /// keypoints(i).size() x 128 CV_8U descriptors.
  virtual cv::Mat descriptors(size_t i) const = 0;
  /// Descriptor-level voting (pipeline/vocabulary.hpp): the visual vocabulary and the inverted
  /// file over the references' words, or null when the references have none.
  virtual const Vocabulary* vocabulary() const { return nullptr; }
  /// Reference i's Hamming signatures, one per keypoint (Vocabulary::signatures); empty where
  /// the database has none (the checked votes then compare descriptors).
  virtual std::span<const uint64_t> signatures(size_t) const { return {}; }
  /// Whether every reference has its signatures (a database has them for all or none: the
  /// first reference with keypoints tells).
  bool hasSignatures() const {
    for (size_t row = 0; row < size(); ++row)
      if (!keypoints(row).empty()) return signatures(row).size() == keypoints(row).size();
    return false;
  }
  virtual const InvertedFile* invertedFile() const { return nullptr; }
};

}  // namespace jaguar
