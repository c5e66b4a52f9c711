#version 450
// The 16-bit blur with 64-bit stores (shaderInt64): image/gaussian_blur16.glsl.
#extension GL_GOOGLE_include_directive : require
#extension GL_ARB_gpu_shader_int64 : require
#define STORE64
#include "image/gaussian_blur16.glsl"
