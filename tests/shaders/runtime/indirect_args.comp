#version 450
// Turns an item count into VkDispatchIndirectCommand {ceil(count / ITEMS_PER_GROUP), 1, 1},
// so that the next stage is sized on the device, without a read-back.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 3) const uint ITEMS_PER_GROUP = 64;

layout(std430, binding = 0) readonly buffer Count { uint count[]; };
layout(std430, binding = 1) writeonly buffer Args { uint args[]; };

void main() {
  if (gl_GlobalInvocationID.x == 0) {
    args[0] = (count[0] + ITEMS_PER_GROUP - 1) / ITEMS_PER_GROUP;
    args[1] = 1;
    args[2] = 1;
  }
}
