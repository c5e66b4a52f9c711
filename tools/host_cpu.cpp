#include "tools/host_cpu.hpp"

#include <dirent.h>

#include <cstdlib>
#include <ctime>
#include <string>

namespace jaguar::bench {

namespace {

double cpuMs(clockid_t clock) {
  timespec t{};
  if (clock_gettime(clock, &t) != 0) return 0;  // the thread has ended: nothing more to count
  return double(t.tv_sec) * 1e3 + double(t.tv_nsec) * 1e-6;
}

// The CPU-time clock of thread `tid` of this process: the clock id that glibc's
// pthread_getcpuclockid makes (Linux's CPUCLOCK_PERTHREAD | CPUCLOCK_SCHED over ~tid), for a
// thread this process did not start itself and holds no pthread_t of.
clockid_t threadClock(pid_t tid) { return clockid_t((~unsigned(tid) << 3) | 6u); }

}  // namespace

std::set<pid_t> HostCpuClock::threads() {
  std::set<pid_t> out;
  if (DIR* dir = opendir("/proc/self/task")) {
    while (dirent* e = readdir(dir))
      if (e->d_name[0] != '.') out.insert(pid_t(std::atoi(e->d_name)));
    closedir(dir);
  }
  return out;
}

void HostCpuClock::driverThreadsSince(const std::set<pid_t>& before) {
  for (pid_t t : threads())
    if (!before.count(t)) driver_.insert(t);
}

double HostCpuClock::driverMs() const {
  double ms = 0;
  for (pid_t t : driver_) ms += cpuMs(threadClock(t));
  return ms;
}

double HostCpuClock::hostMs() const { return cpuMs(CLOCK_PROCESS_CPUTIME_ID) - driverMs(); }

}  // namespace jaguar::bench
