#version 450
// InvertedFile::checkedVotes on the device (retrieval/vulkan_votes.hpp): invocation i checks
// frame feature i against the postings of its word (ranges[i], in row order, then feature
// order): per reference row, the nearest of that row's features, which votes when its squared
// distance lies below max_d2. The distance is that of the descriptor bytes (squared L2) or,
// with SIGNATURES, of the 64-bit Hamming signatures (the differing bits, squared). Votes go to
// the list after the count (an atomic counter); the host orders them and weighs them by the
// word's idf.
//
// With SIGNATURES each posting carries its feature's signature (row, feature, low, high
// words): a feature's checks read its word's postings in order, where a signature fetched by
// row and feature was a read at a random place of the whole index per posting.
//
// Any number of references fits the device's bindings: the postings come in pieces of whole
// words and the reference descriptors in pieces of whole references (with SIGNATURES one
// piece of every row, unread), one dispatch per pair. A feature whose word's postings another
// piece holds returns at once. A word's postings are in row order, so a piece of references
// is one stretch of them: found by bisection, walked alone (a piece costs its own postings,
// not all).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(constant_id = 3) const bool SIGNATURES = false;
// Words of 32 bits per feature: a descriptor's 128 bytes, or a signature's 64 bits.
const uint kWords = SIGNATURES ? 2u : 32u;

layout(std430, binding = 0) readonly buffer Frame { uint frame[]; };       // features x kWords
layout(std430, binding = 1) readonly buffer Ranges { uvec2 ranges[]; };    // per feature: [x, y)
// A piece's postings: (row, feature), with SIGNATURES followed by the signature's two words.
const uint kPostingWords = SIGNATURES ? 4u : 2u;
layout(std430, binding = 2) readonly buffer Postings { uint postings[]; };
layout(std430, binding = 3) readonly buffer RowStart { uint row_start[]; };  // a row's first feature
layout(std430, binding = 4) readonly buffer Refs { uint refs[]; };  // a piece's descriptors (not with SIGNATURES)
layout(std430, binding = 5) buffer Votes {
  uint count;
  uint pad0, pad1, pad2;
  uvec4 votes[];  // (row, feature, query, d2)
};
layout(push_constant) uniform Params {
  uint features;
  uint max_d2;
  uint capacity;
  uint row_first, row_end;  // the references whose descriptors Refs holds
  uint feature_base;        // the global index of Refs' first feature
  uint posting_first, posting_end;  // the postings the Postings piece holds
};

void emit(uint row, uint feature, uint query, uint d2) {
  const uint at = atomicAdd(count, 1u);
  if (at < capacity) votes[at] = uvec4(row, feature, query, d2);
}

void main() {
  const uint i = flatInvocationIndex();
  if (i >= features) return;
  const uvec2 range = ranges[i];
  if (range.x >= range.y || range.x < posting_first || range.y > posting_end) return;
  uint q[32];  // the first kWords used
  [[unroll]] for (uint k = 0; k < kWords; ++k) q[k] = frame[i * kWords + k];
  const uint end = range.y - posting_first;
  uint first = range.x - posting_first, last = end;  // the first posting of a row >= row_first
  while (first < last) {
    const uint mid = (first + last) / 2u;
    if (postings[mid * kPostingWords] < row_first)
      first = mid + 1u;
    else
      last = mid;
  }
  uint row = 0xFFFFFFFFu, best = max_d2, nearest = 0u;
  for (uint p = first; p < end; ++p) {
    const uint at = p * kPostingWords;
    const uvec2 post = uvec2(postings[at], postings[at + 1u]);
    if (post.x >= row_end) break;  // the next piece's
    if (post.x != row) {
      if (best < max_d2) emit(row, nearest, i, best);
      row = post.x;
      best = max_d2;
    }
    uint d2 = 0u;
    if (SIGNATURES) {
      const int h = bitCount(q[0] ^ postings[at + 2u]) + bitCount(q[1] ^ postings[at + 3u]);
      d2 = uint(h * h);
    } else {
      const uint base = (row_start[post.x] + post.y - feature_base) * kWords;
      [[unroll]] for (uint k = 0; k < kWords; ++k) {
        const ivec4 a = ivec4((uvec4(q[k]) >> uvec4(0u, 8u, 16u, 24u)) & 0xFFu);
        const ivec4 b = ivec4((uvec4(refs[base + k]) >> uvec4(0u, 8u, 16u, 24u)) & 0xFFu);
        const ivec4 e = a - b;
        d2 += uint(e.x * e.x + e.y * e.y + e.z * e.z + e.w * e.w);
      }
    }
    if (d2 < best) {
      best = d2;
      nearest = post.y;
    }
  }
  if (best < max_d2) emit(row, nearest, i, best);
}
