// Conventions every Jaguar kernel follows (runtime/kernel.hpp mirrors them):
//  - specialization constants 0, 1, 2 are the workgroup size;
//  - constants from id 3 on are the kernel's own (items per invocation and the like);
//  - set 0, binding i is storage buffer i; parameters travel as push constants.
#ifndef JAGUAR_COMMON_GLSL
#define JAGUAR_COMMON_GLSL

layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z_id = 2) in;

// Linear workgroup index of a 1D job dispatched as a 2D grid (Kernel::gridFor), which
// is how jobs of more than maxComputeWorkGroupCount[0] (65535 on many devices) groups run.
uint flatWorkgroupIndex() { return gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x; }
uint flatInvocationIndex() { return flatWorkgroupIndex() * gl_WorkGroupSize.x + gl_LocalInvocationID.x; }

// A job of `lines` x n items run as a 1D grid over lines * n invocations (Kernel::gridFor):
// invocation i is item (i % lines, i / lines). The compiled kernel then serves every image
// size (its workgroup shape is the device's, not the image's), and only the job's last
// workgroup idles lanes. The quotient comes from a float division (an integer one is a scalar
// division per lane on CPU drivers), exact after the two corrections for i < 2^24.
ivec2 lineAndRow(int lines) {
  const int i = int(flatInvocationIndex());
  int q = int(float(i) / float(lines));
  int r = i - q * lines;
  q += r < 0 ? -1 : r >= lines ? 1 : 0;
  return ivec2(i - q * lines, q);
}

#endif
