// The server's HTTP/1.1 transport: Boost.Beast's parser on Boost.Asio, event-driven, with
// every limit a public server needs (README: why Beast). One I/O thread reads and writes every
// connection; handlers run on a pool of worker threads, so a slow or idle connection holds a
// few kilobytes and a timer, never a thread that recognition needs.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace jaguar::http {

/// A request as a handler sees it: whole (headers and body read and checked).
struct Request {
  std::string method;  ///< "GET", "POST", ...
  std::string target;  ///< as sent: path and query, percent-encoded
  std::string path;    ///< the target's path, percent-decoded (bytes: may not be UTF-8)
  std::vector<std::pair<std::string, std::string>> params;   ///< the query, decoded, in order
  std::vector<std::pair<std::string, std::string>> headers;  ///< as sent, in order
  std::string body;
  /// The tail of `path` after a route's prefix (Router::prefix), decoded.
  std::string path_rest;
  /// The client's address, and when the request was read whole (or refused).
  std::string remote;
  std::chrono::steady_clock::time_point received;

  /// The first header of that name (case-insensitive), or "".
  std::string header(std::string_view name) const;
  bool hasParam(std::string_view name) const;
  std::string param(std::string_view name) const;  ///< the first, or ""
};

struct Response {
  int status = 200;
  std::vector<std::pair<std::string, std::string>> headers;
  std::string body;
  std::string content_type = "application/json";
  void setHeader(std::string name, std::string value);
  std::string header(std::string_view name) const;
};

/// Limits on what a client can make the server hold or wait for.
struct Limits {
  /// Largest body (bytes), counted as it arrives, chunked or not: more is 413.
  uint64_t max_body_bytes = 8u << 20;
  /// Largest request head (request line and headers, bytes): more is 431.
  uint32_t max_header_bytes = 16 * 1024;
  /// Most header fields: more is 431.
  int max_headers = 100;
  /// Seconds from a request's first byte (or the connection's opening) to its last header.
  int header_timeout_s = 10;
  /// Seconds for the whole body once the headers are in.
  int body_timeout_s = 30;
  /// Seconds a connection may wait for its first request or between keep-alive requests.
  int idle_timeout_s = 5;
  /// Seconds to write a response.
  int write_timeout_s = 10;
  /// Open connections at most; another is answered 503 and closed.
  int max_connections = 512;
  /// Requests answered on one connection before it is closed.
  int max_requests_per_connection = 1000;
  void check() const;  ///< throws std::invalid_argument naming the bad field
};

/// Path routing: exact paths, and prefixes whose tail becomes Request::path_rest.
class Router {
 public:
  using Handler = std::function<void(const Request&, Response&)>;
  void add(std::string method, std::string path, Handler handler);
  void addPrefix(std::string method, std::string prefix, Handler handler);
  /// Answers 404 for unknown paths and 405 (with Allow) for a known path's other methods.
  void dispatch(Request& request, Response& response) const;

 private:
  struct Route {
    std::string method, path;
    bool prefix = false;
    Handler handler;
  };
  std::vector<Route> routes_;
};

/// The body of every JSON error answer, the transport's and the handlers':
/// {"error": {"kind", "message"}}.
std::string errorJson(const std::string& kind, const std::string& message);

/// Whether a Content-Type header says multipart/form-data (whatever its parameters).
bool isMultipartForm(std::string_view content_type);

/// Percent-decoding of a URL component (`plus_is_space`: in a query, '+' is a space); invalid
/// escapes stay as they are.
std::string decodeUrl(std::string_view s, bool plus_is_space);
/// Percent-encoding of a URL path: every byte but the unreserved ones (RFC 3986: letters,
/// digits, "-._~") and '/' as %XX; decodeUrl's inverse.
std::string encodeUrlPath(std::string_view s);
/// The query's key=value pairs, decoded.
std::vector<std::pair<std::string, std::string>> parseQuery(std::string_view query);

/// One part of a multipart/form-data body.
struct FormPart {
  std::string name, filename, content_type, content;
};
/// The parts of a multipart/form-data body (RFC 7578) whose Content-Type header is
/// `content_type`; nullopt when it is not multipart/form-data or the body is malformed.
std::optional<std::vector<FormPart>> parseMultipart(std::string_view content_type, std::string_view body);

/// What became of a request head and body, before any handler: for the transport and its
/// fuzz target alike.
struct Parsed {
  int status = 0;  ///< 0: a whole request in `request`; else the error to answer (and close)
  std::string kind, message;
  Request request;
  bool keep_alive = false;
  size_t consumed = 0;  ///< bytes of the input the request took
};
/// Parses one request from `bytes` with `limits` (no deadlines: those are the transport's).
/// status 0 with consumed 0: the bytes end before the request does.
Parsed parseRequest(std::string_view bytes, const Limits& limits);

/// The transport. Calls `handle` on a worker thread for each whole request (its own, which the
/// handler may change: Router::dispatch sets path_rest), and `after` (the log, the metrics)
/// once its response is known, also for requests refused before any handler (413, 431, ...),
/// with a Request holding what was read of it. Every response, refusals' too, carries
/// X-Request-Id: the request's number, 1, 2, ... as requests are read (the handler sees it set).
class Server {
 public:
  using Handle = std::function<void(Request&, Response&)>;
  using After = std::function<void(const Request&, const Response&)>;
  Server(const Limits& limits, size_t worker_threads, Handle handle, After after = {});
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  /// Serves HTTPS (TLS 1.2 or 1.3) instead of HTTP, with this PEM certificate chain and its
  /// private key, loaded now: throws std::runtime_error naming the file and OpenSSL's reason.
  /// Call it again to replace them (a renewed certificate): connections opened after use the
  /// new pair, open ones keep theirs.
  void useTls(const std::string& cert_file, const std::string& key_file);
  bool tls() const;
  /// Listens (SO_REUSEADDR, not SO_REUSEPORT: a second server on the port is refused);
  /// port 0 picks a free one. Returns the port; throws std::runtime_error when it cannot.
  int listen(const std::string& host, int port, int backlog = 1024);
  /// Serves on a thread of its own until stop().
  void start();
  /// Stops accepting and closes idle connections at once; requests in flight get `grace` to
  /// finish, then every connection is closed.
  void stop(std::chrono::milliseconds grace = std::chrono::seconds(10));
  /// Connections open now (for tests and the metrics).
  int connections() const;

 private:
  struct State;
  std::shared_ptr<State> state_;
};

}  // namespace jaguar::http
