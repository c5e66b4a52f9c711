#include "host/http.hpp"

#include <boost/asio/executor_work_guard.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/ssl.hpp>
#include <boost/asio/thread_pool.hpp>
#include <boost/asio/write.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/ssl.hpp>

#include <algorithm>
#include <array>
#include <atomic>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <stdexcept>
#include <thread>

namespace jaguar::http {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace bhttp = boost::beast::http;
using tcp = asio::ip::tcp;
namespace ssl = asio::ssl;

namespace {

// ASCII case-insensitive equality (header names, tokens).
bool sameName(std::string_view a, std::string_view b) {
  if (a.size() != b.size()) return false;
  for (size_t i = 0; i < a.size(); ++i) {
    const char x = a[i] >= 'A' && a[i] <= 'Z' ? char(a[i] + 32) : a[i];
    const char y = b[i] >= 'A' && b[i] <= 'Z' ? char(b[i] + 32) : b[i];
    if (x != y) return false;
  }
  return true;
}
std::string_view view(boost::beast::string_view v) { return {v.data(), v.size()}; }

int hexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// The client closed or reset the connection (or the server did, stopping): nothing to answer.
bool goneAway(const beast::error_code& ec) {
  return ec == bhttp::error::end_of_stream || ec == asio::error::eof || ec == asio::error::connection_reset ||
         ec == asio::error::operation_aborted;
}

// An error answered before any handler, with the connection closed after it.
Parsed refusal(int status, std::string kind, std::string message) {
  Parsed p;
  p.status = status;
  p.kind = std::move(kind);
  p.message = std::move(message);
  return p;
}

Parsed refusalFor(const beast::error_code& ec, const Limits& limits) {
  if (ec == bhttp::error::header_limit)
    return refusal(431, "headers_too_large",
                   "the request's headers are over " + std::to_string(limits.max_header_bytes) + " bytes");
  if (ec == bhttp::error::body_limit)
    return refusal(413, "body_too_large",
                   "the request body is over the limit of " + std::to_string(limits.max_body_bytes) + " bytes");
  if (ec == bhttp::error::bad_content_length)
    return refusal(400, "bad_content_length", "a malformed, repeated or conflicting Content-Length");
  if (ec == bhttp::error::bad_transfer_encoding)
    return refusal(400, "bad_transfer_encoding", "a repeated Transfer-Encoding, or one beside Content-Length");
  return refusal(400, "bad_request", "a malformed HTTP request (" + ec.message() + ")");
}

using Parser = bhttp::request_parser<bhttp::string_body>;

void configure(Parser& p, const Limits& limits) {
  p.header_limit(limits.max_header_bytes);
  p.body_limit(limits.max_body_bytes);
  p.eager(true);
}

// The checks a complete head gets before its body is read: what Beast accepts but a server
// behind a proxy must not (request smuggling), and what this one does not serve.
Parsed checkHead(const Parser& p, const Limits& limits) {
  const auto& h = p.get();
  int fields = 0, lengths = 0, encodings = 0;
  for (const auto& f : h) {
    ++fields;
    if (f.name() == bhttp::field::content_length) ++lengths;
    if (f.name() == bhttp::field::transfer_encoding) ++encodings;
  }
  if (fields > limits.max_headers)
    return refusal(431, "too_many_headers",
                   std::to_string(fields) + " header fields; at most " + std::to_string(limits.max_headers));
  if (lengths > 1) return refusal(400, "bad_content_length", "more than one Content-Length header");
  if (encodings > 0 && !p.chunked())
    return refusal(501, "unsupported_transfer_encoding", "Transfer-Encoding other than chunked is not supported");
  if (const auto ce = h.find(bhttp::field::content_encoding);
      ce != h.end() && !sameName(view(ce->value()), "identity"))
    return refusal(415, "unsupported_content_encoding",
                   "compressed bodies (Content-Encoding) are not accepted: send the image as it is");
  if (const auto length = p.content_length(); length && *length > limits.max_body_bytes)
    return refusal(413, "body_too_large",
                   "a body of " + std::to_string(*length) + " bytes; the limit is " +
                       std::to_string(limits.max_body_bytes));
  return {};
}

Request toRequest(Parser& p) {
  auto& m = p.get();
  Request r;
  r.method = std::string(m.method_string());
  r.target = std::string(m.target());
  const size_t q = r.target.find('?');
  r.path = decodeUrl(std::string_view(r.target).substr(0, q), false);
  if (q != std::string::npos) r.params = parseQuery(std::string_view(r.target).substr(q + 1));
  for (const auto& f : m) r.headers.emplace_back(std::string(f.name_string()), std::string(f.value()));
  r.body = std::move(m.body());
  r.received = std::chrono::steady_clock::now();
  return r;
}

// What a client that sent something unreadable learns of its request (for the log and the
// metrics): the head as far as it was parsed.
Request partialRequest(const Parser& p) {
  Request r;
  if (p.is_header_done()) {
    r.method = std::string(p.get().method_string());
    r.target = std::string(p.get().target());
    r.path = decodeUrl(std::string_view(r.target).substr(0, r.target.find('?')), false);
  }
  r.received = std::chrono::steady_clock::now();
  return r;
}

}  // namespace

std::string errorJson(const std::string& kind, const std::string& message) {
  // A path or a name from the request that is not UTF-8 is replaced (U+FFFD), not thrown.
  return nlohmann::json{{"error", {{"kind", kind}, {"message", message}}}}.dump(
      -1, ' ', false, nlohmann::json::error_handler_t::replace);
}

void Limits::check() const {
  if (max_body_bytes < 1024) throw std::invalid_argument("max_body_bytes must be at least 1024");
  if (max_header_bytes < 1024) throw std::invalid_argument("max_header_bytes must be at least 1024");
  if (max_headers < 8) throw std::invalid_argument("max_headers must be at least 8");
  if (header_timeout_s < 1 || body_timeout_s < 1 || idle_timeout_s < 1 || write_timeout_s < 1)
    throw std::invalid_argument("timeouts must be at least 1 s");
  if (max_connections < 1) throw std::invalid_argument("max_connections must be at least 1");
  if (max_requests_per_connection < 1) throw std::invalid_argument("max_requests_per_connection must be >= 1");
}

std::string Request::header(std::string_view name) const {
  for (const auto& [k, v] : headers)
    if (sameName(k, name)) return v;
  return {};
}

bool Request::hasParam(std::string_view name) const {
  return std::any_of(params.begin(), params.end(), [&](const auto& p) { return p.first == name; });
}

std::string Request::param(std::string_view name) const {
  for (const auto& [k, v] : params)
    if (k == name) return v;
  return {};
}

void Response::setHeader(std::string name, std::string value) {
  for (auto& [k, v] : headers)
    if (sameName(k, name)) {
      v = std::move(value);
      return;
    }
  headers.emplace_back(std::move(name), std::move(value));
}

std::string Response::header(std::string_view name) const {
  for (const auto& [k, v] : headers)
    if (sameName(k, name)) return v;
  return {};
}

std::string decodeUrl(std::string_view s, bool plus_is_space) {
  std::string out;
  out.reserve(s.size());
  for (size_t i = 0; i < s.size(); ++i) {
    if (s[i] == '%' && i + 2 < s.size()) {
      const int hi = hexValue(s[i + 1]), lo = hexValue(s[i + 2]);
      if (hi >= 0 && lo >= 0) {
        out.push_back(char(hi * 16 + lo));
        i += 2;
        continue;
      }
    }
    out.push_back(plus_is_space && s[i] == '+' ? ' ' : s[i]);
  }
  return out;
}

std::string encodeUrlPath(std::string_view s) {
  static constexpr char kHex[] = "0123456789ABCDEF";
  std::string out;
  out.reserve(s.size());
  for (const char ch : s) {
    const auto c = uint8_t(ch);
    if ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' || c == '.' ||
        c == '_' || c == '~' || c == '/') {
      out.push_back(ch);
    } else {
      out.push_back('%');
      out.push_back(kHex[c >> 4]);
      out.push_back(kHex[c & 15]);
    }
  }
  return out;
}

std::vector<std::pair<std::string, std::string>> parseQuery(std::string_view query) {
  std::vector<std::pair<std::string, std::string>> out;
  while (!query.empty()) {
    const size_t amp = query.find('&');
    const std::string_view pair = query.substr(0, amp);
    if (!pair.empty()) {
      const size_t eq = pair.find('=');
      out.emplace_back(decodeUrl(pair.substr(0, eq), true),
                       eq == std::string_view::npos ? std::string() : decodeUrl(pair.substr(eq + 1), true));
    }
    if (amp == std::string_view::npos) break;
    query.remove_prefix(amp + 1);
  }
  return out;
}

namespace {

// A parameter of a header value (`boundary`, `name`, `filename`): token or quoted string.
std::optional<std::string> headerParam(std::string_view value, std::string_view key) {
  size_t i = 0;
  while ((i = value.find(';', i)) != std::string_view::npos) {
    ++i;
    while (i < value.size() && (value[i] == ' ' || value[i] == '\t')) ++i;
    if (value.size() - i <= key.size() || !sameName(value.substr(i, key.size()), key) ||
        value[i + key.size()] != '=')
      continue;
    i += key.size() + 1;
    std::string out;
    if (i < value.size() && value[i] == '"') {
      for (++i; i < value.size() && value[i] != '"'; ++i) {
        if (value[i] == '\\' && i + 1 < value.size()) ++i;
        out.push_back(value[i]);
      }
      if (i >= value.size()) return std::nullopt;  // unterminated
    } else {
      while (i < value.size() && value[i] != ';' && value[i] != ' ' && value[i] != '\t') out.push_back(value[i++]);
    }
    return out;
  }
  return std::nullopt;
}

}  // namespace

bool isMultipartForm(std::string_view content_type) {
  std::string_view type = content_type.substr(0, content_type.find(';'));
  while (!type.empty() && (type.back() == ' ' || type.back() == '\t')) type.remove_suffix(1);
  return sameName(type, "multipart/form-data");
}

std::optional<std::vector<FormPart>> parseMultipart(std::string_view content_type, std::string_view body) {
  if (!isMultipartForm(content_type)) return std::nullopt;
  const std::optional<std::string> boundary = headerParam(content_type, "boundary");
  if (!boundary || boundary->empty() || boundary->size() > 200) return std::nullopt;
  const std::string delimiter = "--" + *boundary;
  // The body: preamble, then delimiter CRLF part (CRLF delimiter CRLF part)* CRLF delimiter "--".
  size_t at = body.find(delimiter);
  if (at == std::string_view::npos) return std::nullopt;
  std::vector<FormPart> parts;
  const std::string next = "\r\n" + delimiter;
  at += delimiter.size();
  while (true) {
    if (body.substr(at, 2) == "--") return parts;  // the closing delimiter
    if (body.substr(at, 2) != "\r\n") return std::nullopt;
    at += 2;
    const size_t head_end = body.find("\r\n\r\n", at);
    const size_t end = body.find(next, at);
    if (head_end == std::string_view::npos || end == std::string_view::npos || head_end > end) return std::nullopt;
    FormPart part;
    bool named = false;
    std::string_view headers = body.substr(at, head_end - at);
    while (!headers.empty()) {
      const size_t eol = headers.find("\r\n");
      const std::string_view line = headers.substr(0, eol);
      const size_t colon = line.find(':');
      if (colon != std::string_view::npos) {
        const std::string_view key = line.substr(0, colon);
        std::string_view value = line.substr(colon + 1);
        while (!value.empty() && (value.front() == ' ' || value.front() == '\t')) value.remove_prefix(1);
        if (sameName(key, "Content-Disposition")) {
          if (!sameName(value.substr(0, value.find(';')), "form-data")) return std::nullopt;
          if (auto name = headerParam(value, "name")) part.name = *name, named = true;
          if (auto file = headerParam(value, "filename")) part.filename = *file;
        } else if (sameName(key, "Content-Type")) {
          part.content_type = std::string(value);
        }
      }
      if (eol == std::string_view::npos) break;
      headers.remove_prefix(eol + 2);
    }
    if (!named) return std::nullopt;
    part.content = std::string(body.substr(head_end + 4, end - head_end - 4));
    parts.push_back(std::move(part));
    at = end + next.size();
    if (parts.size() > 64) return std::nullopt;  // no form of this server has that many fields
  }
}

void Router::add(std::string method, std::string path, Handler handler) {
  routes_.push_back({std::move(method), std::move(path), false, std::move(handler)});
}

void Router::addPrefix(std::string method, std::string prefix, Handler handler) {
  routes_.push_back({std::move(method), std::move(prefix), true, std::move(handler)});
}

void Router::dispatch(Request& request, Response& response) const {
  std::string allowed;
  const auto matches = [&](const Route& r) {
    if (!r.prefix) return request.path == r.path;
    return request.path.size() > r.path.size() && request.path.compare(0, r.path.size(), r.path) == 0;
  };
  for (const Route& r : routes_) {
    if (!matches(r)) continue;
    if (r.method == request.method || (r.method == "GET" && request.method == "HEAD")) {
      request.path_rest = r.prefix ? request.path.substr(r.path.size()) : std::string();
      r.handler(request, response);
      if (request.method == "HEAD") response.body.clear();
      return;
    }
    if (allowed.find(r.method) == std::string::npos) allowed += (allowed.empty() ? "" : ", ") + r.method;
  }
  if (!allowed.empty()) {
    response.status = 405;
    response.setHeader("Allow", allowed);
    response.setHeader("X-Error-Kind", "method_not_allowed");
    response.body = errorJson("method_not_allowed", request.method + " " + "is not served here: use " + allowed);
    return;
  }
  response.status = 404;
  response.setHeader("X-Error-Kind", "not_found");
  response.body = errorJson("not_found", "no such path");
}

Parsed parseRequest(std::string_view bytes, const Limits& limits) {
  Parser p;
  configure(p, limits);
  beast::error_code ec;
  size_t used = 0;
  const auto feed = [&] {
    const size_t n = p.put(asio::buffer(bytes.data() + used, bytes.size() - used), ec);
    used += n;
    return n;
  };
  while (!p.is_header_done()) {
    const size_t n = feed();
    if (ec == bhttp::error::need_more || (n == 0 && !ec)) return {};
    if (ec) return refusalFor(ec, limits);
  }
  if (Parsed problem = checkHead(p, limits); problem.status) return problem;
  while (!p.is_done()) {
    const size_t n = feed();
    if (ec == bhttp::error::need_more || (n == 0 && !ec)) return {};
    if (ec) return refusalFor(ec, limits);
  }
  Parsed out;
  out.keep_alive = p.keep_alive();
  out.request = toRequest(p);
  out.consumed = used;
  return out;
}

// --- the transport -------------------------------------------------------------------------

struct Server::State : std::enable_shared_from_this<Server::State> {
  Limits limits;
  Handle handle;
  After after;
  asio::io_context io{1};
  // While handlers run on the workers, the I/O thread may have nothing to wait for: without
  // this, run() would return and their answers would never be written.
  asio::executor_work_guard<asio::io_context::executor_type> keep_running{io.get_executor()};
  tcp::acceptor acceptor{io};
  asio::thread_pool workers;
  std::thread io_thread;
  std::atomic<bool> running{false}, stopping{false};
  std::atomic<int> open{0};
  // Every answer's X-Request-Id, refusals' too: 1, 2, ... in the order requests are read.
  std::atomic<uint64_t> next_request{1};
  Response numbered() {
    Response r;
    r.setHeader("X-Request-Id", std::to_string(next_request++));
    return r;
  }
  // TLS (useTls): the certificate new connections get; replaced whole, so that a connection
  // keeps the one it started with.
  std::mutex tls_mutex;
  std::shared_ptr<ssl::context> tls;
  std::shared_ptr<ssl::context> tlsContext() {
    std::lock_guard lock(tls_mutex);
    return tls;
  }
  struct Session;
  std::set<std::shared_ptr<Session>> sessions;  // touched on the I/O thread only

  State(const Limits& l, size_t threads, Handle h, After a)
      : limits(l), handle(std::move(h)), after(std::move(a)), workers(std::max<size_t>(1, threads)) {}

  void accept();
};

struct Server::State::Session : std::enable_shared_from_this<Session> {
  std::shared_ptr<State> state;
  // Plain HTTP reads and writes `plain`; HTTPS reads and writes `secure`, whose lowest layer
  // holds the socket and the deadline. withStream() hands either to Beast's algorithms.
  std::optional<beast::tcp_stream> plain;
  std::shared_ptr<ssl::context> tls;  // outlives `secure`, which refers to it
  std::optional<beast::ssl_stream<beast::tcp_stream>> secure;
  beast::flat_buffer buffer;
  std::optional<Parser> parser;
  int served = 0;
  bool busy = false;  // a handler has its request
  bool closing = false;
  bool waiting = false;  // for a request's head

  // Waiting for a request of which nothing has arrived: closed at once on stop().
  bool idle() const { return waiting && !busy && buffer.size() == 0 && !(parser && parser->got_some()); }

  Session(std::shared_ptr<State> s, tcp::socket socket, std::shared_ptr<ssl::context> context)
      : state(std::move(s)), tls(std::move(context)) {
    if (tls)
      secure.emplace(std::move(socket), *tls);
    else
      plain.emplace(std::move(socket));
  }

  beast::tcp_stream& lowest() { return secure ? beast::get_lowest_layer(*secure) : *plain; }
  template <class F>
  void withStream(F&& f) {
    if (secure)
      f(*secure);
    else
      f(*plain);
  }

  std::string remote() {
    beast::error_code ec;
    const tcp::endpoint e = lowest().socket().remote_endpoint(ec);
    return ec ? std::string() : e.address().to_string();
  }

  void close() {
    if (closing) return;
    closing = true;
    beast::error_code ignored;
    lowest().socket().shutdown(tcp::socket::shutdown_both, ignored);
    lowest().close();
    state->open--;
    state->sessions.erase(shared_from_this());
  }

  // HTTPS: the TLS handshake first, within the headers' deadline. A client that fails it (plain
  // HTTP to this port, an unknown certificate authority) gets nothing HTTP can say.
  void start() {
    if (!secure) return readHead();
    waiting = true;
    lowest().expires_after(std::chrono::seconds(state->limits.header_timeout_s));
    secure->async_handshake(ssl::stream_base::server, [self = shared_from_this()](beast::error_code ec) {
      self->waiting = false;
      if (self->closing) return;
      if (ec) return self->close();
      self->readHead();
    });
  }

  void readHead() {
    if (state->stopping) return close();
    parser.emplace();
    configure(*parser, state->limits);
    waiting = true;
    lowest().expires_after(
        std::chrono::seconds(served == 0 ? state->limits.header_timeout_s : state->limits.idle_timeout_s));
    withStream([&](auto& stream) {
      bhttp::async_read_header(
          stream, buffer, *parser,
          [self = shared_from_this()](beast::error_code ec, size_t) { self->onHead(ec); });
    });
  }

  void onHead(beast::error_code ec) {
    waiting = false;
    if (closing) return;
    if (ec) {
      // A client that went away, or sent nothing before the deadline: nothing to answer.
      if (goneAway(ec) || (ec == beast::error::timeout && buffer.size() == 0 && !parser->got_some()))
        return close();
      if (ec == beast::error::timeout) return timedOut("headers");
      return refuse(refusalFor(ec, state->limits));
    }
    if (Parsed problem = checkHead(*parser, state->limits); problem.status) return refuse(std::move(problem));
    const auto expect = parser->get().find(bhttp::field::expect);
    if (expect != parser->get().end() && sameName(view(expect->value()), "100-continue") && !parser->is_done()) {
      static const std::string go_on = "HTTP/1.1 100 Continue\r\n\r\n";
      lowest().expires_after(std::chrono::seconds(state->limits.write_timeout_s));
      withStream([&](auto& stream) {
        asio::async_write(stream, asio::buffer(go_on),
                          [self = shared_from_this()](beast::error_code e, size_t) {
                            if (e) return self->close();
                            self->readBody();
                          });
      });
      return;
    }
    readBody();
  }

  void readBody() {
    if (parser->is_done()) return dispatch();
    lowest().expires_after(std::chrono::seconds(state->limits.body_timeout_s));
    withStream([&](auto& stream) {
      bhttp::async_read(stream, buffer, *parser, [self = shared_from_this()](beast::error_code ec, size_t) {
        if (self->closing) return;
        if (ec == beast::error::timeout) return self->timedOut("body");
        if (goneAway(ec)) return self->close();
        if (ec) return self->refuse(refusalFor(ec, self->state->limits));
        self->dispatch();
      });
    });
  }

  void dispatch() {
    lowest().expires_never();  // the handler's time is the handler's (queue and work deadlines)
    busy = true;
    const bool keep_alive = parser->keep_alive();
    auto request = std::make_shared<Request>(toRequest(*parser));
    request->remote = remote();
    asio::post(state->workers, [self = shared_from_this(), request, keep_alive] {
      auto response = std::make_shared<Response>(self->state->numbered());
      const std::string id = response->header("X-Request-Id");
      try {
        self->state->handle(*request, *response);
      } catch (...) {  // the handler answers its own errors; this is the last resort
        *response = Response();
        response->setHeader("X-Request-Id", id);
        response->status = 500;
        response->setHeader("X-Error-Kind", "internal");
        response->body = errorJson("internal", "the server failed on this request; its log says why");
      }
      if (self->state->after) {
        try {
          self->state->after(*request, *response);
        } catch (...) {  // the log and the metrics do not decide the answer
        }
      }
      asio::post(self->lowest().get_executor(), [self, response, keep_alive] {
        self->busy = false;
        self->write(*response, keep_alive);
      });
    });
  }

  // A request refused before any handler, to the log and the metrics (`after`), with what was
  // read of it.
  void reportRefusal(const Response& r) {
    if (!state->after) return;
    try {
      Request partial = partialRequest(*parser);
      partial.remote = remote();
      state->after(partial, r);
    } catch (...) {  // the log and the metrics do not decide the answer
    }
  }

  // The deadline closed the socket (Beast's tcp_stream does): no answer can go out, but the
  // log and the metrics learn of a 408.
  void timedOut(const char* part) {
    Response r = state->numbered();
    r.status = 408;
    r.setHeader("X-Error-Kind", "request_timeout");
    r.body = std::string("the request's ") + part + " did not arrive in time";
    reportRefusal(r);
    close();
  }

  void refuse(Parsed problem) {
    Response r = state->numbered();
    r.status = problem.status;
    r.setHeader("X-Error-Kind", problem.kind);
    r.body = errorJson(problem.kind, problem.message);
    reportRefusal(r);
    linger_after_write = true;
    write(r, false);
  }

  // After a refusal the client may still be sending (a body over the limit): closing with its
  // bytes unread would reset the connection before it reads the answer. So the sending side
  // closes, and what arrives is read and dropped for a moment, a bounded amount.
  void linger() {
    beast::error_code ignored;
    lowest().socket().shutdown(tcp::socket::shutdown_send, ignored);
    lowest().expires_after(std::chrono::seconds(2));
    drain();
  }
  void drain() {
    auto scratch = std::make_shared<std::array<char, 16384>>();
    // Beneath TLS too: the bytes are dropped unread, so there is nothing to decrypt.
    lowest().async_read_some(asio::buffer(*scratch),
                             [self = shared_from_this(), scratch](beast::error_code ec, size_t n) {
                               self->drained += n;
                               if (ec || self->drained > (4u << 20)) return self->close();
                               self->drain();
                             });
  }
  bool linger_after_write = false;
  size_t drained = 0;

  void write(const Response& r, bool keep_alive) {
    if (closing) return;
    ++served;
    keep_alive = keep_alive && !state->stopping && served < state->limits.max_requests_per_connection;
    auto out = std::make_shared<bhttp::response<bhttp::string_body>>();
    out->version(11);
    out->result(unsigned(r.status));
    for (const auto& [k, v] : r.headers) out->insert(k, v);
    if (!r.body.empty()) out->set(bhttp::field::content_type, r.content_type);
    out->body() = r.body;
    out->keep_alive(keep_alive);
    out->prepare_payload();
    lowest().expires_after(std::chrono::seconds(state->limits.write_timeout_s));
    withStream([&](auto& stream) {
      bhttp::async_write(stream, *out,
                         [self = shared_from_this(), out, keep_alive](beast::error_code ec, size_t) {
                           if (!ec && self->linger_after_write) return self->linger();
                           if (ec || !keep_alive) return self->close();
                           self->readHead();
                         });
    });
  }
};

void Server::State::accept() {
  acceptor.async_accept([self = shared_from_this()](beast::error_code ec, tcp::socket s) {
    if (ec) {
      if (!self->stopping && self->acceptor.is_open()) self->accept();
      return;
    }
    s.set_option(tcp::no_delay(true), ec);  // headers and body leave at once
    if (self->open.load() >= self->limits.max_connections) {
      // Full: a short answer and close, without a session.
      static const std::string full = [] {
        const std::string body = errorJson("too_many_connections", "every connection slot is taken; retry shortly");
        return "HTTP/1.1 503 Service Unavailable\r\nContent-Type: application/json\r\nRetry-After: 1\r\n"
               "X-Error-Kind: too_many_connections\r\nConnection: close\r\nContent-Length: " +
               std::to_string(body.size()) + "\r\n\r\n" + body;
      }();
      auto socket = std::make_shared<tcp::socket>(std::move(s));
      asio::async_write(*socket, asio::buffer(full), [socket](beast::error_code, size_t) {
        beast::error_code ignored;
        socket->shutdown(tcp::socket::shutdown_both, ignored);
        socket->close(ignored);
      });
    } else {
      self->open++;
      auto session = std::make_shared<Session>(self, std::move(s), self->tlsContext());
      self->sessions.insert(session);
      session->start();
    }
    if (!self->stopping) self->accept();
  });
}

Server::Server(const Limits& limits, size_t worker_threads, Handle handle, After after)
    : state_(std::make_shared<State>(limits, worker_threads, std::move(handle), std::move(after))) {
  limits.check();
}

Server::~Server() { stop(std::chrono::milliseconds(0)); }

void Server::useTls(const std::string& cert_file, const std::string& key_file) {
  auto context = std::make_shared<ssl::context>(ssl::context::tls_server);
  // TLS 1.2 and 1.3 only: what phones and browsers speak; the older versions are broken.
  context->set_options(ssl::context::default_workarounds | ssl::context::no_sslv2 | ssl::context::no_sslv3 |
                       ssl::context::no_tlsv1 | ssl::context::no_tlsv1_1 | ssl::context::single_dh_use);
  const auto load = [](const std::string& what, const std::string& file, const auto& use) {
    try {
      use();
    } catch (const boost::system::system_error& e) {
      throw std::runtime_error("cannot use " + file + " as the TLS " + what + " (" + e.code().message() +
                               ")");
    }
  };
  load("certificate (a PEM chain: the server's certificate first)", cert_file,
       [&] { context->use_certificate_chain_file(cert_file); });
  load("private key (PEM, unencrypted)", key_file,
       [&] { context->use_private_key_file(key_file, ssl::context::pem); });
  if (SSL_CTX_check_private_key(context->native_handle()) != 1)
    throw std::runtime_error("the TLS private key " + key_file + " is not the key of the certificate " +
                             cert_file);
  std::lock_guard lock(state_->tls_mutex);
  state_->tls = std::move(context);
}

bool Server::tls() const { return state_->tlsContext() != nullptr; }

int Server::listen(const std::string& host, int port, int backlog) {
  beast::error_code ec;
  const asio::ip::address address = asio::ip::make_address(host, ec);
  if (ec) throw std::runtime_error("cannot listen on " + host + ": not an IP address");
  const tcp::endpoint at(address, uint16_t(port));
  tcp::acceptor& a = state_->acceptor;
  a.open(at.protocol(), ec);
  if (!ec) a.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) a.bind(at, ec);
  if (!ec) a.listen(backlog, ec);
  if (ec) {
    beast::error_code ignored;
    a.close(ignored);
    throw std::runtime_error("cannot listen on " + host + ":" + std::to_string(port) + " (" + ec.message() + ")");
  }
  return a.local_endpoint().port();
}

void Server::start() {
  if (state_->running) return;
  state_->running = true;
  state_->accept();
  state_->io_thread = std::thread([s = state_] { s->io.run(); });
}

void Server::stop(std::chrono::milliseconds grace) {
  State& s = *state_;
  if (!s.running.exchange(false)) return;
  s.stopping = true;
  // Stop accepting; idle connections close now, busy ones after their response.
  asio::post(s.io, [st = state_] {
    beast::error_code ignored;
    st->acceptor.close(ignored);
    for (const auto& session : std::vector(st->sessions.begin(), st->sessions.end()))
      if (session->idle()) session->close();
  });
  const auto end = std::chrono::steady_clock::now() + grace;
  while (s.open.load() > 0 && std::chrono::steady_clock::now() < end)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  asio::post(s.io, [st = state_] {
    for (const auto& session : std::vector(st->sessions.begin(), st->sessions.end())) session->close();
  });
  s.workers.join();  // handlers in flight end (their answers go nowhere)
  s.keep_running.reset();
  s.io.stop();
  if (s.io_thread.joinable()) s.io_thread.join();
}

int Server::connections() const { return state_->open.load(); }

}  // namespace jaguar::http
