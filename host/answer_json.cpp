#include "host/answer_json.hpp"

namespace jaguar {

using nlohmann::json;

json metadataJson(const std::string& text) {
  if (text.empty()) return nullptr;
  json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  return j.is_discarded() ? json(text) : j;
}

json referenceJson(const ReferenceInfo& r) {
  return {{"id", r.id},
          {"name", r.name},
          {"size", {r.width, r.height}},
          {"searchable", r.searchable},
          {"metadata", metadataJson(r.metadata)}};
}

namespace {

json matchJson(const Recognition::Match& m) {
  json corners = json::array();
  for (const auto& c : m.corners) corners.push_back({c.x, c.y});
  return {{"id", m.id},           {"name", m.name},
          {"corners", corners},   {"size", {m.width, m.height}},
          {"inliers", m.inliers}, {"metadata", metadataJson(m.metadata)}};
}

}  // namespace

json recognitionJson(const Recognition& r, bool every_object) {
  json out;
  out["match"] = r.match ? matchJson(*r.match) : json(nullptr);
  if (every_object) {
    out["objects"] = json::array();
    if (r.match) out["objects"].push_back(out["match"]);
    for (const Recognition::Match& m : r.others) out["objects"].push_back(matchJson(m));
  }
  out["candidates"] = json::array();
  for (const auto& c : r.candidates)
    out["candidates"].push_back({{"id", c.id},
                                 {"distance", c.distance},
                                 {"score", c.score},
                                 {"matches", c.matches},
                                 {"inliers", c.inliers}});
  out["mode"] = modeName(r.mode);
  out["features"] = r.features;
  out["scale"] = r.scale;  // 1, or the scale of the try that answered (RecognizeOptions::retries)
  out["equalised"] = r.equalised;
  json times = json::object();
  for (const StageTime& t : r.times) times[t.label] = t.ms;
  out["timings_ms"] = times;
  if (!r.device_times.empty()) {
    json device = json::object();
    for (const StageTime& t : r.device_times) device[t.label] = t.ms;
    out["device_ms"] = device;
  }
  return out;
}

}  // namespace jaguar
