#include "index_builder/reference_id.hpp"

#include <cstdint>

namespace jaguar {
namespace {

// The code points of `text` in order to `each` (false stops); false if `text` is not UTF-8.
template <class Each>
bool forEachCodePoint(std::string_view text, Each each) {
  size_t i = 0;
  while (i < text.size()) {
    const uint8_t b = uint8_t(text[i]);
    int more = 0;
    uint32_t cp = 0, least = 0;
    if (b < 0x80) {
      cp = b;
    } else if ((b & 0xE0) == 0xC0) {
      more = 1, cp = b & 0x1F, least = 0x80;
    } else if ((b & 0xF0) == 0xE0) {
      more = 2, cp = b & 0x0F, least = 0x800;
    } else if ((b & 0xF8) == 0xF0) {
      more = 3, cp = b & 0x07, least = 0x10000;
    } else {
      return false;  // a continuation byte first, or 0xF8..0xFF
    }
    if (i + size_t(more) >= text.size() && more > 0) return false;  // cut short
    for (int k = 1; k <= more; ++k) {
      const uint8_t c = uint8_t(text[i + size_t(k)]);
      if ((c & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (c & 0x3F);
    }
    if (cp < least || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return false;
    if (!each(cp)) return true;
    i += size_t(more) + 1;
  }
  return true;
}

std::string textProblem(std::string_view text, const char* what, size_t most) {
  if (text.size() > most)
    return std::string("the ") + what + " is longer than " + std::to_string(most) + " bytes";
  bool control = false;
  const bool utf8 = forEachCodePoint(text, [&](uint32_t cp) {
    control = cp < 0x20 || (cp >= 0x7F && cp <= 0x9F);
    return !control;
  });
  if (!utf8) return std::string("the ") + what + " is not valid UTF-8";
  if (control) return std::string("the ") + what + " contains a control character";
  return {};
}

}  // namespace

bool isValidUtf8(std::string_view text) {
  return forEachCodePoint(text, [](uint32_t) { return true; });
}

std::string referenceIdProblem(std::string_view id) {
  if (id.empty()) return "the id is empty";
  return textProblem(id, "id", kMaxIdBytes);
}

std::string referenceNameProblem(std::string_view name) { return textProblem(name, "name", kMaxNameBytes); }

}  // namespace jaguar
