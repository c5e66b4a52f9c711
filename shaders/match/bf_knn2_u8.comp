#version 450
// bf_knn2.comp for descriptors whose values are integers 0..255 (SIFT's, OpenCV's scale),
// stored as bytes, four to a uint (element 4w + k in byte k of word w): what CPU drivers run.
//
// Why a second kernel: llvmpipe loads storage buffers one invocation at a time (a loop over
// the SIMD lanes with a bounds check per component), uniform address or not, so on a CPU the
// cost is in the number of load instructions. Bytes bring 16 values per uvec4 load instead of
// 4 floats, and QUERIES_PER_INVOCATION queries in registers share each load.
//
// Distances by the expansion |q - t|^2 = |q|^2 + |t|^2 - 2 q.t: one fma per value and query.
// Exact: with values 0..255 each term and every partial sum is an integer at most
// 2 * 128 * 255^2 < 2^24, so the result equals the directly summed squared distance bit for
// bit. Ties: as bf_knn2.comp (lower train index first).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(constant_id = 3) const uint QUERIES_PER_INVOCATION = 8;

const uint UVEC4_PER_ROW = 8;  // 128 bytes
const uint VEC4_PER_ROW = 32;
const uint NONE = 0xFFFFFFFFu;

struct Nearest2 {
  float d1, d2;  // squared distances
  uint i1, i2;
};

struct WorkItem {
  uint begin, end, out_offset, index_offset;
};

layout(std430, binding = 0) readonly buffer Queries { uvec4 queries[]; };
layout(std430, binding = 1) readonly buffer Train { uvec4 train[]; };
layout(std430, binding = 2) readonly buffer Work { WorkItem work[]; };
layout(std430, binding = 3) writeonly buffer Out { Nearest2 result[]; };
layout(push_constant) uniform Params {
  uint query_count;
  uint work_base;
};

vec4 q[QUERIES_PER_INVOCATION * VEC4_PER_ROW];
float qq[QUERIES_PER_INVOCATION];
float d1[QUERIES_PER_INVOCATION], d2[QUERIES_PER_INVOCATION];
uint i1[QUERIES_PER_INVOCATION], i2[QUERIES_PER_INVOCATION];

vec4 unpackBytes(uint w) { return vec4(uvec4(w, w >> 8, w >> 16, w >> 24) & 0xFFu); }

void keep(uint j, float d, uint index) {
  const bool first = d < d1[j], second = d < d2[j];
  d2[j] = first ? d1[j] : (second ? d : d2[j]);
  i2[j] = first ? i1[j] : (second ? index : i2[j]);
  d1[j] = first ? d : d1[j];
  i1[j] = first ? index : i1[j];
}

void main() {
  const WorkItem item = work[work_base + gl_WorkGroupID.y];
  const uint first_query =
      gl_WorkGroupID.x * gl_WorkGroupSize.x * QUERIES_PER_INVOCATION + gl_LocalInvocationID.x;
  [[unroll]] for (uint j = 0; j < QUERIES_PER_INVOCATION; ++j) {
    // Past the end: compute on the last query, write nothing.
    const uint row = min(first_query + j * gl_WorkGroupSize.x, query_count - 1);
    vec4 sq = vec4(0.0);
    [[unroll]] for (uint m = 0; m < UVEC4_PER_ROW; ++m) {
      const uvec4 w = queries[row * UVEC4_PER_ROW + m];
      [[unroll]] for (uint c = 0; c < 4; ++c) {
        const vec4 v = unpackBytes(w[c]);
        q[j * VEC4_PER_ROW + m * 4 + c] = v;
        sq = fma(v, v, sq);
      }
    }
    qq[j] = (sq.x + sq.y) + (sq.z + sq.w);
    d1[j] = d2[j] = uintBitsToFloat(0x7f800000u);
    i1[j] = i2[j] = NONE;
  }

  for (uint t = item.begin; t < item.end; ++t) {
    vec4 tt = vec4(0.0);
    vec4 dot4[QUERIES_PER_INVOCATION];
    [[unroll]] for (uint j = 0; j < QUERIES_PER_INVOCATION; ++j) dot4[j] = vec4(0.0);
    [[unroll]] for (uint m = 0; m < UVEC4_PER_ROW; ++m) {
      const uvec4 w = train[t * UVEC4_PER_ROW + m];
      [[unroll]] for (uint c = 0; c < 4; ++c) {
        const vec4 v = unpackBytes(w[c]);
        tt = fma(v, v, tt);
        [[unroll]] for (uint j = 0; j < QUERIES_PER_INVOCATION; ++j) {
          dot4[j] = fma(q[j * VEC4_PER_ROW + m * 4 + c], v, dot4[j]);
        }
      }
    }
    const float t2 = (tt.x + tt.y) + (tt.z + tt.w);
    [[unroll]] for (uint j = 0; j < QUERIES_PER_INVOCATION; ++j) {
      const float qt = (dot4[j].x + dot4[j].y) + (dot4[j].z + dot4[j].w);
      keep(j, (qq[j] + t2) - 2.0 * qt, t + item.index_offset);
    }
  }

  [[unroll]] for (uint j = 0; j < QUERIES_PER_INVOCATION; ++j) {
    const uint row = first_query + j * gl_WorkGroupSize.x;
    if (row < query_count) result[item.out_offset + row] = Nearest2(d1[j], d2[j], i1[j], i2[j]);
  }
}
