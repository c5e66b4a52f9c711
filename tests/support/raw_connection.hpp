// A loopback TCP connection speaking raw bytes, for tests of what HTTP clients cannot send:
// malformed framing, stalls, many connections.
#pragma once

#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <string>

namespace jaguar::test {

class Raw {
 public:
  explicit Raw(int port) : fd_(::socket(AF_INET, SOCK_STREAM, 0)) {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(uint16_t(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  }
  ~Raw() { ::close(fd_); }
  Raw(const Raw&) = delete;
  bool connected() const { return connected_; }
  /// False once the server has closed (or reset) the connection.
  bool send(const std::string& bytes) { return ::send(fd_, bytes.data(), bytes.size(), MSG_NOSIGNAL) == ssize_t(bytes.size()); }
  /// Reads until the server closes or `seconds` pass; true when it closed.
  bool readUntilClosed(double seconds) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    char buffer[4096];
    while (std::chrono::steady_clock::now() < end) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 20) > 0) {
        const ssize_t n = ::read(fd_, buffer, sizeof buffer);
        if (n <= 0) return true;
        received.append(buffer, size_t(n));
      }
    }
    return false;
  }
  /// Reads until `count` responses' heads and bodies are in, or `seconds` pass.
  bool readResponses(int count, double seconds) {
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
    char buffer[4096];
    while (std::chrono::steady_clock::now() < end && responses() < count) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 20) > 0) {
        const ssize_t n = ::read(fd_, buffer, sizeof buffer);
        if (n <= 0) break;
        received.append(buffer, size_t(n));
      }
    }
    return responses() >= count;
  }
  int responses() const {
    int n = 0;
    for (size_t at = 0; (at = received.find("HTTP/1.1 ", at)) != std::string::npos; at += 9) {
      const size_t head_end = received.find("\r\n\r\n", at);
      if (head_end == std::string::npos) break;
      const size_t cl = received.find("Content-Length: ", at);
      const size_t length = cl != std::string::npos && cl < head_end ? std::stoul(received.substr(cl + 16)) : 0;
      if (received.size() < head_end + 4 + length) break;
      ++n;
    }
    return n;
  }
  std::string status() const { return received.substr(0, received.find("\r\n")); }
  std::string received;

 private:
  int fd_;
  bool connected_ = false;
};

}  // namespace jaguar::test
