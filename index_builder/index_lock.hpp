// The writer's lock on an index file, so that two processes never rewrite one index from two
// copies (the later rename would drop the other's update).
#pragma once

#include <string>

namespace jaguar {

/// An exclusive flock(2) on `.<name>.lock` beside the index (the index itself is replaced by a
/// rename on every write, so it cannot carry the lock). Held by a server that takes updates,
/// for its lifetime, and by jaguar-index while it rewrites a file; readers (a server without
/// updates, jaguar-recognize) take none: they keep the mapping they opened. Released when the
/// object is destroyed or the process ends, however it ends.
class IndexLock {
 public:
  /// Takes the lock, or throws std::runtime_error naming the index and the holder (as it
  /// described itself: `holder`, e.g. "jaguar-server (pid 1234, port 8080)"). With the lock
  /// held, the temporary files of a writer that crashed (`.<name>.tmp.<pid>`, writeIndex) are
  /// removed: no other writer can be writing them.
  static IndexLock acquire(const std::string& index_path, const std::string& holder);

  IndexLock() = default;
  IndexLock(IndexLock&& other) noexcept;
  IndexLock& operator=(IndexLock&& other) noexcept;
  IndexLock(const IndexLock&) = delete;
  IndexLock& operator=(const IndexLock&) = delete;
  ~IndexLock();

  bool held() const { return fd_ >= 0; }
  /// Temporary files removed when the lock was taken.
  int removedTemporaries() const { return removed_; }

 private:
  int fd_ = -1;
  int removed_ = 0;
};

/// The lock file's path for an index path.
std::string indexLockPath(const std::string& index_path);

}  // namespace jaguar
