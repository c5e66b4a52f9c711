// jaguar-client: the reference AR client's command line. `recognize` prepares frames as the
// phone does (downscale, JPEG to a byte budget) and asks a jaguar-server over one keep-alive
// connection, with timeout and retry.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <thread>

#include "tools/client/preprocess.hpp"
#include "tools/client/simulator.hpp"
#include "tools/common/labelled_queries.hpp"
#include "tools/common/tool_common.hpp"

// After Eigen and OpenCV: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

using namespace jaguar;
using nlohmann::json;

int main(int argc, char** argv) {
  CLI::App app{
      "jaguar-client: the reference AR client: recognition requests as a phone sends them, and a "
      "simulated AR session measuring the geometry adapter"};
  app.set_version_flag("--version", "jaguar-client " JAGUAR_VERSION);
  app.require_subcommand(1);
  CLI::App* rec = app.add_subcommand(
      "recognize",
      "downscale and JPEG-encode each image as the phone does, send it to a jaguar-server, print the "
      "answer and the timings");
  std::string server = "http://127.0.0.1:8080", resolution = "300x400";
  std::vector<std::string> images;
  client::PreprocessOptions pre;
  int k = 1, timeout_s = 10, retries = 2;
  bool as_json = false;
  std::string ca_cert;
  rec->add_option("--server", server, "the server's URL (https:// for a server with --tls-cert)")
      ->capture_default_str();
  rec->add_option("--ca-cert", ca_cert,
                  "with an https:// --server: trust the certificates this PEM file holds (e.g. a self-signed "
                  "server certificate) instead of the system's certificate authorities")
      ->check(CLI::ExistingFile);
  rec->add_option("images", images, "camera frames (any format OpenCV reads)")
      ->required()
      ->check(CLI::ExistingFile);
  rec->add_option("--resolution", resolution, "target pixel count, WIDTHxHEIGHT (aspect kept)")
      ->capture_default_str();
  rec->add_option("--max-bytes", pre.max_bytes, "JPEG byte budget")->capture_default_str();
  rec->add_flag("--grayscale", pre.grayscale, "send a greyscale JPEG");
  rec->add_option("--k", k, "candidates the server verifies")->capture_default_str();
  std::string objects = "1";
  rec->add_option("--objects", objects, "objects to find in each frame: 1, a count up to 16, or all")
      ->capture_default_str();
  rec->add_option("--timeout", timeout_s, "seconds to wait for an answer")->capture_default_str();
  rec->add_option("--retries", retries, "retries after a failed connection or a 503")->capture_default_str();
  rec->add_flag(
      "--json-lines", as_json,
      "one JSON object per image on stdout, a line each (the server's answer plus the client's timings)");
  CLI::App* sim = app.add_subcommand(
      "simulate",
      "a simulated AR session with known truth: physical-size error and per-phase pose errors "
      "(the paper's Table 3)");
  client::SimulationOptions so;
  std::string sim_json;
  sim->add_option("--sessions", so.sessions, "independent sessions")->capture_default_str();
  sim->add_option("--frames", so.frames, "frames per session (three phases)")->capture_default_str();
  sim->add_option("--corner-noise", so.corner_noise_px, "server corner noise, px")->capture_default_str();
  sim->add_option("--cloud-noise", so.cloud_noise_m, "point cloud noise, m")->capture_default_str();
  sim->add_option("--outliers", so.outlier_fraction, "fraction of outlier cloud points")
      ->capture_default_str();
  sim->add_option("--drift-m", so.drift_m, "tracking drift per frame, m")->capture_default_str();
  sim->add_option("--drift-deg", so.drift_deg, "tracking drift per frame, degrees")->capture_default_str();
  sim->add_option("--seed", so.seed, "seed")->capture_default_str();
  sim->add_option("--json", sim_json, "also write the report as JSON");
  CLI11_PARSE(app, argc, argv);

  if (*sim)
    return tools::runMain("jaguar-client", [&] {
      const client::SimulationReport r = client::simulate(so);
      std::printf(
          "jaguar-client simulate: %d sessions x %d frames, poster %.1f x %.1f cm, corners +-%.1f px, cloud "
          "+-%.0f mm with %.0f%% outliers, drift %.2f mm and %.3f deg per frame\n",
          so.sessions, so.frames, so.poster_width_m * 100, so.poster_height_m * 100, so.corner_noise_px,
          so.cloud_noise_m * 1000, so.outlier_fraction * 100, so.drift_m * 1000, so.drift_deg);
      std::printf("physical size error: %.2f%% (paper: 2.4%%); sessions without a pose: %d\n",
                  r.size_error_pct, r.rejected);
      std::vector<std::vector<std::string>> t = {
          {"phase", "translation cm (mean +- std)", "rotation deg (mean +- std)"}};
      for (const auto& p : r.phases)
        t.push_back({p.phase,
                     tools::fixed(p.translation_cm_mean, 2) + " +- " + tools::fixed(p.translation_cm_std, 2),
                     tools::fixed(p.rotation_deg_mean, 2) + " +- " + tools::fixed(p.rotation_deg_std, 2)});
      tools::printTable(t);
      if (!sim_json.empty()) {
        json j = {{"size_error_pct", r.size_error_pct},
                  {"sessions", r.sessions},
                  {"rejected", r.rejected},
                  {"phases", json::array()}};
        for (const auto& p : r.phases)
          j["phases"].push_back({{"phase", p.phase},
                                 {"translation_cm_mean", p.translation_cm_mean},
                                 {"translation_cm_std", p.translation_cm_std},
                                 {"rotation_deg_mean", p.rotation_deg_mean},
                                 {"rotation_deg_std", p.rotation_deg_std}});
        std::ofstream f(sim_json);
        f << j.dump(2) << "\n";
        if (!f) throw std::runtime_error("cannot write " + sim_json);
      }
      return r.rejected == r.sessions ? 1 : 0;
    });

  return tools::runMain("jaguar-client", [&] {
    const tools::Resolution r = tools::parseResolutions(resolution).at(0);
    pre.width = r.width;
    pre.height = r.height;
    httplib::Client c(server);
    if (!c.is_valid()) throw std::invalid_argument("not a server URL: " + server);
    if (!ca_cert.empty()) {
      if (server.rfind("https://", 0) != 0)
        throw std::invalid_argument("--ca-cert is for an https:// --server, not " + server);
      c.set_ca_cert_path(ca_cert.c_str());
    }
    c.set_keep_alive(true);
    c.set_tcp_nodelay(true);
    c.set_connection_timeout(timeout_s, 0);
    c.set_read_timeout(timeout_s, 0);
    int failures = 0;
    for (const std::string& path : images) {
      const cv::Mat frame = cv::imread(path, cv::IMREAD_COLOR);
      if (frame.empty()) throw std::invalid_argument("cannot decode " + path);
      const client::Preprocessed p = client::preprocess(frame, pre);
      const std::string body(p.jpeg.begin(), p.jpeg.end());
      httplib::Result res{nullptr, httplib::Error::Unknown};
      double round_trip = 0;
      for (int attempt = 0; attempt <= retries; ++attempt) {
        const auto t0 = std::chrono::steady_clock::now();
        res = c.Post("/v1/recognize?k=" + std::to_string(k) + (objects == "1" ? "" : "&objects=" + objects),
                     body, "image/jpeg");
        round_trip = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        if (res && res->status != 503) break;
        const int wait = res ? std::max(1, std::atoi(res->get_header_value("Retry-After").c_str())) : 1;
        if (attempt < retries) std::this_thread::sleep_for(std::chrono::seconds(std::min(wait, 5)));
      }
      if (!res) {
        const std::string why =
            res.error() == httplib::Error::SSLServerVerification
                ? "its TLS certificate is not trusted; for a self-signed one give --ca-cert FILE"
            : res.error() == httplib::Error::SSLConnection ? "no TLS handshake: is it an https:// server?"
                                                           : httplib::to_string(res.error());
        std::fprintf(stderr, "jaguar-client: %s: no answer from %s (%s)\n", path.c_str(), server.c_str(),
                     why.c_str());
        ++failures;
        continue;
      }
      json j = json::parse(res->body, nullptr, false);
      if (res->status != 200 || j.is_discarded()) {
        std::fprintf(stderr, "jaguar-client: %s: HTTP %d: %s\n", path.c_str(), res->status,
                     res->body.c_str());
        ++failures;
        continue;
      }
      j["client"] = {{"image", path},
                     {"size", {p.size.width, p.size.height}},
                     {"jpeg_bytes", p.jpeg.size()},
                     {"jpeg_quality", p.quality},
                     {"preprocess_ms", p.ms},
                     {"round_trip_ms", round_trip}};
      if (as_json) {
        std::printf("%s\n", j.dump().c_str());
        continue;
      }
      std::printf("%s: ", path.c_str());
      if (j["match"].is_null()) {
        std::printf("no match\n");
      } else {
        const json& m = j["match"];
        std::printf("%s (%s), %d inliers, corners", m["id"].get<std::string>().c_str(),
                    m["name"].get<std::string>().c_str(), m["inliers"].get<int>());
        for (const json& corner : m["corners"])
          std::printf(" (%.1f, %.1f)", corner[0].get<double>(), corner[1].get<double>());
        std::printf(", size %dx%d\n", m["size"][0].get<int>(), m["size"][1].get<int>());
        if (j.contains("objects"))
          for (size_t o = 1; o < j["objects"].size(); ++o)
            std::printf("  and %s (%s), %d inliers\n", j["objects"][o]["id"].get<std::string>().c_str(),
                        j["objects"][o]["name"].get<std::string>().c_str(),
                        j["objects"][o]["inliers"].get<int>());
      }
      std::printf("  client: %dx%d JPEG %zu bytes (quality %d), preprocess %.1f ms, round trip %.1f ms\n",
                  p.size.width, p.size.height, p.jpeg.size(), p.quality, p.ms, round_trip);
      std::printf("  server ms:");
      for (const auto& [stage, ms] : j["timings_ms"].items())
        std::printf(" %s %.1f", stage.c_str(), ms.get<double>());
      std::printf("\n");
    }
    return failures == 0 ? 0 : 1;
  });
}
