// The CPU time a request costs the host, for jaguar-bench latency: the process's CPU time less
// that of the device driver's threads (lavapipe runs the "device" on threads of this process).
// The driver's threads are the ones that appear while the Vulkan contexts are made
// (HostCpuClock::driverThreadsSince). Linux only; valid while one request at a time runs.
#pragma once

#include <sys/types.h>

#include <set>

namespace jaguar::bench {

class HostCpuClock {
 public:
  /// The threads of this process now.
  static std::set<pid_t> threads();
  /// Marks the threads that appeared since `before` as the driver's.
  void driverThreadsSince(const std::set<pid_t>& before);
  /// Milliseconds of CPU time of this process's threads, living and ended, less the driver's.
  double hostMs() const;
  /// The driver's threads' CPU time (ms).
  double driverMs() const;
  size_t driverThreadCount() const { return driver_.size(); }

 private:
  std::set<pid_t> driver_;
};

}  // namespace jaguar::bench
