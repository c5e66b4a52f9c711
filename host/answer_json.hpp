// The server's JSON answers: a recognition, a reference. One shape for the server and every
// program that prints what the server would answer (jaguar-recognize --json).
#pragma once

#include <nlohmann/json.hpp>
#include <string>

#include "recognition/recognizer.hpp"
#include "retrieval/references.hpp"

namespace jaguar {

/// A reference's metadata as stored (JSON text) -> JSON; text that is not JSON (written by
/// another tool) as a string; none as null.
nlohmann::json metadataJson(const std::string& text);

/// {id, name, size: [w, h], searchable, metadata}
nlohmann::json referenceJson(const ReferenceInfo& reference);

/// The answer of POST /v1/recognize: {match: {id, name, corners, size, inliers, metadata} or
/// null, candidates: [{id, distance, score, matches, inliers}], mode, features, scale,
/// equalised, timings_ms: {stage: ms}, device_ms (Vulkan backend)}. `every_object` (a request
/// for more than one object): objects, every object found ([] for none), the match first.
nlohmann::json recognitionJson(const Recognition& recognition, bool every_object = false);

}  // namespace jaguar
