// The server's log: one line per event on stderr, as text with a UTC timestamp, or as JSON
// lines for log collectors (jaguar-server --log-format json).
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

namespace jaguar::log {

enum class Format { Text, Json };
/// Notice: written at every level (the start line, which says where the server listens and
/// which scripts read); the others from --log-level down.
enum class Level { Notice = -1, Error = 0, Warn = 1, Info = 2 };

/// Process-wide; set once by main before the server starts (default: text, info).
void configure(Format format, Level level);
bool enabled(Level level);

/// One event: text `2026-12-24T22:03:01.123Z jaguar-server: <message>` (errors and warnings
/// say so), or JSON {"time", "level", "event", "message", ...fields}. Thread-safe; text that is
/// not UTF-8 is replaced in JSON.
void write(Level level, std::string_view event, const std::string& message,
           const nlohmann::json& fields = {});

}  // namespace jaguar::log
