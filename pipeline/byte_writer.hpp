// Appends plain values to a byte vector: the one writer of the serialised formats (encoding
// model, vocabulary, index file). Native byte order (little-endian: every format checks).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <type_traits>
#include <vector>

namespace jaguar {

class ByteWriter {
 public:
  template <class T>
  void put(const T& v) {
    putArray(&v, 1);
  }
  template <class T>
  void putArray(const T* v, size_t n) {
    static_assert(std::is_trivially_copyable_v<T>);
    const auto* p = reinterpret_cast<const uint8_t*>(v);
    out.insert(out.end(), p, p + n * sizeof(T));
  }
  /// uint32 length, then the characters.
  void putString(const std::string& s) {
    put(uint32_t(s.size()));
    putArray(s.data(), s.size());
  }
  std::vector<uint8_t> out;
};

}  // namespace jaguar
