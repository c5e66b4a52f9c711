#version 450
// InvertedFile::checkedVotes on the device (retrieval/vulkan_votes.hpp): invocation i checks
// frame feature i against the postings of its word (ranges[i], in row order, then feature
// order): per reference row, the nearest of that row's features by squared L2 distance of the
// descriptor bytes, which votes when it lies below max_d2. Votes go to the list after the count
// (an atomic counter); the host orders them and weighs them by the word's idf. The reference
// descriptors come in pieces of whole references (one dispatch per piece), so that any number
// fits the device's bindings. A word's postings are in row order, so a piece's are one
// stretch of them: found by bisection, walked alone (a piece costs its own postings, not all).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(std430, binding = 0) readonly buffer Frame { uint frame[]; };       // features x 32 (bytes)
layout(std430, binding = 1) readonly buffer Ranges { uvec2 ranges[]; };    // per feature: [x, y)
layout(std430, binding = 2) readonly buffer Postings { uvec2 postings[]; };  // (row, feature)
layout(std430, binding = 3) readonly buffer RowStart { uint row_start[]; };  // a row's first feature
layout(std430, binding = 4) readonly buffer Refs { uint refs[]; };  // a piece's features x 32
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
};

void emit(uint row, uint feature, uint query, uint d2) {
  const uint at = atomicAdd(count, 1u);
  if (at < capacity) votes[at] = uvec4(row, feature, query, d2);
}

void main() {
  const uint i = flatInvocationIndex();
  if (i >= features) return;
  uint q[32];
  [[unroll]] for (uint k = 0; k < 32u; ++k) q[k] = frame[i * 32u + k];
  const uvec2 range = ranges[i];
  uint first = range.x, last = range.y;  // the first posting of a row >= row_first
  while (first < last) {
    const uint mid = (first + last) / 2u;
    if (postings[mid].x < row_first)
      first = mid + 1u;
    else
      last = mid;
  }
  uint row = 0xFFFFFFFFu, best = max_d2, nearest = 0u;
  for (uint p = first; p < range.y; ++p) {
    const uvec2 post = postings[p];
    if (post.x >= row_end) break;  // the next piece's
    if (post.x != row) {
      if (best < max_d2) emit(row, nearest, i, best);
      row = post.x;
      best = max_d2;
    }
    const uint base = (row_start[post.x] + post.y - feature_base) * 32u;
    uint d2 = 0u;
    [[unroll]] for (uint k = 0; k < 32u; ++k) {
      const ivec4 a = ivec4((uvec4(q[k]) >> uvec4(0u, 8u, 16u, 24u)) & 0xFFu);
      const ivec4 b = ivec4((uvec4(refs[base + k]) >> uvec4(0u, 8u, 16u, 24u)) & 0xFFu);
      const ivec4 e = a - b;
      d2 += uint(e.x * e.x + e.y * e.y + e.z * e.z + e.w * e.w);
    }
    if (d2 < best) {
      best = d2;
      nearest = post.y;
    }
  }
  if (best < max_d2) emit(row, nearest, i, best);
}
