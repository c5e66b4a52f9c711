// Shapes and model layout shared by the Fisher-vector kernels (pipeline/encoding.hpp).
// The PCA output dims D are padded to DP4 vec4s; padded dims have zero PCA rows, zero means
// and zero inverse variances, so they add nothing to distances or statistics.
#ifndef JAGUAR_ENCODE_COMMON_GLSL
#define JAGUAR_ENCODE_COMMON_GLSL

layout(constant_id = 4) const uint DP4 = 21;  // padded PCA output dims / 4
layout(constant_id = 5) const uint K = 32;    // GMM components

// Descriptors have 128 values: 32 vec4s.
#define IN4 32u

// gmm[]: means mu[k * DP4 + d4], then inverse variances, then inverse standard deviations,
// each K * DP4 vec4s.
#define GMM_MEAN(k, d4) ((k) * DP4 + (d4))
#define GMM_INV_VAR(k, d4) (K * DP4 + (k) * DP4 + (d4))
#define GMM_INV_SIGMA(k, d4) (2u * K * DP4 + (k) * DP4 + (d4))
// scalars[]: log w_k - 1/2 sum_d log var_kd (a huge negative number for skipped components),
// then the Fisher prefixes 1/sqrt(w_k) and 1/sqrt(2 w_k) (0 for skipped components).
#define LOG_CONST(k) (k)
#define PREFIX_U(k) (K + (k))
#define PREFIX_V(k) (2u * K + (k))

// Posterior terms under this are dropped, as vl_fisher_encode does.
const float kPosteriorFloor = 1e-6;

#endif
