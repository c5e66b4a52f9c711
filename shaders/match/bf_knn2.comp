#version 450
// Brute-force 2-NN: for each query descriptor (128 floats), the two nearest train descriptors
// by squared L2 distance, over the train rows of one work item per workgroup row. Any float
// values; bf_knn2_u8.comp is the faster variant for byte-valued descriptors on CPU drivers.
//
// Work shape: workgroup (x, y) takes gl_WorkGroupSize.x * QUERIES_PER_INVOCATION queries
// (held in registers; invocation i has queries i, i + size, i + 2 size, ...) against the train
// rows of work item work_base + y. All invocations of a workgroup read the same train row at
// the same time: a broadcast, which GPUs serve best from shared memory (TILE_ROWS > 0: rows
// staged cooperatively with vec4 loads); TILE_ROWS = 0 reads them from the buffer directly
// (on CPU drivers a barrier per tile only costs).
//
// Exactness: the distance is summed as fma(e, e, acc) over e = q - t. For integer-valued
// descriptors (SIFT's 0..255) every partial sum is an integer below 128 * 255^2 < 2^24, so the
// squared distances are exact, whatever the order of summation, and agree bit for bit with
// OpenCV's. Ties: train rows are visited in increasing order and only a strictly smaller
// distance displaces a kept one, so of equal distances the lower train index wins, as in
// cv::BFMatcher.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(constant_id = 3) const uint QUERIES_PER_INVOCATION = 1;
layout(constant_id = 4) const uint TILE_ROWS = 0;

const uint VEC4_PER_ROW = 32;  // 128 floats
const uint TILE_VEC4 = (TILE_ROWS > 0 ? TILE_ROWS : 1) * VEC4_PER_ROW;
const uint NONE = 0xFFFFFFFFu;

// The two nearest train rows of one query, nearest first: squared distances and indices.
// NONE with +inf where the train rows ran out.
struct Nearest2 {
  float d1, d2;
  uint i1, i2;
};

// A work item: train rows [begin, end) of the bound window, written to out[out_offset + q];
// train row t is reported as index t + index_offset (wrapping: rows relative to their set).
struct WorkItem {
  uint begin, end, out_offset, index_offset;
};

layout(std430, binding = 0) readonly buffer Queries { vec4 queries[]; };
layout(std430, binding = 1) readonly buffer Train { vec4 train[]; };
layout(std430, binding = 2) readonly buffer Work { WorkItem work[]; };
layout(std430, binding = 3) writeonly buffer Out { Nearest2 result[]; };
layout(push_constant) uniform Params {
  uint query_count;  // rows of the bound query range
  uint work_base;    // work item of workgroup row 0
};

shared vec4 tile[TILE_VEC4];

vec4 q[QUERIES_PER_INVOCATION * VEC4_PER_ROW];
float d1[QUERIES_PER_INVOCATION], d2[QUERIES_PER_INVOCATION];
uint i1[QUERIES_PER_INVOCATION], i2[QUERIES_PER_INVOCATION];

void keep(uint j, float d, uint index) {
  const bool first = d < d1[j], second = d < d2[j];
  d2[j] = first ? d1[j] : (second ? d : d2[j]);
  i2[j] = first ? i1[j] : (second ? index : i2[j]);
  d1[j] = first ? d : d1[j];
  i1[j] = first ? index : i1[j];
}

// Distances of this invocation's queries to the row at SRC[BASE ...], reported as INDEX.
#define CONSIDER(SRC, BASE, INDEX)                                                    \
  {                                                                                   \
    vec4 acc[QUERIES_PER_INVOCATION];                                                 \
    [[unroll]] for (uint j = 0; j < QUERIES_PER_INVOCATION; ++j) acc[j] = vec4(0.0);  \
    [[unroll]] for (uint k = 0; k < VEC4_PER_ROW; ++k) {                              \
      const vec4 t = SRC[(BASE) + k];                                                 \
      [[unroll]] for (uint j = 0; j < QUERIES_PER_INVOCATION; ++j) {                  \
        const vec4 e = q[j * VEC4_PER_ROW + k] - t;                                   \
        acc[j] = fma(e, e, acc[j]);                                                   \
      }                                                                               \
    }                                                                                 \
    [[unroll]] for (uint j = 0; j < QUERIES_PER_INVOCATION; ++j)                      \
      keep(j, (acc[j].x + acc[j].y) + (acc[j].z + acc[j].w), INDEX);                  \
  }

void main() {
  const WorkItem item = work[work_base + gl_WorkGroupID.y];
  const uint first_query =
      gl_WorkGroupID.x * gl_WorkGroupSize.x * QUERIES_PER_INVOCATION + gl_LocalInvocationID.x;
  [[unroll]] for (uint j = 0; j < QUERIES_PER_INVOCATION; ++j) {
    // Past the end: compute on the last query (no divergence around barriers), write nothing.
    const uint row = min(first_query + j * gl_WorkGroupSize.x, query_count - 1);
    [[unroll]] for (uint k = 0; k < VEC4_PER_ROW; ++k) {
      q[j * VEC4_PER_ROW + k] = queries[row * VEC4_PER_ROW + k];
    }
    d1[j] = d2[j] = uintBitsToFloat(0x7f800000u);
    i1[j] = i2[j] = NONE;
  }

  if (TILE_ROWS == 0) {
    for (uint t = item.begin; t < item.end; ++t) CONSIDER(train, t * VEC4_PER_ROW, t + item.index_offset)
  } else {
    for (uint t0 = item.begin; t0 < item.end; t0 += TILE_ROWS) {
      const uint rows = min(TILE_ROWS, item.end - t0);
      barrier();  // the previous tile has been read
      for (uint v = gl_LocalInvocationID.x; v < rows * VEC4_PER_ROW; v += gl_WorkGroupSize.x)
        tile[v] = train[t0 * VEC4_PER_ROW + v];
      barrier();
      for (uint r = 0; r < rows; ++r) CONSIDER(tile, r * VEC4_PER_ROW, t0 + r + item.index_offset)
    }
  }

  [[unroll]] for (uint j = 0; j < QUERIES_PER_INVOCATION; ++j) {
    const uint row = first_query + j * gl_WorkGroupSize.x;
    if (row < query_count) result[item.out_offset + row] = Nearest2(d1[j], d2[j], i1[j], i2[j]);
  }
}
