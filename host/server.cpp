#include "host/server.hpp"

#include "host/answer_json.hpp"
#include "host/image_check.hpp"
#include "host/log.hpp"
#include "host/metrics.hpp"
#include "host/server_replies.hpp"
#include "host/web_assets.hpp"
#include "recognition/frame_decode.hpp"

#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <nlohmann/json.hpp>
#include <stdexcept>

namespace jaguar {
namespace {

using Clock = std::chrono::steady_clock;

// `text` as a whole decimal number into `out`: a minus sign only where T has one; no plus sign,
// space or trailing characters.
template <typename T>
bool wholeNumber(const std::string& text, T& out) {
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), out);
  return ec == std::errc() && end == text.data() + text.size();
}

// Connections the kernel holds for the accept loop.
constexpr int kListenBacklog = 1024;

}  // namespace

using namespace replies;

void ServerOptions::check() const {
  if (port < 0 || port > 65535) throw std::invalid_argument("port must lie in 0..65535");
  if (pipelines < 0 || pipelines > 64) throw std::invalid_argument("pipelines must lie in 0..64");
  if (queue < 0) throw std::invalid_argument("queue must be >= 0");
  recognize.check();
  if (max_body_bytes < 1024) throw std::invalid_argument("max_body_bytes must be at least 1024");
  if (max_pixels < 256) throw std::invalid_argument("max_pixels must be at least 256");
  if (read_timeout_s < 1) throw std::invalid_argument("read_timeout_s must be at least 1");
  if (idle_timeout_s < 1) throw std::invalid_argument("idle_timeout_s must be at least 1");
  if (max_connections < 1) throw std::invalid_argument("max_connections must be at least 1");
  if (shutdown_grace_s < 0) throw std::invalid_argument("shutdown_grace_s must be >= 0");
  if (queue_timeout_s < 1) throw std::invalid_argument("queue_timeout_s must be at least 1");
  if (min_rating < 0 || min_rating > 100) throw std::invalid_argument("--min-rating must lie in 0..100");
  if (!(watch_index_s >= 0)) throw std::invalid_argument("--watch-index must be >= 0 (seconds; 0: off)");
  if (tls_cert_file.empty() != tls_key_file.empty())
    throw std::invalid_argument("--tls-cert and --tls-key go together: give both (HTTPS) or neither (HTTP)");
}

RecognitionServer::RecognitionServer(std::shared_ptr<const IndexFile> index, Context* context,
                                     ExtractorPolicy policy, const ServerOptions& options)
    : context_(context), options_(options), current_(std::move(index)) {
  options_.check();
  if (!current_) throw std::invalid_argument("RecognitionServer: no index");
  if (!options_.demo_image_path.empty()) {
    std::ifstream in(options_.demo_image_path, std::ios::binary);
    if (in) demo_image_.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    int64_t w = 0, h = 0;
    if (demo_image_.empty() ||
        !imageDimensions({reinterpret_cast<const uint8_t*>(demo_image_.data()), demo_image_.size()}, w, h))
      throw std::invalid_argument("the demo image " + options_.demo_image_path + " is not a readable JPEG or PNG");
  }
  if (!options_.admin_token.empty()) {
    writer_lock_ = IndexLock::acquire(current_->path(), "jaguar-server (pid " + std::to_string(::getpid()) + ")");
    // A writer that finished between the caller's open and the lock left a newer file: updates
    // start from it, not from the copy opened before (mapping it again is cheap; its writer
    // computed the checksums just now).
    current_ = std::make_shared<const IndexFile>(IndexFile::open(current_->path(), /*verify_checksums=*/false));
  }
  const int n =
      options_.pipelines > 0 ? options_.pipelines : int(std::max(1u, std::thread::hardware_concurrency()));
  pipelines_ = n;
  routes();
  http::Limits limits;
  limits.max_body_bytes = options_.max_body_bytes;
  limits.header_timeout_s = limits.body_timeout_s = options_.read_timeout_s;
  limits.idle_timeout_s = options_.idle_timeout_s;
  limits.write_timeout_s = options_.read_timeout_s;
  limits.max_connections = options_.max_connections;
  // Workers: every pipeline busy plus the queue waiting plus a few for cheap requests (more
  // would wait in the pool's queue, where the pipelines' queue answers 503 first).
  http_ = std::make_unique<http::Server>(
      limits, size_t(n + options_.queue + 4),
      [this](http::Request& req, http::Response& res) {
        try {
          if (req.method == "OPTIONS")
            preflight(req, res);
          else
            router_.dispatch(req, res);
        } catch (const std::exception& e) {
          const std::string id = res.header("X-Request-Id");
          res = http::Response();
          res.setHeader("X-Request-Id", id);
          internalError(res, req.method + " " + req.path, e.what());
        }
        corsHeaders(req.header("Origin"), res);
      },
      [this](const http::Request& req, const http::Response& res) {
        const std::string kind = res.header("X-Error-Kind");
        metrics_.countRequest(req.path, res.status, kind);
        if (!options_.log_requests) return;
        // A balancer's health checks (every second or so) would drown the log: the probes that
        // answer 200 are counted in /metrics only.
        if (res.status == 200 && req.method == "GET" && (req.path == "/healthz" || req.path == "/readyz"))
          return;
        const double ms = msSince(req.received);
        char took[32];
        std::snprintf(took, sizeof took, "%.1f", ms);
        const std::string id = res.header("X-Request-Id");
        log::write(log::Level::Info, "request",
                   "request " + id + ": " + req.method + " " + req.path + " " + std::to_string(res.status) +
                       " " + took + " ms" + (kind.empty() ? "" : " (" + kind + ")"),
                   {{"id", id},
                    {"method", req.method},
                    {"path", req.path},
                    {"status", res.status},
                    {"ms", ms},
                    {"kind", kind},
                    {"remote", req.remote}});
      });
  reloadTls();  // before the kernels: a wrong file is reported at once
  // A warm start: the kernels the last run made, made again on every core before the
  // recognizers ask for theirs one by one.
  if (context_ && options_.warm_up && context_->listedKernels() > 0) preloadListedKernels(*context_);
  for (int i = 0; i < n; ++i)
    idle_.push_back(std::make_unique<Pipeline>(
        Pipeline{current_, std::make_unique<Recognizer>(*current_, context, policy)}));
}

RecognitionServer::~RecognitionServer() { stop(); }

void RecognitionServer::reloadTls() {
  if (options_.tls_cert_file.empty()) return;
  http_->useTls(options_.tls_cert_file, options_.tls_key_file);
}

bool RecognitionServer::corsAllows(const std::string& origin) const {
  const auto& allowed = options_.cors_origins;
  return !origin.empty() && (std::find(allowed.begin(), allowed.end(), "*") != allowed.end() ||
                             std::find(allowed.begin(), allowed.end(), origin) != allowed.end());
}

void RecognitionServer::corsHeaders(const std::string& origin, http::Response& res) const {
  const auto& allowed = options_.cors_origins;
  const bool any = std::find(allowed.begin(), allowed.end(), "*") != allowed.end();
  // The answer depends on the Origin whenever some origins are allowed and others not: caches
  // must keep them apart, refused ones included.
  if (!allowed.empty() && !any) res.setHeader("Vary", "Origin");
  if (!corsAllows(origin)) return;
  res.setHeader("Access-Control-Allow-Origin", any ? "*" : origin);
  res.setHeader("Access-Control-Expose-Headers", "X-Request-Id, X-Error-Kind, Retry-After, Location");
}

void RecognitionServer::preflight(const http::Request& req, http::Response& res) const {
  const std::string origin = req.header("Origin");
  if (!corsAllows(origin))
    return error(res, 403, "cors_not_allowed",
                 origin.empty() ? "OPTIONS is answered to CORS preflights (with an Origin header)"
                                : "the origin " + origin + " may not call this server (jaguar-server --cors-origin)");
  res.status = 204;
  res.content_type.clear();
  res.setHeader("Access-Control-Allow-Methods", "GET, POST, PATCH, DELETE, OPTIONS");
  res.setHeader("Access-Control-Allow-Headers", "Authorization, Content-Type");
  res.setHeader("Access-Control-Max-Age", "600");
}

std::shared_ptr<const IndexFile> RecognitionServer::index() const {
  std::lock_guard lock(mutex_);
  return current_;
}

RecognitionServer::Lease RecognitionServer::acquire(bool& overloaded) {
  Lease p(nullptr, Returner{this});
  std::shared_ptr<const IndexFile> current;
  {
    std::unique_lock lock(mutex_);
    overloaded = false;
    if (idle_.empty()) {
      if (waiting_ >= options_.queue) {
        overloaded = true;
        return p;
      }
      ++waiting_;
      const bool got = available_.wait_for(lock, std::chrono::seconds(options_.queue_timeout_s),
                                           [&] { return !idle_.empty(); });
      --waiting_;
      if (!got) {  // waited its deadline in the queue: answered as overload
        overloaded = true;
        return p;
      }
    }
    p.reset(idle_.back().release());
    idle_.pop_back();
    current = current_;
  }
  // An update happened: same model, new references and tables. Should this throw, the lease
  // still returns the pipeline.
  if (p->index != current) {
    p->recognizer->setDatabase(*current);
    p->index = std::move(current);
  }
  return p;
}

RecognitionServer::Hold RecognitionServer::holdPipelines() {
  Hold hold;
  for (int i = 0; i < pipelines_; ++i) {
    std::unique_lock lock(mutex_);
    available_.wait(lock, [&] { return !idle_.empty(); });
    hold.leases_.emplace_back(idle_.back().release(), Returner{this});
    idle_.pop_back();
  }
  return hold;
}

void RecognitionServer::Returner::operator()(Pipeline* p) const {
  {
    std::lock_guard lock(server->mutex_);
    server->idle_.emplace_back(p);
  }
  server->available_.notify_one();
}

namespace {

// Equal strings, in time independent of where they differ (the length is not secret).
bool sameSecret(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (size_t i = 0; i < a.size(); ++i) diff |= uint8_t(a[i]) ^ uint8_t(b[i]);
  return diff == 0;
}

}  // namespace

bool RecognitionServer::servingYet(http::Response& res) {
  if (ready_) return true;
  std::string failed;
  {
    std::lock_guard lock(ready_mutex_);
    failed = warm_error_;
  }
  if (!failed.empty()) {
    error(res, 503, "warm_up_failed", "the server could not make its kernels: " + failed);
    return false;
  }
  res.setHeader("Retry-After", "1");
  const int done = warm_done_.load(), total = warm_total_.load();
  error(res, 503, "warming_up",
        "the server is making its kernels (warm-up" +
            (total > 0 ? " step " + std::to_string(done) + " of " + std::to_string(total) : std::string()) +
            "); retry shortly, or wait until GET /readyz answers 200");
  return false;
}

void RecognitionServer::recognize(const http::Request& req, http::Response& res) {
  RecognizeOptions o = options_.recognize;
  // Parameter `name` as a whole decimal integer ("k=abc", "k=5x", "k=" are refused by name).
  const auto integer = [&](const char* name) {
    const std::string v = req.param(name);
    int n = 0;
    if (!wholeNumber(v, n)) throw std::invalid_argument(std::string(name) + "=" + v + " is not an integer");
    return n;
  };
  try {
    if (req.hasParam("mode")) o.shortlist.mode = parseMode(req.param("mode"));
    if (req.hasParam("k")) o.shortlist.k = integer("k");
    if (req.hasParam("min_inliers")) o.verify.min_inliers = integer("min_inliers");
    if (req.hasParam("objects")) o.objects = parseObjects(req.param("objects"));
    o.check();
  } catch (const std::exception& e) {
    return error(res, 400, "bad_option", std::string("mode / k / min_inliers / objects: ") + e.what());
  }
  // The image is the body itself, or a browser's FormData upload: the field "image" (else the
  // first file) of a multipart/form-data body.
  std::span<const uint8_t> body = bytesOf(req.body);
  const std::string type = req.header("Content-Type");
  std::optional<std::vector<http::FormPart>> form;  // `body` may point into it
  if (http::isMultipartForm(type)) {
    form = http::parseMultipart(type, req.body);
    const http::FormPart* image = nullptr;
    if (form)
      for (const http::FormPart& part : *form)
        if (part.name == "image" || (!image && !part.filename.empty())) image = &part;
    if (!image)
      return error(res, 400, "bad_form",
                   "a multipart/form-data recognition needs the image in a field named image (or a file field)");
    body = bytesOf(image->content);
  }
  if (const ImageProblem p = checkImageBody(body, options_.max_pixels))
    return error(res, p.status, p.kind, p.message);
  if (!servingYet(res)) return;
  try {
    bool overloaded = false;
    Lease pipeline = acquire(overloaded);
    if (overloaded) {
      res.setHeader("Retry-After", "1");
      return error(res, 503, "overloaded", "every pipeline is busy and the queue is full; retry shortly");
    }
    const Recognition r = pipeline->recognizer->recognize(body, o);
    pipeline.reset();  // back in the pool before the answer is built
    metrics_.observeStages(r.times);
    reply(res, 200, recognitionJson(r, o.objects != 1));
  } catch (const std::invalid_argument& e) {
    error(res, 400, "bad_image", e.what());
  } catch (const std::exception& e) {
    internalError(res, "recognition", e.what());
  }
}

bool RecognitionServer::authorised(const http::Request& req, http::Response& res) const {
  if (options_.admin_token.empty()) {
    error(res, 403, "updates_disabled",
          "this server takes no updates: start it with --token-file FILE or JAGUAR_ADMIN_TOKEN set");
    return false;
  }
  const std::string header = req.header("Authorization");
  const std::string prefix = "Bearer ";
  if (header.rfind(prefix, 0) != 0 || !sameSecret(header.substr(prefix.size()), options_.admin_token)) {
    res.setHeader("WWW-Authenticate", "Bearer");
    error(res, 401, "unauthorized",
          header.empty() ? "updates need the header Authorization: Bearer <token>" : "wrong token");
    return false;
  }
  return true;
}

void RecognitionServer::routes() {
  http::Router& r = router_;
  using Req = const http::Request&;
  using Res = http::Response&;
  r.add("GET", "/", [](Req, Res res) {
    res.body = std::string(kDemoPage);
    res.content_type = "text/html; charset=utf-8";
  });
  r.add("GET", "/openapi.json", [](Req, Res res) {
    res.body = std::string(kOpenApi);
    res.content_type = "application/json";
  });
  r.add("GET", "/demo/sample.jpg", [this](Req, Res res) {
    if (demo_image_.empty())
      return error(res, 404, "not_found", "this server has no sample frame (jaguar-server --demo-image FILE)");
    res.body = demo_image_;
    res.content_type = demo_image_[0] == char(0x89) ? "image/png" : "image/jpeg";
  });
  r.add("POST", "/v1/recognize", [this](Req req, Res res) { recognize(req, res); });
  // Every reference, or a page of them: ?offset=M&limit=N (next_offset: the next page's, or
  // null after the last).
  r.add("GET", "/v1/images", [this](Req req, Res res) {
    const auto index = this->index();
    const size_t total = index->size();
    size_t offset = 0, limit = total;
    for (const auto& [name, value] : req.params) {
      if (name != "offset" && name != "limit") continue;
      size_t v = 0;
      if (!wholeNumber(value, v) || (name == "limit" && v == 0))
        return error(res, 400, "bad_option",
                     name + " must be a " + (name == "limit" ? "positive" : "non-negative") +
                         " integer, not \"" + value + "\"");
      (name == "offset" ? offset : limit) = v;
    }
    json list = json::array();
    const size_t first = std::min(offset, total);  // past the end: an empty page
    const size_t end = first + std::min(limit, total - first);
    for (size_t i = first; i < end; ++i) list.push_back(referenceJson(index->reference(i)));
    reply(res, 200,
          {{"images", list},
           {"total", total},
           {"offset", offset},
           {"next_offset", end < total ? json(end) : json()}});
  });
  r.add("POST", "/v1/images", [this](Req req, Res res) { addImage(req, res); });
  r.addPrefix("GET", "/v1/images/", [this](Req req, Res res) {
    const auto index = this->index();
    const int64_t row = index->find(req.path_rest);
    if (row < 0) return error(res, 404, "not_found", "no reference with id \"" + req.path_rest + "\"");
    reply(res, 200, referenceJson(index->reference(size_t(row))));
  });
  r.addPrefix("DELETE", "/v1/images/", [this](Req req, Res res) { removeImage(req, res); });
  r.addPrefix("PATCH", "/v1/images/", [this](Req req, Res res) { updateImage(req, res); });
  r.add("GET", "/metrics", [this](Req, Res res) {
    res.body = metricsText();
    res.content_type = "text/plain; version=0.0.4";
  });
  r.add("GET", "/healthz", [this](Req, Res res) {
    reply(res, 200,
          {{"status", "ok"},
           {"ready", ready()},
           {"references", index()->size()},
           {"backend", context_ ? "vulkan" : "cpu"},
           {"updates", !options_.admin_token.empty()}});
  });
  // Readiness (for load balancers and scripts): 503 with the reason until warm, then 200.
  r.add("GET", "/readyz", [this](Req, Res res) {
    const uint64_t created = context_ ? context_->pipelinesCreated() : 0;
    if (ready()) {
      reply(res, 200, {{"status", "ready"}, {"warm_up_s", warmUpSeconds()}, {"pipelines_created", created}});
      return;
    }
    std::string failed;
    {
      std::lock_guard lock(ready_mutex_);
      failed = warm_error_;
    }
    res.setHeader("Retry-After", "1");
    reply(res, 503,
          {{"status", failed.empty() ? "warming_up" : "warm_up_failed"},
           {"reason", failed.empty() ? "making and running every kernel recognitions can use" : failed},
           {"steps_done", warm_done_.load()},
           {"steps", warm_total_.load()},
           {"pipelines_created", created}});
  });
  // Unknown paths are a JSON 404, known ones with another method a 405 naming the allowed
  // ones (http::Router).
}

std::string RecognitionServer::metricsText() {
  ServerMetrics::Gauges g;
  {
    std::lock_guard lock(mutex_);
    g.queue_depth = waiting_;
    g.pipelines_busy = pipelines_ - int(idle_.size());
  }
  g.ready = ready();
  g.device_pipelines_created = context_ ? context_->pipelinesCreated() : 0;
  g.connections = http_->connections();
  g.backend = context_ ? "vulkan" : "cpu";
  g.device = context_ ? context_->device().name : "cpu";
  return metrics_.text(g);
}

void RecognitionServer::start() {
  port_ = http_->listen(options_.host, options_.port, kListenBacklog);
  http_->start();
  started_ = Clock::now();
  if (options_.watch_index_s > 0) watch_thread_ = std::thread([this] { watchIndex(); });
  if (!options_.warm_up) {
    ready_ = true;
    return;
  }
  warm_thread_ = std::thread([this] { warmUp(); });
}

void RecognitionServer::warmUp() {
  // Every pipeline is idle until ready (requests are refused before): each warms a share, at
  // once, so that a second core shortens what a cold start spends compiling.
  std::vector<Pipeline*> pipelines;
  {
    std::lock_guard lock(mutex_);
    for (auto& p : idle_) pipelines.push_back(p.get());
  }
  const int n = int(pipelines.size());
  std::vector<int> done(size_t(n), 0), total(size_t(n), 0);
  std::mutex progress_mutex;
  std::string failure;
  std::vector<std::thread> threads;
  for (int i = 0; i < n; ++i)
    threads.emplace_back([&, i] {
      try {
        pipelines[size_t(i)]->recognizer->warmUp(options_.recognize, i, n, [&](int d, int t) {
          if (stopping_) throw std::runtime_error("stopped");
          std::lock_guard lock(progress_mutex);
          done[size_t(i)] = d;
          total[size_t(i)] = t;
          int all_done = 0, all = 0;
          for (int j = 0; j < n; ++j) all_done += done[size_t(j)], all += total[size_t(j)];
          warm_done_ = all_done;
          warm_total_ = all;
        });
      } catch (const std::exception& e) {
        std::lock_guard lock(progress_mutex);
        if (failure.empty()) failure = e.what();
      }
    });
  for (std::thread& t : threads) t.join();
  if (stopping_) return;
  // Persisted now, so that a crash later still leaves the next start a warm cache.
  if (failure.empty() && context_) context_->savePipelineCache();
  const double seconds = std::chrono::duration<double>(Clock::now() - started_).count();
  {
    std::lock_guard lock(ready_mutex_);
    warm_seconds_ = seconds;
    warm_error_ = failure;
    if (failure.empty()) ready_ = true;
  }
  ready_changed_.notify_all();
  const unsigned long long kernels = context_ ? context_->pipelinesCreated() : 0;
  char took[32];
  std::snprintf(took, sizeof took, "%.1f", seconds);
  if (!failure.empty())
    log::write(log::Level::Error, "warm_up_failed",
               "the warm-up failed after " + std::string(took) + " s: " + failure,
               {{"seconds", seconds}, {"reason", failure}});
  else if (options_.log_requests)
    log::write(log::Level::Info, "ready",
               "ready in " + std::string(took) + " s (" + std::to_string(kernels) + " device kernels made)",
               {{"seconds", seconds}, {"device_kernels", kernels}});
}

bool RecognitionServer::waitUntilReady() {
  std::unique_lock lock(ready_mutex_);
  ready_changed_.wait(lock, [&] { return ready_ || !warm_error_.empty() || stopping_; });
  return ready_;
}

double RecognitionServer::warmUpSeconds() const {
  std::lock_guard lock(ready_mutex_);
  return warm_seconds_;
}

void RecognitionServer::watchIndex() {
  const auto interval = std::chrono::duration<double>(options_.watch_index_s);
  std::unique_lock lock(ready_mutex_);
  while (!ready_changed_.wait_for(lock, interval, [this] { return stopping_.load(); })) {
    lock.unlock();
    try {
      reloadIfChanged();
    } catch (const std::exception& e) {
      log::write(
          log::Level::Error, "reload_failed",
          std::string("the index file changed but cannot be served; serving it as before: ") + e.what(),
          {{"reason", e.what()}});
    }
    lock.lock();
  }
}

void RecognitionServer::stop() {
  if (!http_) return;
  {
    std::lock_guard lock(ready_mutex_);
    stopping_ = true;
  }
  ready_changed_.notify_all();
  if (warm_thread_.joinable()) warm_thread_.join();  // the warm-up ends at its next step
  if (watch_thread_.joinable()) watch_thread_.join();
  // Stops accepting; requests in flight get the grace period, then connections close.
  http_->stop(std::chrono::seconds(options_.shutdown_grace_s));
}

}  // namespace jaguar
