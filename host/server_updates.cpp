// RecognitionServer's index updates: adds (one reference or a batch), changes of name and
// metadata, removals, and the reload of a file another process wrote.
#include <algorithm>
#include <array>
#include <opencv2/imgcodecs.hpp>

#include "host/answer_json.hpp"
#include "host/image_check.hpp"
#include "host/server.hpp"
#include "host/server_replies.hpp"
#include "index_builder/builder.hpp"
#include "index_builder/reference_id.hpp"
#include "recognition/rating.hpp"

namespace jaguar {

using namespace replies;

void RecognitionServer::publish(const IndexContents& contents) {
  const std::string path = index()->path();
  writeIndex(path, contents);  // atomic: a crash leaves the old file whole
  // Checksums were computed just now, from these bytes.
  serve(std::make_shared<const IndexFile>(IndexFile::open(path, /*verify_checksums=*/false)));
}

void RecognitionServer::serve(std::shared_ptr<const IndexFile> index) {
  std::lock_guard lock(mutex_);
  current_ = std::move(index);
}

void RecognitionServer::openAgain() {
  const std::string path = index()->path();
  auto fresh = std::make_shared<const IndexFile>(index()->refreshed());
  // A journal past a quarter of the file (and 64 MB) is folded in: reading it at every start
  // and reload, and holding its references in memory, would cost more than the rewrite.
  if (fresh->journalBytes() > std::max<uint64_t>(64u << 20, fresh->fileSize() / 4)) {
    log::write(log::Level::Info, "compacting",
               "folding " + std::to_string(fresh->journalReferences()) + " added references into " + path,
               {{"references", fresh->journalReferences()}});
    return publish(fresh->load(IndexFile::Descriptors::Borrowed));
  }
  serve(std::move(fresh));
}

void RecognitionServer::reload() {
  std::lock_guard update(update_mutex_);  // not beside an update of this server's own
  reloadLocked();
}

void RecognitionServer::reloadLocked() {
  const std::string path = index()->path();
  const std::optional<IndexStamp> seen = indexStamp(path);
  std::shared_ptr<const IndexFile> fresh;
  try {
    fresh = std::make_shared<const IndexFile>(IndexFile::open(path));
  } catch (...) {
    failed_stamp_ = seen;
    throw;
  }
  failed_stamp_.reset();
  if (!fresh->journalProblem().empty())
    log::write(log::Level::Warn, "journal", fresh->journalProblem(), {{"index", path}});
  const size_t n = fresh->size();
  serve(std::move(fresh));
  log::write(log::Level::Info, "reloaded", "reloaded " + path + ": " + std::to_string(n) + " references",
             {{"references", n}});
}

bool RecognitionServer::reloadIfChanged() {
  std::lock_guard update(update_mutex_);
  const std::shared_ptr<const IndexFile> now = index();
  const std::optional<IndexStamp> on_disk = indexStamp(now->path());
  // Missing for a moment (being replaced), ours, or the broken file already reported.
  if (!on_disk || *on_disk == now->stamp() || on_disk == failed_stamp_) return false;
  reloadLocked();
  return true;
}

namespace {

// One reference of an add: its form fields, then what became of it.
struct Addition {
  const std::string* image = nullptr;
  std::string id, name, metadata;
  bool has_name = false;
  cv::Mat decoded;
  ReferenceEntry entry;
  Rating rating;
  std::vector<SimilarReference> similar;
  int status = 0;  // 0: not refused (yet)
  std::string kind, message;
  void refuse(int s, std::string k, std::string m) {
    status = s;
    kind = std::move(k);
    message = std::move(m);
  }
};

// The references of an add form: each image part begins one, and the id, name and metadata
// parts after it (before the first image: the first one's) are its. With one image, the
// fields' order does not matter.
std::vector<Addition> additionsOf(const std::vector<http::FormPart>& form) {
  std::vector<Addition> out;
  const size_t images =
      size_t(std::count_if(form.begin(), form.end(), [](const auto& p) { return p.name == "image"; }));
  if (images == 0) return out;
  out.resize(images);
  size_t current = 0;
  bool seen_image = false;
  std::vector<std::array<bool, 3>> set(images, {false, false, false});
  for (const http::FormPart& p : form) {
    if (p.name == "image") {
      if (seen_image) ++current;
      seen_image = true;
      out[current].image = &p.content;
      continue;
    }
    const size_t k = images == 1 ? 0 : current;
    const int field = p.name == "id" ? 0 : p.name == "name" ? 1 : p.name == "metadata" ? 2 : -1;
    if (field < 0 || set[k][size_t(field)]) continue;  // unknown, or the first of each counts
    set[k][size_t(field)] = true;
    if (field == 0) out[k].id = p.content;
    if (field == 1) out[k].name = p.content, out[k].has_name = true;
    if (field == 2) out[k].metadata = p.content;
  }
  return out;
}

// {score, similar: [{id, inliers}]}
json ratingJson(const Addition& a) {
  json similar = json::array();
  for (const SimilarReference& d : a.similar)
    similar.push_back({{"id", d.id}, {"inliers", d.inliers}, {"share", d.share}});
  return {{"score", a.rating.score}, {"similar", similar}};
}

}  // namespace

void RecognitionServer::addImage(const http::Request& req, http::Response& res) {
  if (!authorised(req, res)) return;
  const std::optional<std::vector<http::FormPart>> form =
      http::parseMultipart(req.header("Content-Type"), req.body);
  std::vector<Addition> adds = form ? additionsOf(*form) : std::vector<Addition>();
  if (adds.empty())
    return error(
        res, 400, "bad_form",
        "send multipart/form-data with the fields image (JPEG, PNG or WebP), id, and optionally name and "
        "metadata (JSON), e.g. curl -F image=@cover.jpg -F id=cover-1 -F name='A title' "
        "-F 'metadata={\"price\": 3}'; several references: repeat the fields, each group after its image");
  // Each reference checked as a query is, before any work.
  std::vector<std::string> ids;
  for (Addition& a : adds) {
    if (!a.has_name) a.name = a.id;
    if (const std::string problem = referenceIdProblem(a.id); !problem.empty()) {
      a.refuse(400, "bad_id", problem);
      continue;
    }
    if (const std::string problem = referenceNameProblem(a.name); !problem.empty()) {
      a.refuse(400, "bad_name", problem);
      continue;
    }
    if (!a.metadata.empty()) {
      if (a.metadata.size() > kMaxMetadataBytes) {
        a.refuse(413, "metadata_too_large",
                 "metadata of " + std::to_string(a.metadata.size()) + " bytes; at most " +
                     std::to_string(kMaxMetadataBytes) + " are accepted");
        continue;
      }
      const json j = json::parse(a.metadata, nullptr, /*allow_exceptions=*/false);
      if (j.is_discarded()) {
        a.refuse(400, "bad_metadata", "the metadata is not valid JSON");
        continue;
      }
      a.metadata = j.dump();
    }
    if (index()->find(a.id) >= 0 || std::find(ids.begin(), ids.end(), a.id) != ids.end()) {
      a.refuse(409, "exists",
               "a reference with id \"" + a.id + "\" exists" +
                   (std::find(ids.begin(), ids.end(), a.id) != ids.end() ? " in this request"
                                                                         : "; DELETE it first"));
      continue;
    }
    if (const ImageProblem p = checkImageBody(bytesOf(*a.image), options_.max_pixels)) {
      a.refuse(p.status, p.kind, p.message);
      continue;
    }
    a.decoded = cv::imdecode(cv::Mat(1, int(a.image->size()), CV_8U, const_cast<char*>(a.image->data())),
                             cv::IMREAD_UNCHANGED);
    if (a.decoded.empty()) {
      a.refuse(400, "bad_image", "the image does not decode");
      continue;
    }
    ids.push_back(a.id);
  }
  const bool batch = adds.size() > 1;
  const auto answer = [&] {
    if (!batch) {
      const Addition& a = adds[0];
      return error(res, a.status, a.kind, a.message);
    }
    json results = json::array();
    const std::shared_ptr<const IndexFile> now = index();
    for (const Addition& a : adds) {
      json r = {{"id", a.id}, {"status", a.status}};
      if (a.status == 201) {
        r["image"] = referenceJson(now->reference(size_t(now->find(a.id))));
        r["rating"] = ratingJson(a);
      } else
        r["error"] = {{"kind", a.kind}, {"message", a.message}};
      results.push_back(r);
    }
    reply(res, 200, {{"results", results}, {"references", now->size()}});
  };
  if (ids.empty()) return answer();  // every one refused
  if (!servingYet(res)) return;

  bool overloaded = false;
  Lease pipeline(nullptr, Returner{this});  // its extractor and encoder
  try {
    pipeline = acquire(overloaded);
  } catch (const std::exception& e) {
    return internalError(res, "waiting for a pipeline", e.what());
  }
  if (overloaded) {
    res.setHeader("Retry-After", "1");
    return error(res, 503, "overloaded", "every pipeline is busy and the queue is full; retry shortly");
  }
  for (Addition& a : adds) {
    if (a.status) continue;
    try {
      a.entry = makeReferenceEntry(a.id, a.name, a.decoded, pipeline->recognizer->extractor(),
                                   index()->tiltViews());
    } catch (const std::invalid_argument& e) {
      a.refuse(422, "bad_image", e.what());
      continue;
    }
    if (!a.entry.info.searchable) {
      a.refuse(422, "no_features", "the image has no SIFT features (a flat image?): it could never match");
      continue;
    }
    const cv::Mat gray = toGray8(a.decoded);
    a.rating = rateReference(gray, pipeline->recognizer->extractor());
    a.similar = similarReferences(*pipeline->recognizer, gray);
    if (a.rating.score < options_.min_rating) {
      a.refuse(422, "low_rating",
               "the image rates " + std::to_string(a.rating.score) + "/100 (" +
                   std::to_string(a.rating.features) + " features), under this server's --min-rating " +
                   std::to_string(options_.min_rating) +
                   ": phones would often miss it; use a sharper, more textured or larger image");
      continue;
    }
    a.entry.info.metadata = a.metadata;
  }
  std::lock_guard update(update_mutex_);
  const std::shared_ptr<const IndexFile> base = index();
  std::vector<ReferenceEntry> entries;
  for (Addition& a : adds) {
    if (a.status) continue;
    if (base->find(a.id) >= 0) {  // added meanwhile
      a.refuse(409, "exists", "a reference with id \"" + a.id + "\" exists; DELETE it first");
      continue;
    }
    entries.push_back(std::move(a.entry));
  }
  if (!entries.empty()) {
    try {
      // Appended to the index's journal and flushed: the add's own bytes, not the file's.
      appendReferences(*base, std::move(entries), pipeline->recognizer->encoder());
      pipeline.reset();
      openAgain();
    } catch (const std::exception& e) {
      return updateFailed(res, e.what());
    }
    for (Addition& a : adds)
      if (!a.status) a.status = 201;
  }
  const std::shared_ptr<const IndexFile> now = index();
  for (const Addition& a : adds) {
    if (a.status != 201) continue;
    const size_t row = size_t(now->find(a.id));
    if (options_.log_requests)
      log::write(log::Level::Info, "reference_added",
                 "added reference " + a.id + " (" + std::to_string(now->keypoints(row).size()) +
                     " features); " + std::to_string(now->size()) + " references",
                 {{"id", a.id}, {"features", now->keypoints(row).size()}, {"references", now->size()}});
  }
  if (batch || adds[0].status != 201) return answer();
  const int64_t row = now->find(adds[0].id);
  res.setHeader("Location", "/v1/images/" + http::encodeUrlPath(adds[0].id));
  reply(res, 201,
        {{"image", referenceJson(now->reference(size_t(row)))},
         {"references", now->size()},
         {"rating", ratingJson(adds[0])}});
}

// PATCH /v1/images/{id}: a JSON object with "name" (a string) and/or "metadata" (any JSON;
// null removes it); the features stay, the file is rewritten as for an add.
void RecognitionServer::updateImage(const http::Request& req, http::Response& res) {
  if (!authorised(req, res)) return;
  const std::string id = req.path_rest;
  const json change = json::parse(req.body, nullptr, /*allow_exceptions=*/false);
  if (change.is_discarded() || !change.is_object() || change.empty())
    return error(res, 400, "bad_update",
                 "send a JSON object with name and/or metadata, e.g. {\"name\": \"A title\"}");
  for (const auto& [key, value] : change.items())
    if (key != "name" && key != "metadata")
      return error(res, 400, "bad_update", "only name and metadata can change (not " + key + ")");
  if (change.contains("name")) {
    if (!change["name"].is_string()) return error(res, 400, "bad_name", "the name must be a string");
    if (const std::string problem = referenceNameProblem(change["name"].get<std::string>()); !problem.empty())
      return error(res, 400, "bad_name", problem);
  }
  std::string metadata;
  if (change.contains("metadata") && !change["metadata"].is_null()) {
    metadata = change["metadata"].dump();
    if (metadata.size() > kMaxMetadataBytes)
      return error(res, 413, "metadata_too_large",
                   "metadata of " + std::to_string(metadata.size()) + " bytes; at most " +
                       std::to_string(kMaxMetadataBytes) + " are accepted");
  }
  if (!servingYet(res)) return;
  std::lock_guard update(update_mutex_);
  const std::shared_ptr<const IndexFile> base = index();
  const int64_t row = base->find(id);
  if (row < 0) return error(res, 404, "not_found", "no reference with id \"" + id + "\"");
  try {
    IndexContents contents = base->load(IndexFile::Descriptors::Borrowed);
    ReferenceInfo& info = contents.references[size_t(row)].info;
    if (change.contains("name")) info.name = change["name"].get<std::string>();
    if (change.contains("metadata")) info.metadata = metadata;
    publish(contents);
  } catch (const std::exception& e) {
    return updateFailed(res, e.what());
  }
  reply(res, 200, referenceJson(index()->reference(size_t(row))));
  if (options_.log_requests)
    log::write(log::Level::Info, "reference_updated", "updated reference " + id, {{"id", id}});
}

void RecognitionServer::removeImage(const http::Request& req, http::Response& res) {
  if (!authorised(req, res)) return;
  const std::string id = req.path_rest;
  std::lock_guard update(update_mutex_);
  const std::shared_ptr<const IndexFile> base = index();
  if (base->find(id) < 0) return error(res, 404, "not_found", "no reference with id \"" + id + "\"");
  try {
    IndexContents contents = base->load(IndexFile::Descriptors::Borrowed);
    removeReferences(contents, {id});
    publish(contents);
  } catch (const std::exception& e) {
    return updateFailed(res, e.what());
  }
  const size_t left = index()->size();
  reply(res, 200, {{"removed", id}, {"references", left}});
  if (options_.log_requests)
    log::write(log::Level::Info, "reference_removed",
               "removed reference " + id + "; " + std::to_string(left) + " references",
               {{"id", id}, {"references", left}});
}

}  // namespace jaguar
