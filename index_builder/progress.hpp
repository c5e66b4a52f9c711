// A progress bar for long offline work (index builds, dataset generation, evaluation).
#pragma once

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <exception>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

namespace jaguar {

/// With rate and ETA on a terminal; plain lines otherwise, one each time a tenth more is done
/// and one at the end. Call with (done, total); not thread-safe (call from one thread, or under
/// a lock).
class ProgressBar {
 public:
  explicit ProgressBar(std::string what, std::string unit = "images")
      : what_(std::move(what)), unit_(std::move(unit)), tty_(::isatty(STDERR_FILENO)) {}
  void operator()(size_t done, size_t total) {
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    const double rate = s > 0 ? double(done) / s : 0;
    const double eta = rate > 0 ? double(total - done) / rate : 0;
    if (tty_) {
      const int width = 30, filled = total ? int(width * done / total) : width;
      std::fprintf(stderr, "\r%s [%s%s] %zu/%zu  %.1f %s/s  ETA %.0f s ", what_.c_str(),
                   std::string(size_t(filled), '#').c_str(), std::string(size_t(width - filled), '.').c_str(),
                   done, total, rate, unit_.c_str(), eta);
      if (done == total) std::fprintf(stderr, "\n");
    } else {
      const size_t tenths = total ? std::min<size_t>(10, done * 10 / total) : 10;
      if (tenths > printed_tenths_) {  // the end is the tenth tenth
        printed_tenths_ = tenths;
        std::fprintf(stderr, "%s: %zu/%zu (%.1f %s/s, ETA %.0f s)\n", what_.c_str(), done, total, rate,
                     unit_.c_str(), eta);
      }
    }
    std::fflush(stderr);
  }

 private:
  std::string what_, unit_;
  bool tty_;
  size_t printed_tenths_ = 0;  // plain lines: the tenths of the work reported so far
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
};

/// Runs body(i, thread) for every i < n on `threads` threads (thread = 0..threads-1, for state
/// each thread owns), items taken in order as threads free up, with `bar` advanced per item. The
/// first exception stops the work and is rethrown here.
inline void forEachWithProgress(size_t n, int threads, ProgressBar& bar,
                                const std::function<void(size_t, int)>& body) {
  std::atomic<size_t> next{0}, done{0};
  std::mutex mutex;
  std::exception_ptr failure;
  auto worker = [&](int thread) {
    for (size_t i; (i = next++) < n;) {
      try {
        body(i, thread);
      } catch (...) {
        std::lock_guard lock(mutex);
        if (!failure) failure = std::current_exception();
        next = n;
        return;
      }
      std::lock_guard lock(mutex);
      bar(++done, n);
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::max(1, threads); ++t) pool.emplace_back(worker, t);
  for (std::thread& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
}

}  // namespace jaguar
