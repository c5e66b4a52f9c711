#include "tools/bench_server.hpp"

#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <mutex>
#include <opencv2/imgcodecs.hpp>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "tools/common/labelled_queries.hpp"
#include "tools/common/tool_common.hpp"

// After Eigen: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

namespace jaguar::bench {

using nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;

double now() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

}  // namespace

std::vector<int> intList(const std::string& s, const char* what) {
  std::vector<int> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) try {
      out.push_back(std::stoi(item));
    } catch (const std::exception&) {
      throw std::invalid_argument(std::string(what) + ": \"" + item + "\" is not a number");
    }
  if (out.empty()) throw std::invalid_argument(std::string(what) + " is empty");
  return out;
}

std::vector<std::string> stringList(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) out.push_back(item);
  return out;
}

// The backends of a comma list, each "vulkan" or "cpu".
std::vector<std::string> backendList(const std::string& list, const char* option) {
  std::vector<std::string> out = stringList(list);
  for (const std::string& b : out)
    if (b != "vulkan" && b != "cpu")
      throw std::invalid_argument(std::string(option) + ": \"" + b + "\" is neither vulkan nor cpu");
  return out;
}

// A Context for the Vulkan backend (described into `device`); none for the CPU backend.
std::unique_ptr<Context> contextFor(const std::string& backend, std::string& device) {
  if (backend != "vulkan") return nullptr;
  auto context = std::make_unique<Context>();
  device = tools::describe(context->device());
  return context;
}

// "0.75x, 1x equalised, 0.5x equalised, Fisher shortlist", or "none".
std::string retryList(const RecognizeOptions& options) {
  std::string out;
  for (const RetryStep& step : options.retry.steps()) {
    std::ostringstream s;
    if (step.fisher)
      s << "Fisher shortlist";
    else
      s << step.scale << "x" << (step.equalise ? " equalised" : "");
    out += (out.empty() ? "" : ", ") + s.str();
  }
  return out.empty() ? "none" : out;
}

// The recognition server in this process on a free loopback port, request logs off, started
// (pipelines 0: one per core); `recognize`: its settings (a request's k and mode override them).
std::unique_ptr<RecognitionServer> startServer(std::shared_ptr<const IndexFile> index, Context* context,
                                               int pipelines, int queue, const RecognizeOptions& recognize) {
  ServerOptions o;
  o.recognize = recognize;
  o.port = 0;
  o.pipelines = pipelines;
  o.queue = queue;
  o.log_requests = false;
  auto server =
      std::make_unique<RecognitionServer>(std::move(index), context, ExtractorPolicy::AllowOther, o);
  server->start();
  if (!server->waitUntilReady()) throw std::runtime_error("the server's warm-up failed");
  return server;
}

void writeJson(const std::string& path, const json& j) {
  std::ofstream f(path);
  f << j.dump(2) << "\n";
  if (!f) throw std::runtime_error("cannot write " + path);
}

// `requests` requests (query (first + i) % n) from `clients` threads, each with one keep-alive
// connection to ports[client % ports.size()].
Row drive(const std::string& host, const std::vector<int>& ports, const std::vector<Query>& queries,
          bool labelled, int clients, int requests, int k, const std::string& mode, int first) {
  Row row;
  row.clients = clients;
  row.requests = requests;
  const std::string path = "/v1/recognize?k=" + std::to_string(k) + (mode.empty() ? "" : "&mode=" + mode);
  std::atomic<int> next{0};
  std::mutex mutex;
  auto worker = [&](int port) {
    httplib::Client c(host, port);
    c.set_keep_alive(true);
    c.set_tcp_nodelay(true);
    c.set_read_timeout(300, 0);
    std::vector<double> latency, server;
    int correct = 0, wrong = 0, errors = 0;
    for (int i; (i = next++) < requests;) {
      const Query& q = queries[size_t(first + i) % queries.size()];
      const auto t0 = Clock::now();
      const auto res = c.Post(path, q.bytes, q.type);
      const double ms = msSince(t0);
      if (!res || res->status != 200) {
        ++errors;
        continue;
      }
      latency.push_back(ms);
      const json j = json::parse(res->body);
      server.push_back(j["timings_ms"]["total"].get<double>());
      // A label names a reference by id or by name (its file name, for indexed folders).
      const bool none = j["match"].is_null();
      const bool right = none ? q.reference.empty()
                              : q.reference == j["match"]["id"].get<std::string>() ||
                                    q.reference == j["match"]["name"].get<std::string>();
      if (labelled) (right ? correct : wrong)++;
    }
    std::lock_guard lock(mutex);
    row.latency_ms.insert(row.latency_ms.end(), latency.begin(), latency.end());
    row.server_ms.insert(row.server_ms.end(), server.begin(), server.end());
    row.correct += correct;
    row.wrong += wrong;
    row.errors += errors;
  };
  const auto t0 = Clock::now();
  std::vector<std::thread> threads;
  for (int t = 0; t < clients; ++t) threads.emplace_back(worker, ports[size_t(t) % ports.size()]);
  for (std::thread& t : threads) t.join();
  row.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  std::sort(row.latency_ms.begin(), row.latency_ms.end());
  return row;
}

// The query files as request bodies: as stored, or (resolution "WxH") resized to that pixel
// count and encoded as JPEG at quality 90, as the AR client sends them.
std::vector<Query> loadQueries(const std::vector<std::string>& sources, const std::string& resolution,
                               bool& labelled) {
  const std::vector<tools::LabelledQuery> listed = tools::readQueries(sources, labelled);
  if (listed.empty()) throw std::invalid_argument("no queries");
  const std::optional<tools::Resolution> size =
      resolution.empty() ? std::nullopt : std::optional(tools::parseResolutions(resolution).at(0));
  std::vector<Query> queries;
  for (const tools::LabelledQuery& q : listed) {
    std::ifstream in(q.path, std::ios::binary);
    if (!in) throw std::invalid_argument("cannot read " + q.path);
    std::string bytes((std::istreambuf_iterator<char>(in)), {});
    if (size) {
      const cv::Mat img = cv::imdecode(cv::Mat(1, int(bytes.size()), CV_8U, bytes.data()), cv::IMREAD_COLOR);
      if (img.empty()) throw std::invalid_argument("cannot decode " + q.path);
      double sx = 1, sy = 1;
      std::vector<uint8_t> jpeg;
      cv::imencode(".jpg", tools::resizeToPixels(img, *size, sx, sy), jpeg, {cv::IMWRITE_JPEG_QUALITY, 90});
      bytes.assign(jpeg.begin(), jpeg.end());
    }
    const bool png = bytes.size() > 4 && bytes.compare(1, 3, "PNG") == 0;
    queries.push_back({std::move(bytes), png ? "image/png" : "image/jpeg", q.reference});
  }
  return queries;
}

std::string meanStd(const std::vector<double>& v) {
  return tools::fixed(mean(v), 2) + " +- " + tools::fixed(stddev(v), 2);
}

void addIndexAndQueries(CLI::App& cmd, std::string& index, std::vector<std::string>& queries,
                        std::string& resolution) {
  cmd.add_option("--index", index, "index file")->required()->check(CLI::ExistingFile);
  cmd.add_option("queries", queries, "query photos: a CSV query,reference or image files and folders")
      ->required();
  cmd.add_option("--resolution", resolution,
                 "resize each query to this pixel count and JPEG-encode it (q 90)")
      ->capture_default_str();
}

void execProgram(const std::string& program, const std::vector<std::string>& args) {
  std::vector<char*> argv = {const_cast<char*>(program.c_str())};
  for (const std::string& s : args) argv.push_back(const_cast<char*>(s.c_str()));
  argv.push_back(nullptr);
  ::execvp(program.c_str(), argv.data());
  std::fprintf(stderr, "error: cannot run %s: %s\n", program.c_str(), std::strerror(errno));
  std::_Exit(127);
}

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
    execProgram(program, args);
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

std::string siblingProgram(const std::string& folder, const std::string& name) {
  char self[4096];
  const ssize_t n = ::readlink("/proc/self/exe", self, sizeof self - 1);
  if (n <= 0) return name;
  self[n] = 0;
  const std::filesystem::path here = std::filesystem::path(self).parent_path();
  for (const std::filesystem::path& p : {here.parent_path() / folder / name, here / name})
    if (std::filesystem::exists(p)) return p.string();
  return name;
}

}  // namespace jaguar::bench
