// What a reference's id and name may hold: they travel in URL paths, JSON answers and the
// index file, so both are checked before anything is stored.
#pragma once

#include <string>
#include <string_view>

namespace jaguar {

/// Longest id (bytes) and name (bytes).
inline constexpr size_t kMaxIdBytes = 256;
inline constexpr size_t kMaxNameBytes = 1024;

/// Whether `text` is well-formed UTF-8: no stray continuation bytes, no overlong forms, no
/// surrogates, nothing past U+10FFFF.
bool isValidUtf8(std::string_view text);

/// Why `id` cannot name a reference (empty when it can): empty, longer than kMaxIdBytes, not
/// UTF-8, or holding a control character (C0, DEL, C1).
std::string referenceIdProblem(std::string_view id);

/// The same for a display name (kMaxNameBytes; it may be empty).
std::string referenceNameProblem(std::string_view name);

}  // namespace jaguar
