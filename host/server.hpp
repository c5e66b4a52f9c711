// The edge server: HTTP/1.1 (host/http.hpp, on Boost.Beast) in front of a pool of recognition
// pipelines.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "host/http.hpp"
#include "host/metrics.hpp"
#include "index_builder/index_file.hpp"
#include "index_builder/index_lock.hpp"
#include "recognition/recognizer.hpp"
#include "runtime/context.hpp"

namespace jaguar {

struct ServerOptions {
  std::string host = "127.0.0.1";
  int port = 8080;  ///< 0: any free port (port() says which)
  /// Recognition pipelines working at once, each with its own buffers and command buffers
  /// (0: one per core). The device queue is shared; Context serialises submissions.
  int pipelines = 0;
  /// Requests that may wait for a pipeline; one more is answered 503 with Retry-After.
  int queue = 16;
  /// Seconds a request may wait in that queue before it too is answered 503. (The work itself
  /// is bounded by the frame's size: frames are downscaled to max_frame_pixels before SIFT.)
  int queue_timeout_s = 10;
  /// Largest request body (bytes), counted as it arrives (chunked too): more is 413.
  size_t max_body_bytes = 8u << 20;
  /// Largest image (width x height) a header may announce: more is 422, before decoding.
  int64_t max_pixels = 4096ll * 4096;
  /// Seconds a client may take to send a request's headers (from the connection's opening),
  /// and again its body: a client that drips bytes is answered 408 and closed.
  int read_timeout_s = 10;
  /// Seconds a keep-alive connection may wait for its next request.
  int idle_timeout_s = 5;
  /// Connections open at once; one more is answered 503 and closed. Open connections cost a
  /// few kilobytes each (no thread), so slow and idle clients do not hold recognition up.
  int max_connections = 512;
  /// On stop(), seconds the requests in flight get before their connections are closed.
  int shutdown_grace_s = 10;
  /// Origins whose pages may call the API from a browser (CORS, with preflight): exact
  /// origins such as "https://app.example.com", or "*" for any. Empty: none (same origin only,
  /// as the demo page at / is).
  std::vector<std::string> cors_origins;
  /// HTTPS instead of HTTP: a PEM certificate chain (the server's certificate first) and its
  /// unencrypted PEM private key; both or neither. reloadTls() reads them again (renewals).
  std::string tls_cert_file, tls_key_file;
  /// A JPEG the demo page offers as a sample frame (GET /demo/sample.jpg); empty: none.
  std::string demo_image_path;
  /// Log one line per request on stderr.
  bool log_requests = true;
  /// Bearer token that POST /v1/images and DELETE /v1/images/{id} require (401 without it);
  /// empty: updates are disabled (403). With a token the server holds the index's writer lock
  /// (IndexLock) while it lives: a second server with updates, or jaguar-index add, on the
  /// same file is refused rather than losing one side's updates.
  std::string admin_token;
  /// Adds whose image rates below this (recognition/rating.hpp, 0-100) are refused with 422
  /// low_rating; 0 accepts every image. Every add's answer carries its rating.
  int min_rating = 0;
  /// Every request's recognition settings (shortlist mode, k, min_inliers, objects); a
  /// request's query parameters of those names override them.
  RecognizeOptions recognize;
  /// Before it reports ready (GET /readyz), the server makes and runs every kernel its
  /// recognitions can use (Recognizer::warmUp), so that no frame size stalls a request; until
  /// then recognitions and updates answer 503. Off: ready at once, kernels made on first use.
  bool warm_up = true;
  /// Seconds between checks whether another file replaced the index (jaguar-index add, a
  /// writer replica's update, a copy); a changed file is mapped again as reload() does, so
  /// replicas follow one writer without a signal. 0: only on reload() (SIGHUP).
  double watch_index_s = 2;
  void check() const;
};

class RecognitionServer {
 public:
  /// `context` null: the CPU backend; it must outlive the server. Updates (POST and DELETE
  /// /v1/images) rewrite the index file atomically and switch to the new file; requests in
  /// flight finish on the one they started with.
  RecognitionServer(std::shared_ptr<const IndexFile> index, Context* context, ExtractorPolicy policy,
                    const ServerOptions& options);
  ~RecognitionServer();

  /// Binds (throws std::runtime_error when it cannot) and serves on a thread of its own; the
  /// warm-up (ServerOptions::warm_up) runs on threads of its own meanwhile.
  void start();
  /// Whether the warm-up is done (recognitions are served).
  bool ready() const { return ready_.load(); }
  /// Blocks until ready (true), or until the warm-up failed or the server stopped (false).
  bool waitUntilReady();
  /// Seconds from start() to ready (0 before).
  double warmUpSeconds() const;

  /// Maps the index file again (checksums verified) and serves it from the next request on:
  /// for a server without updates whose file another process rewrote (jaguar-index add, a
  /// writer replica). Requests in flight finish on the old mapping. Throws (the old index
  /// stays) when the file cannot be opened.
  void reload();
  /// reload() when the index at its path is no longer the one mapped (IndexStamp: the file or
  /// its journal changed), and not the one a failed reload already reported; true when it
  /// reloaded. Throws as reload().
  bool reloadIfChanged();
  /// Reads the TLS certificate and key again (a renewed pair) for the connections opened from
  /// now on; throws (the old pair stays) when they cannot be used. No-op without TLS.
  void reloadTls();
  /// "https" with a certificate, else "http".
  const char* scheme() const { return options_.tls_cert_file.empty() ? "http" : "https"; }
  /// Stops accepting, lets requests in flight finish, joins.
  void stop();
  int port() const { return port_; }
  /// The index requests start on now.
  std::shared_ptr<const IndexFile> index() const;

 private:
  // A recognizer and the index it works on (the current one, or the one before an update
  // while a request finishes on it).
  struct Pipeline {
    std::shared_ptr<const IndexFile> index;
    std::unique_ptr<Recognizer> recognizer;
  };
  // Gives a lent pipeline back to the pool.
  struct Returner {
    RecognitionServer* server;
    void operator()(Pipeline* p) const;
  };
  /// A pipeline lent out: back in the pool when the lease ends (whatever ends it).
  using Lease = std::unique_ptr<Pipeline, Returner>;

 public:
  /// Every recognition pipeline out of the pool while a Hold lives: recognitions meanwhile
  /// wait in the queue, or with it full answer 503. For tests of the overload path, which
  /// would otherwise depend on how fast requests are served.
  class Hold {
    friend class RecognitionServer;
    std::vector<Lease> leases_;
  };
  /// Takes every pipeline (waiting for those at work to come back).
  Hold holdPipelines();

 private:
  /// An idle pipeline switched to the current index; empty with `overloaded` when every one is
  /// busy and the queue is full, or the wait passed queue_timeout_s.
  Lease acquire(bool& overloaded);
  void routes();
  /// Makes every pipeline warm (all at once, sharing the work), then ready.
  void warmUp();
  /// False (with a 503 set) while warming up.
  bool servingYet(http::Response& res);
  void recognize(const http::Request& req, http::Response& res);
  bool authorised(const http::Request& req, http::Response& res) const;
  void addImage(const http::Request& req, http::Response& res);
  void removeImage(const http::Request& req, http::Response& res);
  void updateImage(const http::Request& req, http::Response& res);
  /// Writes `contents` over the index file and makes the new file current.
  void publish(const IndexContents& contents);
  /// Makes the index file and its journal as they are now current (after an append).
  void openAgain();
  /// Requests from now on start on `index`.
  void serve(std::shared_ptr<const IndexFile> index);

  Context* context_;
  ServerOptions options_;
  IndexLock writer_lock_;  // held when updates are on
  http::Router router_;
  std::unique_ptr<http::Server> http_;
  int port_ = 0;

  mutable std::mutex mutex_;
  std::condition_variable available_;
  std::shared_ptr<const IndexFile> current_;
  std::vector<std::unique_ptr<Pipeline>> idle_;
  int waiting_ = 0;
  std::mutex update_mutex_;  // one index update at a time

  std::string metricsText();  // GET /metrics
  ServerMetrics metrics_;
  std::string demo_image_;  // the bytes of options_.demo_image_path
  /// Whether a page of `origin` may call the API (ServerOptions::cors_origins).
  bool corsAllows(const std::string& origin) const;
  /// The CORS headers for a request from `origin` (none when it is not allowed).
  void corsHeaders(const std::string& origin, http::Response& res) const;
  /// OPTIONS: a CORS preflight's answer.
  void preflight(const http::Request& req, http::Response& res) const;
  int pipelines_ = 0;  // in all; those not in idle_ are lent out

  // Readiness: the warm-up's thread, its progress (steps done of total), its failure.
  std::thread warm_thread_;
  std::thread watch_thread_;  // ServerOptions::watch_index_s
  void watchIndex();
  void reloadLocked();                      // reload() with update_mutex_ held
  std::optional<IndexStamp> failed_stamp_;  // the file a reload last failed on (under update_mutex_)
  std::atomic<bool> ready_{false}, stopping_{false};
  std::atomic<int> warm_done_{0}, warm_total_{0};
  std::chrono::steady_clock::time_point started_;
  double warm_seconds_ = 0;  // under ready_mutex_
  std::string warm_error_;   // under ready_mutex_
  mutable std::mutex ready_mutex_;
  std::condition_variable ready_changed_;
};

}  // namespace jaguar
