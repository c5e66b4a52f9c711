#version 450
// The k nearest entries of each query's piece of candidates, nearest first, as (distance,
// index) pairs: the top-k of exact search (shaders/search/distances.comp wrote the distances).
// Two inputs, by PAIRS:
//   0: rows of a distance matrix, entry e of query q at data[q * stride + e], index e;
//   1: pairs (distance bits, index) of earlier passes at data[q * stride + 2 e], to merge
//      pieces: entries with index NONE are padding.
// Workgroup (x, y) = piece x of query y: entries [x * piece, min(count, (x + 1) * piece)),
// output at result[(y * gl_NumWorkGroups.x + x) * k + j], j < k, padded with (+inf, NONE).
//
// Each invocation keeps a sorted list of its entries (every workgroup-size-th) in shared memory
// by insertion: after the first k entries an insertion is rare (a new entry must beat the
// list's last), so the scan costs a load and a comparison per entry. One invocation then merges
// the lists. Entries are ordered by (distance, index), so ties go to the lower index, and non-
// finite distances (never written by distances.comp for finite inputs) are skipped.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const uint CAPACITY = 128;  // largest k
layout(constant_id = 4) const uint PAIRS = 0;

const uint NONE = 0xFFFFFFFFu;

struct Pair {
  float d;
  uint i;
};

layout(std430, binding = 0) readonly buffer Data { uint data[]; };
layout(std430, binding = 1) writeonly buffer Result { Pair result[]; };
layout(push_constant) uniform Params {
  uint k;       // at most CAPACITY
  uint count;   // entries per query
  uint stride;  // uints between consecutive queries' entries
  uint piece;   // entries per workgroup
};

shared float list_d[gl_WorkGroupSize.x * CAPACITY];
shared uint list_i[gl_WorkGroupSize.x * CAPACITY];
shared uint list_n[gl_WorkGroupSize.x];
shared uint head[gl_WorkGroupSize.x];

bool before(float da, uint ia, float db, uint ib) { return da < db || (da == db && ia < ib); }

void main() {
  const float INF = uintBitsToFloat(0x7f800000u);
  const uint lane = gl_LocalInvocationID.x, base = lane * CAPACITY;
  const uint begin = gl_WorkGroupID.x * piece, end = min(count, begin + piece);
  const uint input_base = gl_WorkGroupID.y * stride;
  uint n = 0;
  for (uint e = begin + lane; e < end; e += gl_WorkGroupSize.x) {
    float d;
    uint index;
    if (PAIRS == 0) {
      d = uintBitsToFloat(data[input_base + e]);
      index = e;
    } else {
      d = uintBitsToFloat(data[input_base + 2 * e]);
      index = data[input_base + 2 * e + 1];
    }
    if (!(d < INF) || index == NONE) continue;
    if (n == k && !before(d, index, list_d[base + k - 1], list_i[base + k - 1])) continue;
    uint j = min(n, k - 1);  // the free slot: the last one when the list is full
    while (j > 0 && before(d, index, list_d[base + j - 1], list_i[base + j - 1])) {
      list_d[base + j] = list_d[base + j - 1];
      list_i[base + j] = list_i[base + j - 1];
      --j;
    }
    list_d[base + j] = d;
    list_i[base + j] = index;
    n = min(n + 1, k);
  }
  list_n[lane] = n;
  head[lane] = 0;
  barrier();

  if (lane != 0) return;
  const uint out_base = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * k;
  for (uint j = 0; j < k; ++j) {
    float best_d = INF;
    uint best_i = NONE, best_lane = NONE;
    for (uint l = 0; l < gl_WorkGroupSize.x; ++l) {
      const uint h = head[l];
      if (h < list_n[l] && before(list_d[l * CAPACITY + h], list_i[l * CAPACITY + h], best_d, best_i)) {
        best_d = list_d[l * CAPACITY + h];
        best_i = list_i[l * CAPACITY + h];
        best_lane = l;
      }
    }
    if (best_lane != NONE) head[best_lane] += 1;
    result[out_base + j] = Pair(best_d, best_i);
  }
}
