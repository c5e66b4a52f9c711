#version 450
// Appends every value above a threshold to `selected`, counting them in counter[0].
// One atomic per subgroup: the subgroup's survivors are ranked with a ballot.
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_ballot : require
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(std430, binding = 0) readonly buffer In { float values[]; };
layout(std430, binding = 1) writeonly buffer Out { float selected[]; };
layout(std430, binding = 2) buffer Counter { uint counter[]; };
layout(push_constant) uniform Params {
  uint n;
  float threshold;
};

void main() {
  const uint i = gl_GlobalInvocationID.x;
  const bool keep = i < n && values[i] > threshold;
  const uvec4 ballot = subgroupBallot(keep);
  const uint count = subgroupBallotBitCount(ballot);
  uint base = 0;
  if (subgroupElect() && count > 0) base = atomicAdd(counter[0], count);
  base = subgroupBroadcastFirst(base);
  if (keep) selected[base + subgroupBallotExclusiveBitCount(ballot)] = values[i];
}
