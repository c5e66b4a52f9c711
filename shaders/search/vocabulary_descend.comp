#version 450
// Vocabulary::quantize on the device (retrieval/vulkan_vocabulary.hpp): invocation i takes
// descriptor row i to RootSIFT (the square root of the L1-normalised row), descends the tree
// greedily (at each node the child slot of least |c|^2 - 2 q.c) and writes the nearest leaf of
// the last node, then its next nearest leaves (the nearest repeated where there are fewer).
// A centre is 128 bytes (Vocabulary::centres), read as 8 texels of 16 bytes: a quarter of the
// loads of floats. Its bytes are dotted as the CPU does (Vocabulary's dotBytes: q . bytes, then
// times 2 step), so the two agree but for sums in another order. With `signatures`, it also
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

// The inputs are texel buffers (Access::Texels4 and Texels): CPU drivers fetch texels with
// vector gathers, where a storage buffer's lanes load one at a time.
layout(binding = 0) uniform usamplerBuffer desc;  // rows x 32 texels of 4 float bits
// The centres (slots x 8 texels of 16 bytes) in up to four pieces of piece_slots slots each.
layout(binding = 1) uniform usamplerBuffer centres0;
layout(binding = 5) uniform usamplerBuffer centres1;
layout(binding = 6) uniform usamplerBuffer centres2;
layout(binding = 7) uniform usamplerBuffer centres3;
layout(binding = 2) uniform usamplerBuffer norms_texels;     // per slot, float bits
layout(binding = 3) uniform usamplerBuffer children_texels;  // per slot, int bits
float norms(uint slot) { return uintBitsToFloat(texelFetch(norms_texels, int(slot)).x); }
int children(uint slot) { return int(texelFetch(children_texels, int(slot)).x); }
layout(std430, binding = 4) writeonly buffer Words { uint words[]; };      // rows x alternatives
layout(std430, binding = 8) readonly buffer Signs { vec4 signs[]; };  // 128 of +-1: 32
layout(std430, binding = 9) writeonly buffer Signatures { uvec2 signatures[]; };  // rows
layout(push_constant) uniform Params {
  uint rows;
  uint branching;
  uint alternatives;
  uint piece_slots;
  float step;  // Vocabulary::step(): a centre's component is its byte times this
  uint with_signatures;
};

// The four bytes of x, lowest first, as floats.
vec4 bytesOf(uint x) { return vec4(uvec4(x & 0xFFu, (x >> 8u) & 0xFFu, (x >> 16u) & 0xFFu, x >> 24u)); }

// q . centre of child slot `slot` / step, four partial sums added pairwise.
#define DOT_IN(buffer)                                         \
  [[unroll]] for (uint k = 0; k < 8u; ++k) {                   \
    const uvec4 c = texelFetch(buffer, int(local * 8u + k));   \
    acc = fma(q[4u * k], bytesOf(c.x), acc);                   \
    acc = fma(q[4u * k + 1u], bytesOf(c.y), acc);              \
    acc = fma(q[4u * k + 2u], bytesOf(c.z), acc);              \
    acc = fma(q[4u * k + 3u], bytesOf(c.w), acc);              \
  }

// q less the centre of slot `slot`, in place.
#define RESIDUAL_IN(buffer)                                    \
  [[unroll]] for (uint k = 0; k < 8u; ++k) {                   \
    const uvec4 c = texelFetch(buffer, int(local * 8u + k));   \
    q[4u * k] -= step * bytesOf(c.x);                          \
    q[4u * k + 1u] -= step * bytesOf(c.y);                     \
    q[4u * k + 2u] -= step * bytesOf(c.z);                     \
    q[4u * k + 3u] -= step * bytesOf(c.w);                     \
  }

void main() {
  const uint r = flatInvocationIndex();
  if (r >= rows) return;
  vec4 q[32];
  float sum = 0.0;
  [[unroll]] for (uint k = 0; k < 32u; ++k) {
    q[k] = max(uintBitsToFloat(texelFetch(desc, int(r * 32u + k))), vec4(0.0));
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
      const int child = children(slot);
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
      const float d = norms(slot) - 2.0 * step * ((acc.x + acc.y) + (acc.z + acc.w));
      if (d < best_d) {
        best_d = d;
        best = slot;
      }
      if (child < 0 && alternatives > 1u) {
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
    if (children(best) >= 0) {
      node = uint(children(best));
      continue;
    }
    if (alternatives == 1u)
      words[r] = uint(-(children(best) + 1));
    else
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
