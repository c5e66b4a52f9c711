// The server's answers as JSON, shared by its request handlers (server.cpp) and its index
// updates (server_updates.cpp). Internal to host/.
#pragma once

#include <cstdint>
#include <nlohmann/json.hpp>
#include <span>
#include <string>

#include "host/http.hpp"
#include "host/log.hpp"

namespace jaguar::replies {

using nlohmann::json;

inline void reply(http::Response& res, int status, const json& body) {
  res.status = status;
  // Text from the request (an id, a name) that is not UTF-8 is replaced (U+FFFD), not thrown.
  res.body = body.dump(-1, ' ', false, json::error_handler_t::replace);
  res.content_type = "application/json";
}

inline void error(http::Response& res, int status, const std::string& kind, const std::string& message) {
  res.status = status;
  res.body = http::errorJson(kind, message);
  res.content_type = "application/json";
  res.setHeader("X-Error-Kind", kind);  // for the metrics (countRequest)
}

// An update that could not be written (a full disk, permissions): the index is unchanged; the
// reason, which names the server's files, goes to the log only.
inline void updateFailed(http::Response& res, const std::string& what) {
  log::write(log::Level::Error, "update_failed", "an index update failed: " + what, {{"reason", what}});
  error(res, 500, "index_update_failed", "the index is unchanged; the server's log says why");
}

// A failure of the server's own (not of the request): the client gets a 500 without the
// internal text, the log gets the text.
inline void internalError(http::Response& res, const std::string& where, const std::string& what) {
  log::write(log::Level::Error, "internal_error", where + ": " + what, {{"where", where}, {"reason", what}});
  error(res, 500, "internal", "the server failed on this request (" + where + "); its log says why");
}

inline std::span<const uint8_t> bytesOf(const std::string& s) {
  return {reinterpret_cast<const uint8_t*>(s.data()), s.size()};
}

}  // namespace jaguar::replies
