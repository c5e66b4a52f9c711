// What VulkanSift's files share about the first octave's polyphase kernels (sift/upsample_rows.comp,
// upsample_columns.comp): their row passes' scratch images and chunks.
#pragma once

#include <cstddef>
#include <cstdint>

namespace jaguar::sift_polyphase {

// upsample_rows.comp's levels per dispatch (its R0 .. R5), and at most the bytes of their images.
constexpr size_t kRowsLevels = 6;
constexpr uint64_t kMaxRowsScratch = 48ull << 20;
// One level's rows image (the doubled width, the source's height), 256-byte aligned: the
// shader's rowsImage().
inline uint64_t polyphaseRowsBytes(int width, int height) {
  return (uint64_t((2 * width + 7) / 8 * 8) * uint64_t(height) * 2 + 255) / 256 * 256;
}

}  // namespace jaguar::sift_polyphase
