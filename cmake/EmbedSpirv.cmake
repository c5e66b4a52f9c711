# cmake -DSPV=in.spv -DOUT=out.cpp -DSYMBOL=name [-DNAMESPACE=ns] -P EmbedSpirv.cmake
# Writes the SPIR-V words of SPV as a C++ array named jaguar::<ns>::SYMBOL (ns: shaders).
if(NOT NAMESPACE)
  set(NAMESPACE shaders)
endif()
file(READ "${SPV}" hex HEX)
string(LENGTH "${hex}" n)
math(EXPR rem "${n} % 8")
if(n EQUAL 0 OR NOT rem EQUAL 0)
  message(FATAL_ERROR "${SPV}: not a SPIR-V module (size is not a positive multiple of 4 bytes)")
endif()
# SPIR-V is little-endian on every platform we target: reorder each 4-byte group to a word.
string(REGEX REPLACE "(..)(..)(..)(..)" "0x\\4\\3\\2\\1u," words "${hex}")
string(REGEX REPLACE "(0x[0-9a-f]+u,0x[0-9a-f]+u,0x[0-9a-f]+u,0x[0-9a-f]+u,0x[0-9a-f]+u,0x[0-9a-f]+u,0x[0-9a-f]+u,0x[0-9a-f]+u,)" "\\1\n" words "${words}")
file(WRITE "${OUT}.tmp" "// Generated from ${SPV}; do not edit.
#include <cstdint>
#include <span>

namespace jaguar::${NAMESPACE} {
namespace {
alignas(4) const uint32_t kWords[] = {
${words}
};
}  // namespace
extern const std::span<const uint32_t> ${SYMBOL};
const std::span<const uint32_t> ${SYMBOL}{kWords};
}  // namespace jaguar::${NAMESPACE}
")
file(RENAME "${OUT}.tmp" "${OUT}")
