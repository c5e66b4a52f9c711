#version 450
// Squared L2 distances of a chunk of queries to a window of reference rows (any dims, padded
// with zeros to whole vec4s), written as rows of a distance matrix: dist[q * dist_stride +
// dist_offset + r] for query q of the chunk and row r of the window.
//
// Work shape: workgroup (x, y) takes gl_WorkGroupSize.x * ROWS_PER_INVOCATION rows (invocation
// i has rows i, i + size, i + 2 size, ...) against queries y * QUERIES_PER_INVOCATION ... of
// the chunk. The queries are the same for every invocation of a workgroup (dynamically uniform
// loads), so each row value loaded, the expensive load on CPU drivers where it is a per-lane
// gather, serves QUERIES_PER_INVOCATION distances, and each query value ROWS_PER_INVOCATION.
//
// The distance is summed as fma(e, e, acc) over e = q - r in four partial sums (one per vec4
// lane), then added pairwise: no cancellation, relative error about dims / 4 * 2^-24 at worst.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(constant_id = 3) const uint QUERIES_PER_INVOCATION = 1;
layout(constant_id = 4) const uint ROWS_PER_INVOCATION = 2;

const uint QPI = QUERIES_PER_INVOCATION, RPI = ROWS_PER_INVOCATION;

layout(std430, binding = 0) readonly buffer Queries { vec4 queries[]; };
layout(std430, binding = 1) readonly buffer Rows { vec4 rows[]; };
layout(std430, binding = 2) writeonly buffer Dist { float dist[]; };
layout(push_constant) uniform Params {
  uint query_count;   // queries of the bound chunk
  uint row_count;     // rows of the bound window
  uint vec4_per_row;  // of queries and rows alike
  uint dist_stride;   // floats between consecutive queries' distances
  uint dist_offset;   // column of the window's first row
};

void main() {
  const uint first_query = gl_WorkGroupID.y * QPI;
  const uint first_row = gl_WorkGroupID.x * gl_WorkGroupSize.x * RPI + gl_LocalInvocationID.x;
  // Past the end: compute on the last query or row, write nothing.
  uint qbase[QPI], rbase[RPI];
  [[unroll]] for (uint i = 0; i < QPI; ++i) qbase[i] = min(first_query + i, query_count - 1) * vec4_per_row;
  [[unroll]] for (uint j = 0; j < RPI; ++j)
    rbase[j] = min(first_row + j * gl_WorkGroupSize.x, row_count - 1) * vec4_per_row;

  vec4 acc[QPI * RPI];
  [[unroll]] for (uint a = 0; a < QPI * RPI; ++a) acc[a] = vec4(0.0);
  for (uint v = 0; v < vec4_per_row; ++v) {
    vec4 q[QPI];
    [[unroll]] for (uint i = 0; i < QPI; ++i) q[i] = queries[qbase[i] + v];
    [[unroll]] for (uint j = 0; j < RPI; ++j) {
      const vec4 r = rows[rbase[j] + v];
      [[unroll]] for (uint i = 0; i < QPI; ++i) {
        const vec4 e = q[i] - r;
        acc[i * RPI + j] = fma(e, e, acc[i * RPI + j]);
      }
    }
  }

  [[unroll]] for (uint i = 0; i < QPI; ++i) {
    if (first_query + i >= query_count) continue;
    [[unroll]] for (uint j = 0; j < RPI; ++j) {
      const uint r = first_row + j * gl_WorkGroupSize.x;
      const vec4 s = acc[i * RPI + j];
      if (r < row_count) dist[(first_query + i) * dist_stride + dist_offset + r] = (s.x + s.y) + (s.z + s.w);
    }
  }
}
