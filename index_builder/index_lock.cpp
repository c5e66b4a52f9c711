#include "index_builder/index_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <stdexcept>

namespace jaguar {

namespace fs = std::filesystem;

std::string indexLockPath(const std::string& index_path) {
  const fs::path p(index_path);
  std::string name = ".";
  name.append(p.filename().string()).append(".lock");
  return (p.has_parent_path() ? p.parent_path() / name : fs::path(name)).string();
}

IndexLock IndexLock::acquire(const std::string& index_path, const std::string& holder) {
  const std::string path = indexLockPath(index_path);
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0)
    throw std::runtime_error("cannot open the lock file " + path + ": " + std::strerror(errno));
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int why = errno;
    char text[512] = {};
    const ssize_t n = ::pread(fd, text, sizeof text - 1, 0);
    ::close(fd);
    if (why != EWOULDBLOCK)
      throw std::runtime_error("cannot lock " + path + ": " + std::strerror(why));
    const std::string who = n > 0 ? std::string(text, size_t(n)) : std::string("another process");
    throw std::runtime_error(
        index_path + " is being updated by " + who +
        ": stop it first, or send the update to that server (POST, PATCH or DELETE under /v1/images)");
  }
  IndexLock lock;
  lock.fd_ = fd;
  // Who holds it, for the message above (best effort: the lock is the flock, not this text).
  if (::ftruncate(fd, 0) == 0) {
    const ssize_t ignored = ::pwrite(fd, holder.data(), holder.size(), 0);
    (void)ignored;
  }
  // A crashed writer's temporary files (writeIndex names them .<name>.tmp.<pid>).
  const fs::path index(index_path);
  const fs::path dir = index.has_parent_path() ? index.parent_path() : fs::path(".");
  std::string prefix = ".";
  prefix.append(index.filename().string()).append(".tmp.");
  std::error_code ec;
  for (const fs::directory_entry& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (name.rfind(prefix, 0) == 0 && e.is_regular_file(ec) && fs::remove(e.path(), ec)) ++lock.removed_;
  }
  return lock;
}

IndexLock::IndexLock(IndexLock&& other) noexcept : fd_(other.fd_), removed_(other.removed_) { other.fd_ = -1; }


IndexLock& IndexLock::operator=(IndexLock&& other) noexcept {
  if (this != &other) {
    IndexLock released(std::move(*this));
    fd_ = other.fd_;
    removed_ = other.removed_;
    other.fd_ = -1;
  }
  return *this;
}

IndexLock::~IndexLock() {
  if (fd_ < 0) return;
  // The holder's text goes with the lock (a crash leaves it, but no lock beside it).
  const int ignored = ::ftruncate(fd_, 0);
  (void)ignored;
  ::close(fd_);  // closing the last descriptor releases the flock
}

}  // namespace jaguar
