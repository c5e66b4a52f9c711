#version 450
// SIFT descriptors with paired-bin histograms (64-bit words): sift/descriptor.glsl.
#extension GL_GOOGLE_include_directive : require
#extension GL_ARB_gpu_shader_int64 : require
#define PAIRED_BINS
#include "sift/descriptor.glsl"
