#version 450
// The 16-bit blur with 32-bit stores: image/gaussian_blur16.glsl.
#extension GL_GOOGLE_include_directive : require
#include "image/gaussian_blur16.glsl"
