#version 450
// SIFT descriptors with float histograms: sift/descriptor.glsl.
#extension GL_GOOGLE_include_directive : require
#include "sift/descriptor.glsl"
