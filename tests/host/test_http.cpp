// The transport (host/http.hpp) on loopback with a trivial handler: framing refusals, limits
// counted as bytes arrive, deadlines, the connection cap, pipelining and the shutdown grace.
#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "host/http.hpp"
#include "tests/support/raw_connection.hpp"

namespace jaguar::http {
namespace {

using Clock = std::chrono::steady_clock;
using test::Raw;

double secondsSince(Clock::time_point t) { return std::chrono::duration<double>(Clock::now() - t).count(); }

// A server whose handler echoes the method, path, a parameter and the body's size; /slow
// sleeps first.
struct EchoServer {
  explicit EchoServer(Limits limits = {}, size_t workers = 4) {
    server = std::make_unique<Server>(limits, workers, [this](Request& req, Response& res) {
      if (req.path == "/slow") std::this_thread::sleep_for(std::chrono::milliseconds(400));
      ++handled;
      res.body = req.method + " " + req.path + " q=" + req.param("q") + " body=" + std::to_string(req.body.size());
      res.content_type = "text/plain";
    });
    port = server->listen("127.0.0.1", 0);
    server->start();
  }
  std::unique_ptr<Server> server;
  int port = 0;
  std::atomic<int> handled{0};
};

const std::string kGet = "GET /x?q=1 HTTP/1.1\r\nHost: t\r\n\r\n";

TEST(HttpTest, FramingThatProxiesDisagreeOnIsRefused) {
  EchoServer s;
  const struct {
    const char* what;
    std::string request;
    const char* status;
  } cases[] = {
      {"two equal Content-Length", "POST /x HTTP/1.1\r\nHost: t\r\nContent-Length: 3\r\nContent-Length: 3\r\n\r\nabc",
       "HTTP/1.1 400"},
      {"two different Content-Length",
       "POST /x HTTP/1.1\r\nHost: t\r\nContent-Length: 3\r\nContent-Length: 4\r\n\r\nabcd", "HTTP/1.1 400"},
      {"Content-Length and chunked",
       "POST /x HTTP/1.1\r\nHost: t\r\nContent-Length: 3\r\nTransfer-Encoding: chunked\r\n\r\n3\r\nabc\r\n0\r\n\r\n",
       "HTTP/1.1 400"},
      {"chunked and Content-Length",
       "POST /x HTTP/1.1\r\nHost: t\r\nTransfer-Encoding: chunked\r\nContent-Length: 3\r\n\r\n3\r\nabc\r\n0\r\n\r\n",
       "HTTP/1.1 400"},
      {"a transfer coding other than chunked", "POST /x HTTP/1.1\r\nHost: t\r\nTransfer-Encoding: gzip\r\n\r\nabc",
       "HTTP/1.1 501"},
      {"a compressed body", "POST /x HTTP/1.1\r\nHost: t\r\nContent-Encoding: gzip\r\nContent-Length: 3\r\n\r\nabc",
       "HTTP/1.1 415"},
      {"a malformed request line", "GET /x HTTP/9\r\n\r\n", "HTTP/1.1 400"},
  };
  for (const auto& k : cases) {
    Raw c(s.port);
    ASSERT_TRUE(c.connected());
    c.send(k.request);
    EXPECT_TRUE(c.readUntilClosed(5)) << k.what;  // refused requests close the connection
    EXPECT_EQ(c.status().substr(0, 12), k.status) << k.what << ": " << c.received;
    EXPECT_NE(c.received.find("\"error\":{\"kind\":"), std::string::npos) << k.what << ": " << c.received;
  }
  EXPECT_EQ(s.handled.load(), 0);
  Raw ok(s.port);  // and plain requests are served
  ok.send(kGet);
  ASSERT_TRUE(ok.readResponses(1, 5));
  EXPECT_NE(ok.received.find("GET /x q=1 body=0"), std::string::npos) << ok.received;
}

TEST(HttpTest, BodiesAreCountedAsTheyArriveChunkedOrNot) {
  Limits limits;
  limits.max_body_bytes = 64 * 1024;
  EchoServer s(limits);
  {  // A Content-Length over the limit: refused before the body is read.
    Raw c(s.port);
    c.send("POST /x HTTP/1.1\r\nHost: t\r\nContent-Length: 300000000\r\n\r\n");
    EXPECT_TRUE(c.readUntilClosed(5));
    EXPECT_EQ(c.status(), "HTTP/1.1 413 Payload Too Large") << c.received;
  }
  {  // Chunks without end: refused once past the limit, long before 300 MB.
    Raw c(s.port);
    c.send("POST /x HTTP/1.1\r\nHost: t\r\nTransfer-Encoding: chunked\r\n\r\n");
    const std::string chunk = "1000\r\n" + std::string(4096, 'a') + "\r\n";
    size_t sent = 0;
    while (sent < (300u << 20) && c.send(chunk)) {
      sent += 4096;
      if (sent % (256 * 1024) == 0 && c.readResponses(1, 0.01)) break;
    }
    c.readUntilClosed(5);
    EXPECT_EQ(c.status(), "HTTP/1.1 413 Payload Too Large") << c.received.substr(0, 200);
    EXPECT_LT(sent, size_t(8u << 20)) << "the server read far past its limit";
  }
  {  // Within the limit, chunked: served.
    Raw c(s.port);
    c.send("POST /x HTTP/1.1\r\nHost: t\r\nTransfer-Encoding: chunked\r\n\r\n5\r\nhello\r\n0\r\n\r\n");
    ASSERT_TRUE(c.readResponses(1, 5));
    EXPECT_NE(c.received.find("POST /x q= body=5"), std::string::npos) << c.received;
  }
}

TEST(HttpTest, HeadersAreLimitedInCountAndSize) {
  EchoServer s;
  std::string many = "GET /x HTTP/1.1\r\nHost: t\r\n";
  for (int i = 0; i < 150; ++i) many += "X-" + std::to_string(i) + ": 1\r\n";
  Raw a(s.port);
  a.send(many + "\r\n");
  EXPECT_TRUE(a.readUntilClosed(5));
  EXPECT_EQ(a.status().substr(0, 12), "HTTP/1.1 431") << a.received;
  EXPECT_NE(a.received.find("too_many_headers"), std::string::npos) << a.received;
  Raw b(s.port);
  b.send("GET /x HTTP/1.1\r\nHost: t\r\nX-Big: " + std::string(40000, 'b') + "\r\n\r\n");
  EXPECT_TRUE(b.readUntilClosed(5));
  EXPECT_EQ(b.status().substr(0, 12), "HTTP/1.1 431") << b.received.substr(0, 200);
  EXPECT_EQ(s.handled.load(), 0);
}

// With a thread per connection (cpp-httplib before) the 22 drippers took every thread until
// their header deadline (5 s here); the bound below is far above a loaded machine's noise and
// far below that.
TEST(HttpTest, SlowAndIdleClientsDoNotDelayOthers) {
  Limits limits;
  limits.header_timeout_s = 5;
  EchoServer s(limits, 2);  // two workers only: a thread per connection would be starved
  std::vector<std::unique_ptr<Raw>> idle, slow;
  for (int i = 0; i < 200; ++i) idle.push_back(std::make_unique<Raw>(s.port));
  for (int i = 0; i < 22; ++i) {
    slow.push_back(std::make_unique<Raw>(s.port));
    slow.back()->send("POST /x HTTP/1.1\r\n");
  }
  std::atomic<bool> dripping{true};
  std::thread drip([&] {  // one header byte each every 100 ms
    while (dripping) {
      for (auto& c : slow) c->send("X");
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
  double worst = 0;
  for (int i = 0; i < 10; ++i) {
    const auto t = Clock::now();
    Raw c(s.port);
    c.send(kGet);
    ASSERT_TRUE(c.readResponses(1, 5)) << "request " << i;
    worst = std::max(worst, secondsSince(t));
  }
  EXPECT_LT(worst, 2.5);
  // The drippers never finish their headers: closed at the header deadline (5 s from their
  // opening), however often a byte arrives.
  EXPECT_TRUE(slow[0]->readUntilClosed(10));
  dripping = false;
  drip.join();
  // The idle ones, too, without a word (nothing was asked).
  EXPECT_TRUE(idle[0]->readUntilClosed(5));
  EXPECT_EQ(idle[0]->received, "");
}

TEST(HttpTest, ConnectionsPastTheCapAre503) {
  Limits limits;
  limits.max_connections = 4;
  EchoServer s(limits);
  std::vector<std::unique_ptr<Raw>> open;
  for (int i = 0; i < 4; ++i) open.push_back(std::make_unique<Raw>(s.port));
  for (int i = 0; i < 200 && s.server->connections() < 4; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  ASSERT_EQ(s.server->connections(), 4);
  Raw extra(s.port);
  extra.send(kGet);
  EXPECT_TRUE(extra.readUntilClosed(5));
  EXPECT_EQ(extra.status(), "HTTP/1.1 503 Service Unavailable") << extra.received;
  EXPECT_NE(extra.received.find("too_many_connections"), std::string::npos);
  open.clear();  // slots free again
  for (int i = 0; i < 200 && s.server->connections() > 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  Raw again(s.port);
  again.send(kGet);
  ASSERT_TRUE(again.readResponses(1, 5));
  EXPECT_EQ(again.status(), "HTTP/1.1 200 OK");
}

TEST(HttpTest, PipelinedRequestsAreAnsweredInOrder) {
  EchoServer s;
  Raw c(s.port);
  c.send("GET /slow?q=a HTTP/1.1\r\nHost: t\r\n\r\nPOST /b?q=b HTTP/1.1\r\nHost: t\r\nContent-Length: 2\r\n\r\nhi"
         "GET /c?q=c HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n");
  EXPECT_TRUE(c.readUntilClosed(5));
  const size_t a = c.received.find("GET /slow q=a"), b = c.received.find("POST /b q=b body=2"),
               last = c.received.find("GET /c q=c");
  ASSERT_NE(a, std::string::npos) << c.received;
  ASSERT_NE(b, std::string::npos) << c.received;
  ASSERT_NE(last, std::string::npos) << c.received;
  EXPECT_LT(a, b);
  EXPECT_LT(b, last);
}

TEST(HttpTest, EveryAnswerIsNumberedRefusalsToo) {
  EchoServer s;
  Raw ok(s.port);
  ok.send("GET /a HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n");
  EXPECT_TRUE(ok.readUntilClosed(5));
  EXPECT_NE(ok.received.find("X-Request-Id: 1\r\n"), std::string::npos) << ok.received;
  Raw garbage(s.port);  // not HTTP: refused before any handler, numbered all the same
  garbage.send("garbage\r\n\r\n");
  EXPECT_TRUE(garbage.readUntilClosed(5));
  EXPECT_EQ(garbage.received.rfind("HTTP/1.1 400", 0), 0u) << garbage.received;
  EXPECT_NE(garbage.received.find("X-Request-Id: 2\r\n"), std::string::npos) << garbage.received;
}

TEST(HttpTest, ExpectContinueGetsAGoAhead) {
  EchoServer s;
  Raw c(s.port);
  c.send("POST /x HTTP/1.1\r\nHost: t\r\nContent-Length: 4\r\nExpect: 100-continue\r\n\r\n");
  c.readResponses(0, 0.5);
  const auto end = Clock::now() + std::chrono::seconds(5);
  while (c.received.find("100 Continue") == std::string::npos && Clock::now() < end) c.readResponses(1, 0.05);
  EXPECT_EQ(c.received, "HTTP/1.1 100 Continue\r\n\r\n");
  c.send("data");
  ASSERT_TRUE(c.readResponses(2, 5));
  EXPECT_NE(c.received.find("POST /x q= body=4"), std::string::npos) << c.received;
}

TEST(HttpTest, StopLetsRequestsInFlightFinishWithinTheGrace) {
  auto s = std::make_unique<EchoServer>();
  Raw busy(s->port), idle(s->port);
  busy.send("GET /slow HTTP/1.1\r\nHost: t\r\n\r\n");
  std::this_thread::sleep_for(std::chrono::milliseconds(100));
  const auto t = Clock::now();
  s->server->stop(std::chrono::seconds(5));
  EXPECT_LT(secondsSince(t), 2.0);
  EXPECT_TRUE(busy.readUntilClosed(2));
  EXPECT_NE(busy.received.find("GET /slow"), std::string::npos) << busy.received;
  EXPECT_TRUE(idle.readUntilClosed(2));
  EXPECT_EQ(idle.received, "");
  Raw late(s->port);
  EXPECT_FALSE(late.connected());
}

TEST(HttpTest, UrlsQueriesAndFormsAreDecoded) {
  EXPECT_EQ(decodeUrl("/v1/images/a%2Fb%20c+d", false), "/v1/images/a/b c+d");
  EXPECT_EQ(decodeUrl("a+b%zz%4", true), "a b%zz%4");  // invalid escapes stay
  EXPECT_EQ(decodeUrl("%ff%fe", false), "\xff\xfe");
  EXPECT_EQ(encodeUrlPath("new/one_2.x~-"), "new/one_2.x~-");
  EXPECT_EQ(encodeUrlPath("sp ace?#%\xc3\xa9"), "sp%20ace%3F%23%25%C3%A9");
  EXPECT_EQ(decodeUrl(encodeUrlPath("a b/\xff+%"), false), "a b/\xff+%");
  const auto q = parseQuery("mode=paper&k=3&&flag&x=a%26b");
  ASSERT_EQ(q.size(), 4u);
  EXPECT_EQ(q[0], (std::pair<std::string, std::string>{"mode", "paper"}));
  EXPECT_EQ(q[2], (std::pair<std::string, std::string>{"flag", ""}));
  EXPECT_EQ(q[3].second, "a&b");

  const std::string body =
      "preamble\r\n--XyZ\r\nContent-Disposition: form-data; name=\"image\"; filename=\"c.png\"\r\n"
      "Content-Type: image/png\r\n\r\n\x89PNG\r\n--XyZ\r\nContent-Disposition: form-data; name=id\r\n\r\n"
      "cover-1\r\n--XyZ--\r\n";
  const auto parts = parseMultipart("multipart/form-data; boundary=XyZ", body);
  ASSERT_TRUE(parts);
  ASSERT_EQ(parts->size(), 2u);
  EXPECT_EQ((*parts)[0].name, "image");
  EXPECT_EQ((*parts)[0].filename, "c.png");
  EXPECT_EQ((*parts)[0].content_type, "image/png");
  EXPECT_EQ((*parts)[0].content, "\x89PNG");
  EXPECT_EQ((*parts)[1].name, "id");
  EXPECT_EQ((*parts)[1].content, "cover-1");
  EXPECT_FALSE(parseMultipart("multipart/form-data; boundary=\"XyZ\"", body.substr(0, body.size() - 9)));
  EXPECT_FALSE(parseMultipart("application/json", body));
  EXPECT_FALSE(parseMultipart("multipart/form-data", body));  // no boundary
  EXPECT_TRUE(parseMultipart("Multipart/Form-Data; boundary=\"XyZ\"", body));
}

TEST(HttpTest, ParseRequestSaysWhatBecameOfTheBytes) {
  const Limits limits;
  Parsed p = parseRequest("GET /a%20b?k=5 HTTP/1.1\r\nHost: t\r\n\r\nGET /next", limits);
  EXPECT_EQ(p.status, 0);
  EXPECT_EQ(p.request.path, "/a b");
  EXPECT_EQ(p.request.param("k"), "5");
  EXPECT_TRUE(p.keep_alive);
  EXPECT_EQ(p.consumed, std::string("GET /a%20b?k=5 HTTP/1.1\r\nHost: t\r\n\r\n").size());
  p = parseRequest("POST /x HTTP/1.1\r\nContent-Length: 10\r\n\r\nabc", limits);
  EXPECT_EQ(p.status, 0);
  EXPECT_EQ(p.consumed, 0u);  // incomplete
  p = parseRequest("POST /x HTTP/1.1\r\nContent-Length: 3\r\nContent-Length: 3\r\n\r\nabc", limits);
  EXPECT_EQ(p.status, 400);
  EXPECT_EQ(p.kind, "bad_content_length");
}

}  // namespace
}  // namespace jaguar::http
