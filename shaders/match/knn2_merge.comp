#version 450
// Merges the partial 2-NN results of the pieces a train set was split into (bf_knn2.comp):
// invocation x, workgroup row y = query x of merge item y. The nearest two of the union are
// the two smallest by (distance, index), so a tie goes to the lower train index whichever
// piece it came from, as in a single pass over the whole set.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

struct Nearest2 {
  float d1, d2;
  uint i1, i2;
};

// partial[(first + p) * stride + q] for p < count -> result[out_offset + q].
struct MergeItem {
  uint first, count, out_offset, unused;
};

layout(std430, binding = 0) readonly buffer Partial { Nearest2 partial[]; };
layout(std430, binding = 1) readonly buffer Items { MergeItem items[]; };
layout(std430, binding = 2) writeonly buffer Result { Nearest2 result[]; };
layout(push_constant) uniform Params {
  uint query_count;
  uint stride;     // elements between consecutive pieces' results
  uint item_base;  // merge item of workgroup row 0
};

bool before(float da, uint ia, float db, uint ib) { return da < db || (da == db && ia < ib); }

void main() {
  const uint q = gl_GlobalInvocationID.x;
  if (q >= query_count) return;
  const MergeItem item = items[item_base + gl_WorkGroupID.y];
  Nearest2 m = partial[item.first * stride + q];
  for (uint p = 1; p < item.count; ++p) {
    const Nearest2 o = partial[(item.first + p) * stride + q];
    // Both lists are sorted by (distance, index): the best is the better head, the second
    // the better of the other head and the winner's runner-up.
    if (before(o.d1, o.i1, m.d1, m.i1)) {
      const bool keep_o2 = before(o.d2, o.i2, m.d1, m.i1);
      m.d2 = keep_o2 ? o.d2 : m.d1;
      m.i2 = keep_o2 ? o.i2 : m.i1;
      m.d1 = o.d1;
      m.i1 = o.i1;
    } else if (before(o.d1, o.i1, m.d2, m.i2)) {
      m.d2 = o.d1;
      m.i2 = o.i1;
    }
  }
  result[item.out_offset + q] = m;
}
