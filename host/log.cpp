#include "host/log.hpp"

#include <atomic>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <mutex>

namespace jaguar::log {
namespace {

std::atomic<Format> g_format{Format::Text};
std::atomic<int> g_level{int(Level::Info)};
std::mutex g_mutex;

// RFC 3339, UTC, milliseconds.
std::string now() {
  const auto t = std::chrono::system_clock::now();
  const std::time_t seconds = std::chrono::system_clock::to_time_t(t);
  const int ms =
      int(std::chrono::duration_cast<std::chrono::milliseconds>(t.time_since_epoch()).count() % 1000);
  std::tm utc{};
  gmtime_r(&seconds, &utc);
  char out[64];
  std::snprintf(out, sizeof out, "%04d-%02d-%02dT%02d:%02d:%02d.%03dZ", utc.tm_year + 1900, utc.tm_mon + 1,
                utc.tm_mday, utc.tm_hour, utc.tm_min, utc.tm_sec, ms);
  return out;
}

const char* levelName(Level l) {
  return l == Level::Error ? "error" : l == Level::Warn ? "warn" : l == Level::Notice ? "notice" : "info";
}

}  // namespace

void configure(Format format, Level level) {
  g_format = format;
  g_level = int(level);
}

bool enabled(Level level) { return int(level) <= g_level.load(); }

void write(Level level, std::string_view event, const std::string& message, const nlohmann::json& fields) {
  if (!enabled(level)) return;
  std::string line;
  if (g_format.load() == Format::Json) {
    nlohmann::json j = {{"time", now()}, {"level", levelName(level)}, {"event", event}, {"message", message}};
    if (fields.is_object()) j.update(fields);
    line = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  } else {
    line = now() + " jaguar-server: " +
           (level == Level::Error  ? "error: "
            : level == Level::Warn ? "warning: "
                                   : "") +
           message;
  }
  line += '\n';
  std::lock_guard lock(g_mutex);
  std::fwrite(line.data(), 1, line.size(), stderr);
  std::fflush(stderr);
}

}  // namespace jaguar::log
