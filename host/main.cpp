// jaguar-server: recognises camera frames against a reference index, over HTTP.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <cctype>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <memory>

#include "host/log.hpp"
#include "host/recognize_options.hpp"
#include "host/server.hpp"
#include "pipeline/allocator.hpp"

using namespace jaguar;

namespace {
volatile std::sig_atomic_t g_stop = 0, g_reload = 0;
void onSignal(int) { g_stop = 1; }
void onHangup(int) { g_reload = 1; }

// The bearer token for updates: the first line of `file`, else JAGUAR_ADMIN_TOKEN, else none.
std::string adminToken(const std::string& file) {
  std::string token;
  if (!file.empty()) {
    std::ifstream in(file);
    if (!in || !std::getline(in, token)) throw std::runtime_error("cannot read a token from " + file);
  } else if (const char* env = std::getenv("JAGUAR_ADMIN_TOKEN")) {
    token = env;
  } else {
    return {};
  }
  while (!token.empty() && std::isspace(uint8_t(token.back()))) token.pop_back();
  while (!token.empty() && std::isspace(uint8_t(token.front()))) token.erase(token.begin());
  if (token.size() < 16)
    throw std::runtime_error("the admin token (" + (file.empty() ? std::string("JAGUAR_ADMIN_TOKEN") : file) +
                             ") must be at least 16 characters; e.g. openssl rand -hex 16");
  return token;
}
}  // namespace

int main(int argc, char** argv) {
  jaguar::keepFreedMemory();  // pipeline/allocator.hpp: SIFT's buffers are reused, not faulted in again
  CLI::App app{
      "jaguar-server: answers POST /v1/recognize (a JPEG, PNG or WebP body, or a form with one) with the "
      "reference it shows, its corners and size; GET /v1/images, /v1/images/{id}, /healthz, /metrics; with "
      "a token, POST /v1/images (multipart: image, id, name, metadata), PATCH and DELETE /v1/images/{id} "
      "update the index.\n"
      "Device: JAGUAR_VK_DEVICE (index or name); validation: JAGUAR_VK_VALIDATION=1."};
  app.set_version_flag("--version", "jaguar-server " JAGUAR_VERSION);
  std::string index_path, backend = "auto";
  ServerOptions o;
  bool allow_other = false;
  app.add_option("--index", index_path, "index file (jaguar-index build)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--host", o.host, "address to listen on")->capture_default_str();
  app.add_option("--port", o.port, "port (0: any free one)")
      ->capture_default_str()
      ->check(CLI::Range(0, 65535));
  app.add_option("--backend", backend, "vulkan, cpu, or auto (vulkan when a device exists)")
      ->capture_default_str()
      ->check(CLI::IsMember({"vulkan", "cpu", "auto"}));
  app.add_option("--pipelines", o.pipelines, "recognitions at once (0: one per core)")
      ->capture_default_str()
      ->check(CLI::Range(0, 64));
  app.add_option("--queue", o.queue, "requests waiting for a pipeline before 503")->capture_default_str();
  app.add_option("--queue-timeout", o.queue_timeout_s, "seconds a request may wait for a pipeline before 503")
      ->capture_default_str()
      ->check(CLI::Range(1, 3600));
  app.add_option("--max-pixels", o.max_pixels, "largest image (width x height) accepted")
      ->capture_default_str();
  app.add_option("--max-body-bytes", o.max_body_bytes, "largest request body")->capture_default_str();
  app.add_option("--read-timeout", o.read_timeout_s,
                 "seconds a client may take to send a request's headers, and again its body (then 408)")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--idle-timeout", o.idle_timeout_s, "seconds a keep-alive connection waits for its next request")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  app.add_option("--max-connections", o.max_connections,
                 "connections open at once (one more is answered 503); idle ones hold no thread")
      ->capture_default_str()
      ->check(CLI::Range(1, 1 << 20));
  app.add_option("--shutdown-grace", o.shutdown_grace_s,
                 "on SIGTERM/SIGINT, seconds the requests in flight get before connections are closed")
      ->capture_default_str()
      ->check(CLI::Range(0, 3600));
  app.add_option("--cors-origin", o.cors_origins,
                 "an origin whose web pages may call the API (CORS, with preflight), e.g. "
                 "https://app.example.com; repeat it (or separate them by commas) for more, * for any")
      ->delimiter(',');
  app.add_option("--demo-image", o.demo_image_path,
                 "a JPEG or PNG the demo page at / offers as a sample frame (GET /demo/sample.jpg)")
      ->check(CLI::ExistingFile);
  app.add_option("--min-rating", o.min_rating,
                 "refuse adds whose image rates below this, 0-100 (jaguar-index rate; 0: accept every image)")
      ->capture_default_str()
      ->check(CLI::Range(0, 100));
  app.add_option("--watch-index", o.watch_index_s,
                 "seconds between checks whether another file replaced the index (jaguar-index add, the "
                 "writer of replicas); a new file is mapped again, as on SIGHUP. 0: only on SIGHUP")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  app.add_option("--tls-cert", o.tls_cert_file,
                 "serve HTTPS with this PEM certificate chain (the server's certificate first; e.g. Let's "
                 "Encrypt's fullchain.pem); needs --tls-key. SIGHUP reads both again (renewals)")
      ->check(CLI::ExistingFile);
  app.add_option("--tls-key", o.tls_key_file, "the unencrypted PEM private key of --tls-cert")
      ->check(CLI::ExistingFile);
  app.add_flag("--allow-other-extractor", allow_other,
               "accept the other SIFT implementation than the index was built with");
  std::string mode = modeName(o.recognize.shortlist.mode);
  app.add_option(
         "--mode", mode,
         "shortlist of every request (a request's ?mode= overrides): voting (descriptor-level voting "
         "in the index's vocabulary; the paper's shortlist where the index has none) or paper (Fisher "
         "vectors)")
      ->capture_default_str()
      ->check(CLI::IsMember({"voting", "paper"}));
  app.add_option("--k", o.recognize.shortlist.k, "candidates verified per request (?k= overrides)")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  cli::addRecognizeOptions(app, o.recognize);
  std::string log_level = "info";
  app.add_option("--log-level", log_level, "error, warn, or info (info: one line per request)")
      ->capture_default_str()
      ->check(CLI::IsMember({"error", "warn", "info"}));
  std::string pipeline_cache;
  app.add_option("--pipeline-cache", pipeline_cache,
                 "file the compiled device kernels persist in across restarts (written once warm; one "
                 "written for another device or driver, or corrupt, is ignored with a warning). Default: "
                 "pipelines-<device>.bin in $JAGUAR_PIPELINE_CACHE, else $XDG_CACHE_HOME/jaguar or "
                 "~/.cache/jaguar; JAGUAR_PIPELINE_CACHE=off keeps none");
  bool no_warm_up = false;
  app.add_flag("--no-warm-up", no_warm_up,
               "report ready at once and make kernels on first use (the first frame of each kind then "
               "waits for them; for tests and debugging)");
  std::string log_format = "text";
  app.add_option("--log-format", log_format,
                 "text (a UTC timestamp and a sentence per line) or json (one object per line: time, level, "
                 "event, message and the event's fields)")
      ->capture_default_str()
      ->check(CLI::IsMember({"text", "json"}));
  std::string token_file;
  app.add_option(
         "--token-file", token_file,
         "file whose first line is the bearer token for POST, PATCH and DELETE under /v1/images (or set "
         "JAGUAR_ADMIN_TOKEN); without either, updates are refused")
      ->check(CLI::ExistingFile);
  // Every flag from a config file too (TOML or INI, `port = 9000`; a key no flag has is an
  // error, not a silent no-op), and from the environment: --max-connections is
  // JAGUAR_MAX_CONNECTIONS (--pipeline-cache is JAGUAR_PIPELINE_CACHE_FILE: JAGUAR_PIPELINE_CACHE
  // names the folder of the default). The command line wins, then the environment, then the
  // file: a unit's Environment= line overrides the shared config, as deployments expect.
  app.set_config("--config", "", "read options from this file (TOML or INI: one `name = value` per line)");
  app.allow_config_extras(CLI::config_extras_mode::error);
  std::vector<std::string> args(argv, argv + argc);
  for (CLI::Option* option : app.get_options()) {
    const std::vector<std::string>& names = option->get_lnames();
    if (names.empty() || names[0] == "help" || names[0] == "version" || names[0] == "config") continue;
    std::string env = "JAGUAR_";
    for (char c : names[0]) env.push_back(c == '-' ? '_' : char(std::toupper(uint8_t(c))));
    if (names[0] == "pipeline-cache") env += "_FILE";
    option->envname(env);  // named in --help
    // CLI11 reads the environment only for what the file left unset: a variable goes in as
    // the flag itself instead, unless the command line gives it.
    const char* value = std::getenv(env.c_str());
    const std::string flag = "--" + names[0];
    const bool given = std::any_of(args.begin() + 1, args.end(), [&](const std::string& a) {
      return a == flag || a.rfind(flag + "=", 0) == 0;
    });
    if (value && !given) args.insert(args.begin() + 1, flag + "=" + value);
  }
  std::vector<char*> arg_pointers;
  for (std::string& a : args) arg_pointers.push_back(a.data());
  try {
    app.parse(int(arg_pointers.size()), arg_pointers.data());
  } catch (const CLI::ConfigError& e) {
    // CLI11 says "INI was not able to parse NAME" for a key no flag has, TOML files too.
    const std::string what = e.what(), lead = "INI was not able to parse ";
    if (what.rfind(lead, 0) != 0) return app.exit(e);
    std::string key = what.substr(lead.size());
    const std::string section = ".++";  // CLI11's mark of a [section] header
    if (key.size() > section.size() && key.compare(key.size() - section.size(), section.size(), section) == 0)
      key = "[" + key.substr(0, key.size() - section.size()) + "]";
    std::fprintf(stderr,
                 "jaguar-server: the config file has a key no option has: %s (keys are the options' long "
                 "names without the dashes, e.g. max-connections = 256, outside any [section]; "
                 "jaguar-server --help lists them)\n",
                 key.c_str());
    return e.get_exit_code();
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  }
  o.log_requests = log_level == "info";
  for (std::string& origin : o.cors_origins) {  // "a, b": the space is not the origin's
    origin.erase(0, origin.find_first_not_of(" \t"));
    origin.erase(origin.find_last_not_of(" \t") + 1);
  }
  std::erase(o.cors_origins, std::string());
  log::configure(log_format == "json" ? log::Format::Json : log::Format::Text,
                 log_level == "error"  ? log::Level::Error
                 : log_level == "warn" ? log::Level::Warn
                                       : log::Level::Info);
  o.recognize.shortlist.mode = parseMode(mode);
  o.warm_up = !no_warm_up;

  try {
    cli::finishRecognizeOptions(o.recognize);
    o.check();  // before the index and the device: a wrong flag is reported at once
    o.admin_token = adminToken(token_file);
    auto index = std::make_shared<const IndexFile>(IndexFile::open(index_path));
    if (!index->journalProblem().empty())
      log::write(log::Level::Warn, "journal", index->journalProblem(), {{"index", index_path}});
    if (index->lacksSignatures())
      log::write(log::Level::Warn, "index",
                 "the index has no signatures for its votes (an older version wrote it): they check the "
                 "descriptors, slower and less accurate on small frames; jaguar-index compact " +
                     index_path + " adds them",
                 {{"index", index_path}});
    std::unique_ptr<Context> context;
    if (backend != "cpu") {
      try {
        ContextOptions context_options = ContextOptions::fromEnvironment();
        if (!pipeline_cache.empty()) context_options.pipeline_cache_file = pipeline_cache;
        context = std::make_unique<Context>(context_options);
      } catch (const std::exception& e) {
        if (backend == "vulkan") throw;
        log::write(log::Level::Warn, "no_device",
                   std::string("no Vulkan device (") + e.what() + "); using the CPU backend",
                   {{"reason", e.what()}});
      }
    }
    // auto: the extractor the index was built with decides only whether mixing is needed.
    const ExtractorPolicy policy =
        allow_other || backend == "auto" ? ExtractorPolicy::AllowOther : ExtractorPolicy::RequireSame;
    const size_t references = index->size(), journalled = index->journalReferences();
    if (o.recognize.shortlist.mode == RecognitionMode::Voting && !index->vocabulary())
      log::write(log::Level::Warn, "no_vocabulary",
                 index_path +
                     " has no vocabulary, so requests get the paper's Fisher-vector shortlist (weaker in "
                     "clutter); add one with: jaguar-index vocab " +
                     index_path,
                 {{"index", index_path}});
    RecognitionServer server(std::move(index), context.get(), policy, o);
    server.start();
    const std::string device = context ? context->device().name : "cpu";
    // An IPv6 address is bracketed in a URL.
    const std::string url_host = o.host.find(':') != std::string::npos ? "[" + o.host + "]" : o.host;
    log::write(log::Level::Notice, "listening",
               std::to_string(references) + " references" +
                   (journalled ? " (" + std::to_string(journalled) + " added online)" : std::string()) +
                   " from " + index_path + ", backend " + device + ", shortlist " +
                   modeName(o.recognize.shortlist.mode) + ", k " + std::to_string(o.recognize.shortlist.k) +
                   ", updates " + (o.admin_token.empty() ? "off" : "on (bearer token)") + "; listening on " +
                   server.scheme() + "://" + url_host + ":" + std::to_string(server.port()) +
                   (o.warm_up ? "; warming up (GET /readyz answers 200 once ready)" : ""),
               {{"references", references},
                {"index", index_path},
                {"backend", device},
                {"host", o.host},
                {"port", server.port()},
                {"tls", !o.tls_cert_file.empty()},
                {"version", JAGUAR_VERSION}});
    std::signal(SIGINT, onSignal);
    std::signal(SIGTERM, onSignal);
    std::signal(SIGHUP, onHangup);  // another process rewrote the index, or a certificate was renewed
    while (!g_stop) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      if (g_reload) {
        g_reload = 0;
        try {
          server.reload();
        } catch (const std::exception& e) {
          log::write(log::Level::Error, "reload_failed",
                     std::string("reload failed; serving the index as before: ") + e.what(),
                     {{"reason", e.what()}});
        }
        try {
          if (!o.tls_cert_file.empty()) {
            server.reloadTls();
            log::write(log::Level::Info, "tls_reloaded",
                       "read the TLS certificate " + o.tls_cert_file + " again", {{"cert", o.tls_cert_file}});
          }
        } catch (const std::exception& e) {
          log::write(
              log::Level::Error, "tls_reload_failed",
              std::string("TLS reload failed; new connections get the certificate as before: ") + e.what(),
              {{"reason", e.what()}});
        }
      }
    }
    log::write(log::Level::Info, "stopping", "stopping (finishing requests in flight)");
    server.stop();
    return 0;
  } catch (const std::exception& e) {
    log::write(log::Level::Error, "fatal", e.what());
    return 1;
  }
}
