#include "tools/bench_server.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <thread>

// After Eigen: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

namespace jaguar::bench {
namespace {

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

ServerProcess::ServerProcess(const std::string& program, const std::vector<std::string>& args,
                             double timeout_s, bool clean_driver_cache_env) {
  char name[] = "/tmp/jaguar-bench-server-XXXXXX";
  const int fd = ::mkstemp(name);
  if (fd < 0) throw std::runtime_error("cannot create a log file in /tmp");
  log_ = name;
  started_ = now();
  pid_ = ::fork();
  if (pid_ < 0) {
    ::close(fd);
    throw std::runtime_error("cannot start " + program + " (fork failed)");
  }
  if (pid_ == 0) {
    ::dup2(fd, STDERR_FILENO);
    if (clean_driver_cache_env) {
      ::unsetenv("MESA_SHADER_CACHE_DIR");
      ::unsetenv("MESA_SHADER_CACHE_DISABLE");
    }
    std::vector<char*> argv = {const_cast<char*>(program.c_str())};
    for (const std::string& s : args) argv.push_back(const_cast<char*>(s.c_str()));
    argv.push_back(nullptr);
    ::execv(program.c_str(), argv.data());
    std::_Exit(127);
  }
  ::close(fd);
  try {
    while (port_ == 0) {
      const std::string text = log();
      const size_t at = text.find("listening on http://");
      if (at != std::string::npos) {
        const size_t colon = text.find(':', at + 20);
        if (colon != std::string::npos) port_ = std::atoi(text.c_str() + colon + 1);
      }
      if (text.find("error:") != std::string::npos) throw std::runtime_error(program + " failed: " + text);
      int status = 0;
      if (port_ == 0 && ::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        throw std::runtime_error(program + " exited at once: " + text);
      }
      if (port_ == 0 && now() - started_ > timeout_s)
        throw std::runtime_error(program + " did not listen within " + std::to_string(int(timeout_s)) +
                                 " s: " + text);
      if (port_ == 0) std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  } catch (...) {
    shutdown();
    throw;
  }
}

ServerProcess::~ServerProcess() { shutdown(); }

void ServerProcess::shutdown() {
  if (pid_ > 0) {
    ::kill(pid_, SIGTERM);
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
  }
  if (!log_.empty()) std::remove(log_.c_str());
  log_.clear();
}

std::string ServerProcess::log() const {
  std::ifstream in(log_);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

double ServerProcess::waitReady(double timeout_s) {
  httplib::Client c("127.0.0.1", port_);
  c.set_connection_timeout(5, 0);
  c.set_read_timeout(5, 0);
  for (;;) {
    const auto res = c.Get("/readyz");
    if (res && res->status == 200) return now() - started_;
    const std::string text = log();
    if (text.find("error:") != std::string::npos) throw std::runtime_error("the server failed: " + text);
    if (now() - started_ > timeout_s)
      throw std::runtime_error("the server was not ready within " + std::to_string(int(timeout_s)) + " s");
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

std::string siblingServer() {
  char self[4096];
  const ssize_t n = ::readlink("/proc/self/exe", self, sizeof self - 1);
  if (n <= 0) return "jaguar-server";
  self[n] = 0;
  const std::filesystem::path p =
      std::filesystem::path(self).parent_path().parent_path() / "host" / "jaguar-server";
  return std::filesystem::exists(p) ? p.string() : "jaguar-server";
}

}  // namespace jaguar::bench
