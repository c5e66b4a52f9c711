#version 450
// Vocabulary::quantize on the device (retrieval/vulkan_vocabulary.hpp): invocation i takes
// descriptor row i to RootSIFT (the square root of the L1-normalised row), descends the tree
// greedily (at each node the child slot of least |c|^2 - 2 q.c) and writes the nearest leaf of
// the last node, then its next nearest leaves (the nearest repeated where there are fewer).
// A centre is 128 bytes (Vocabulary::centres), read as 8 uvec4 and widened by unpackUnorm4x8
// (byte / 255), times `scale`: a quarter of the loads of floats. With `signatures`, it also
// writes row i's Hamming signature in its nearest word (Vocabulary::signatures): the RootSIFT
// less the word's centre, times the fixed signs, its halves added, then the Walsh-Hadamard
// transform of those 64 (Vocabulary::signatureOf: the same additions in the same order); bit b
// is coefficient b's sign.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

const uint kMaxBranching = 16u;  // VulkanVocabulary::kMaxBranching
const int kNoChild = int(0x80000000u);
const uint kMaxLevels = 64u;  // a guard: trees are at most 30 levels deep

layout(std430, binding = 0) readonly buffer Descriptors { vec4 desc[]; };  // rows x 32
// The centres (slots x 8 uvec4 of 16 bytes) in up to four pieces of piece_slots slots each.
layout(std430, binding = 1) readonly buffer Centres0 { uvec4 centres0[]; };
layout(std430, binding = 5) readonly buffer Centres1 { uvec4 centres1[]; };
layout(std430, binding = 6) readonly buffer Centres2 { uvec4 centres2[]; };
layout(std430, binding = 7) readonly buffer Centres3 { uvec4 centres3[]; };
layout(std430, binding = 2) readonly buffer Norms { float norms[]; };      // per slot
layout(std430, binding = 3) readonly buffer Children { int children[]; };  // per slot
layout(std430, binding = 4) writeonly buffer Words { uint words[]; };      // rows x alternatives
layout(std430, binding = 8) readonly buffer Signs { vec4 signs[]; };  // 128 of +-1: 32
layout(std430, binding = 9) writeonly buffer Signatures { uvec2 signatures[]; };  // rows
layout(push_constant) uniform Params {
  uint rows;
  uint branching;
  uint alternatives;
  uint piece_slots;
  float scale;  // Vocabulary::step() x 255
  uint with_signatures;
};

// q . centre of child slot `slot` / scale, four partial sums added pairwise.
#define DOT_IN(buffer)                                         \
  [[unroll]] for (uint k = 0; k < 8u; ++k) {                   \
    const uvec4 c = buffer[local * 8u + k];                    \
    acc = fma(q[4u * k], unpackUnorm4x8(c.x), acc);            \
    acc = fma(q[4u * k + 1u], unpackUnorm4x8(c.y), acc);       \
    acc = fma(q[4u * k + 2u], unpackUnorm4x8(c.z), acc);       \
    acc = fma(q[4u * k + 3u], unpackUnorm4x8(c.w), acc);       \
  }

// q less the centre of slot `slot`, in place.
#define RESIDUAL_IN(buffer)                                 \
  [[unroll]] for (uint k = 0; k < 8u; ++k) {                \
    const uvec4 c = buffer[local * 8u + k];                 \
    q[4u * k] -= scale * unpackUnorm4x8(c.x);               \
    q[4u * k + 1u] -= scale * unpackUnorm4x8(c.y);          \
    q[4u * k + 2u] -= scale * unpackUnorm4x8(c.z);          \
    q[4u * k + 3u] -= scale * unpackUnorm4x8(c.w);          \
  }

void main() {
  const uint r = flatInvocationIndex();
  if (r >= rows) return;
  vec4 q[32];
  float sum = 0.0;
  [[unroll]] for (uint k = 0; k < 32u; ++k) {
    q[k] = max(desc[r * 32u + k], vec4(0.0));
    sum += (q[k].x + q[k].y) + (q[k].z + q[k].w);
  }
  const float s = sum > 0.0 ? 1.0 / sum : 0.0;
  [[unroll]] for (uint k = 0; k < 32u; ++k) q[k] = sqrt(q[k] * s);

  float leaf_d[kMaxBranching];
  uint leaf_w[kMaxBranching];
  uint node = 0u;
  for (uint level = 0u; level < kMaxLevels; ++level) {
    const uint first = node * branching;
    uint best = first;
    float best_d = 1.0 / 0.0;
    uint leaves = 0u;
    for (uint slot = first; slot < first + branching; ++slot) {
      const int child = children[slot];
      if (child == kNoChild) continue;
      vec4 acc = vec4(0.0);
      const uint piece = slot / piece_slots, local = slot - piece * piece_slots;
      if (piece == 0u) {
        DOT_IN(centres0)
      } else if (piece == 1u) {
        DOT_IN(centres1)
      } else if (piece == 2u) {
        DOT_IN(centres2)
      } else {
        DOT_IN(centres3)
      }
      const float d = norms[slot] - 2.0 * scale * ((acc.x + acc.y) + (acc.z + acc.w));
      if (d < best_d) {
        best_d = d;
        best = slot;
      }
      if (child < 0) {
        // Insertion by (distance, word): the nearest leaves first, as the CPU's partial sort.
        const uint w = uint(-(child + 1));
        uint at = leaves;
        while (at > 0u && (leaf_d[at - 1u] > d || (leaf_d[at - 1u] == d && leaf_w[at - 1u] > w))) {
          leaf_d[at] = leaf_d[at - 1u];
          leaf_w[at] = leaf_w[at - 1u];
          --at;
        }
        leaf_d[at] = d;
        leaf_w[at] = w;
        ++leaves;
      }
    }
    if (children[best] >= 0) {
      node = uint(children[best]);
      continue;
    }
    for (uint a = 0u; a < alternatives; ++a) words[r * alternatives + a] = leaf_w[min(a, leaves - 1u)];
    if (with_signatures != 0u) {
      const uint piece = best / piece_slots, local = best - piece * piece_slots;
      if (piece == 0u) {
        RESIDUAL_IN(centres0)
      } else if (piece == 1u) {
        RESIDUAL_IN(centres1)
      } else if (piece == 2u) {
        RESIDUAL_IN(centres2)
      } else {
        RESIDUAL_IN(centres3)
      }
      vec4 u[16];
      [[unroll]] for (uint k = 0; k < 16u; ++k) u[k] = signs[k] * q[k] + signs[k + 16u] * q[k + 16u];
      // Strides 1 and 2 inside each vec4, then 4 to 32 across them.
      [[unroll]] for (uint k = 0; k < 16u; ++k) {
        const vec4 a = u[k];
        const vec4 b = vec4(a.x + a.y, a.x - a.y, a.z + a.w, a.z - a.w);
        u[k] = vec4(b.x + b.z, b.y + b.w, b.x - b.z, b.y - b.w);
      }
      [[unroll]] for (uint h = 1u; h < 16u; h *= 2u) {
        [[unroll]] for (uint i = 0u; i < 16u; i += 2u * h) {
          [[unroll]] for (uint j = i; j < i + h; ++j) {
            const vec4 a = u[j], b = u[j + h];
            u[j] = a + b;
            u[j + h] = a - b;
          }
        }
      }
      uvec2 bits = uvec2(0u);
      [[unroll]] for (uint k = 0; k < 16u; ++k) {
        const uvec4 set = uvec4(greaterThan(u[k], vec4(0.0)));
        const uint nibble = set.x | (set.y << 1u) | (set.z << 2u) | (set.w << 3u);
        if (k < 8u)
          bits.x |= nibble << (4u * k);
        else
          bits.y |= nibble << (4u * (k - 8u));
      }
      signatures[r] = bits;
    }
    return;
  }
}
