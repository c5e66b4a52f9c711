#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <optional>
#include <set>
#include <thread>

#include "host/server.hpp"
#include "index_builder/builder.hpp"
#include "tests/support/generated_index.hpp"
#include "tests/support/openapi_check.hpp"
#include "tests/support/raw_connection.hpp"
#include "tests/support/vulkan_test.hpp"
#include "tools/synth/synthetic_image.hpp"

// After Eigen: httplib.h pulls in <resolv.h>, whose _res macro breaks Eigen's headers.
#include <httplib.h>

namespace jaguar {
namespace {

using nlohmann::json;

synth::TextureOptions cover(uint64_t seed) { return test::coverTexture(seed); }

constexpr int kCovers = 6;
constexpr uint64_t kFirstSeed = 800;

// A photo-like JPEG of cover `seed` and the homography that made it.
std::pair<std::string, cv::Matx33d> photo(uint64_t seed, uint64_t warp_seed) {
  synth::WarpOptions warp;
  warp.min_scale = 0.7;
  warp.max_scale = 1.3;
  warp.seed = warp_seed;
  const synth::WarpedPair pair = synth::makeWarpedPair(cover(seed), warp, {});
  std::vector<uint8_t> jpeg;
  cv::imencode(".jpg", pair.query, jpeg, {cv::IMWRITE_JPEG_QUALITY, 90});
  return {std::string(jpeg.begin(), jpeg.end()), pair.H};
}

// A generated cover as a PNG (a reference image to add).
std::string coverPng(uint64_t seed) {
  std::vector<uint8_t> png;
  cv::imencode(".png", synth::makeTexturedImage(cover(seed)), png);
  return std::string(png.begin(), png.end());
}

constexpr const char* kToken = "test-token-0123456789";

// The real server (CPU backend) on an ephemeral loopback port, over a generated index.
class ServerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir = std::filesystem::temp_directory_path() / ("jaguar_server_" + std::to_string(::getpid()));
    index = std::make_shared<const IndexFile>(test::writeGeneratedIndex(dir, kCovers, kFirstSeed, cover));
  }
  static void TearDownTestSuite() {
    index.reset();
    std::filesystem::remove_all(dir);
  }
  void start(ServerOptions o = {}) {
    o.port = 0;
    o.log_requests = false;
    if (o.pipelines == 0) o.pipelines = 2;
    server = std::make_unique<RecognitionServer>(served ? served : index, nullptr,
                                                 ExtractorPolicy::RequireSame, o);
    server->start();
    ASSERT_TRUE(server->waitUntilReady());
  }
  httplib::Client client() const {
    httplib::Client c("127.0.0.1", server->port());
    // Generous: these tests are about answers, not speed, and a busy machine is slow.
    c.set_connection_timeout(60, 0);
    c.set_read_timeout(300, 0);
    c.set_write_timeout(60, 0);
    return c;
  }
  static httplib::Result post(httplib::Client& c, const std::string& body, const char* type = "image/jpeg") {
    return c.Post("/v1/recognize", body, type);
  }

  static inline std::filesystem::path dir;
  static inline std::shared_ptr<const IndexFile> index;
  std::shared_ptr<const IndexFile> served;  // when set, served instead of `index`
  std::unique_ptr<RecognitionServer> server;
};

// The server on the device: not ready (503 with the reason, recognitions refused) until its
// warm-up has made and run every kernel; then ready, and frames of many sizes make none.
class VulkanServerTest : public test::VulkanTest {
 protected:
  static void SetUpTestSuite() {
    dir = std::filesystem::temp_directory_path() / ("jaguar_vulkan_server_" + std::to_string(::getpid()));
    index = std::make_shared<const IndexFile>(test::writeGeneratedIndex(dir, kCovers, kFirstSeed, cover));
  }
  static void TearDownTestSuite() {
    index.reset();
    std::filesystem::remove_all(dir);
  }
  static inline std::filesystem::path dir;
  static inline std::shared_ptr<const IndexFile> index;
};

// A counter's value in the metrics page.
double metric(const std::string& page, const std::string& name) {
  const size_t at = page.find("\n" + name + " ");
  return at == std::string::npos ? -1 : std::atof(page.c_str() + at + name.size() + 2);
}

TEST_F(VulkanServerTest, ReadyOnlyOnceWarmAndThenNoFrameSizeMakesAKernel) {
  ServerOptions o;
  o.port = 0;
  o.log_requests = false;
  o.pipelines = 2;
  o.recognize.max_frame_pixels = 400 * 300;
  RecognitionServer server(index, &context(), ExtractorPolicy::AllowOther, o);
  server.start();
  httplib::Client c("127.0.0.1", server.port());
  c.set_read_timeout(120, 0);
  // The warm-up makes some 60 kernels: the first answers come long before it ends.
  const auto early = c.Get("/readyz");
  ASSERT_TRUE(early);
  EXPECT_EQ(early->status, 503);
  const json reason = json::parse(early->body);
  EXPECT_EQ(reason["status"], "warming_up");
  EXPECT_FALSE(reason["reason"].get<std::string>().empty());
  const std::string jpeg = photo(kFirstSeed, 40).first;
  const auto refused = c.Post("/v1/recognize", jpeg, "image/jpeg");
  ASSERT_TRUE(refused);
  if (!server.ready()) {
    EXPECT_EQ(refused->status, 503);
    EXPECT_EQ(refused->get_header_value("X-Error-Kind"), "warming_up");
    EXPECT_EQ(refused->get_header_value("Retry-After"), "1");
  }
  const auto health = c.Get("/healthz");  // liveness all along
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);

  ASSERT_TRUE(server.waitUntilReady());
  const auto ready = c.Get("/readyz");
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->status, 200);
  const auto metrics = c.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_EQ(metric(metrics->body, "jaguar_ready"), 1);
  const double kernels = metric(metrics->body, "jaguar_device_pipelines_created_total");
  EXPECT_EQ(kernels, double(context().pipelinesCreated()));
  EXPECT_EQ(json::parse(ready->body)["pipelines_created"].get<double>(), kernels);
  const std::vector<cv::Size> sizes = {{240, 320}, {320, 240}, {200, 356}, {356, 200},
                                       {277, 277}, {301, 401}, {640, 480}};
  for (size_t i = 0; i < sizes.size(); ++i) {
    const int cover_index = int(i % kCovers);
    std::vector<uint8_t> bytes;
    {
      const std::string original = photo(kFirstSeed + uint64_t(cover_index), 60 + i).first;
      const cv::Mat decoded = cv::imdecode(
          cv::Mat(1, int(original.size()), CV_8U, const_cast<char*>(original.data())), cv::IMREAD_COLOR);
      cv::Matx33d to_frame;
      cv::imencode(".jpg", test::fitIntoFrame(decoded, sizes[i], to_frame), bytes,
                   {cv::IMWRITE_JPEG_QUALITY, 90});
    }
    const auto res = c.Post("/v1/recognize", std::string(bytes.begin(), bytes.end()), "image/jpeg");
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 200) << res->body;
    const json j = json::parse(res->body);
    ASSERT_FALSE(j["match"].is_null()) << sizes[i] << ": " << res->body;
    EXPECT_EQ(j["match"]["id"], "cover" + std::to_string(cover_index)) << sizes[i];
  }
  const auto after = c.Get("/metrics");
  ASSERT_TRUE(after);
  EXPECT_EQ(metric(after->body, "jaguar_device_pipelines_created_total"), kernels);
  EXPECT_EQ(double(context().pipelinesCreated()), kernels);
  server.stop();
}

TEST_F(ServerTest, RecognisesPhotosWithCornersWithinThreePixels) {
  start();
  httplib::Client c = client();
  for (int i = 0; i < kCovers; ++i) {
    const auto [jpeg, H] = photo(kFirstSeed + uint64_t(i), 40 + uint64_t(i));
    const auto res = post(c, jpeg);
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 200) << res->body;
    const json j = json::parse(res->body);
    ASSERT_FALSE(j["match"].is_null()) << res->body;
    EXPECT_EQ(j["match"]["id"], "cover" + std::to_string(i));
    EXPECT_EQ(j["match"]["size"], json({240, 320}));
    const cv::Point2d truth[4] = {{-0.5, -0.5}, {239.5, -0.5}, {239.5, 319.5}, {-0.5, 319.5}};
    for (int k = 0; k < 4; ++k) {
      const cv::Point2d want = synth::applyHomography(H, truth[k]);
      const double x = j["match"]["corners"][k][0], y = j["match"]["corners"][k][1];
      EXPECT_LT(std::hypot(x - want.x, y - want.y), 3.0) << "cover " << i << ", corner " << k;
    }
    EXPECT_GT(j["timings_ms"]["total"].get<double>(), 0.0);
    EXPECT_TRUE(j["timings_ms"].contains("sift"));
    EXPECT_EQ(j["mode"], "voting");
    EXPECT_EQ(j["scale"].get<double>(), 1.0);  // found at once, not by the downscaled retry
    EXPECT_EQ(j["equalised"], false);
    EXPECT_GT(j["candidates"][0]["score"].get<double>(), 0.0);
  }
  // ?mode=paper: the Fisher-vector shortlist, the same answer.
  const auto paper = c.Post("/v1/recognize?mode=paper&k=2", photo(kFirstSeed, 40).first, "image/jpeg");
  ASSERT_TRUE(paper);
  ASSERT_EQ(paper->status, 200) << paper->body;
  const json p = json::parse(paper->body);
  EXPECT_EQ(p["mode"], "paper");
  EXPECT_EQ(p["match"]["id"], "cover0");
  EXPECT_EQ(p["candidates"].size(), 2u);
  const auto bad_mode = c.Post("/v1/recognize?mode=fast", photo(kFirstSeed, 40).first, "image/jpeg");
  ASSERT_TRUE(bad_mode);
  EXPECT_EQ(bad_mode->status, 400);
  // Not in the index: no match, not an error.
  const auto res = post(c, photo(999, 1).first);
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_TRUE(json::parse(res->body)["match"].is_null()) << res->body;
}

// A JPEG of covers `seeds` side by side in one frame, and their homographies.
std::pair<std::string, std::vector<cv::Matx33d>> shelf(const std::vector<uint64_t>& seeds) {
  std::vector<cv::Mat> covers;
  for (uint64_t s : seeds) covers.push_back(synth::makeTexturedImage(cover(s)));
  const synth::ComposedFrame frame = synth::composeFrame(covers, {}, {}, 3);
  std::vector<uint8_t> jpeg;
  cv::imencode(".jpg", frame.image, jpeg, {cv::IMWRITE_JPEG_QUALITY, 90});
  return {std::string(jpeg.begin(), jpeg.end()), frame.H};
}

// ?objects=all: every cover of a shelf in `objects`, the match first, each where it lies;
// without it the answer has no objects; a bad value is 400.
TEST_F(ServerTest, ObjectsAllAnswersEveryCoverInTheFrame) {
  start();
  httplib::Client c = client();
  const std::vector<uint64_t> seeds = {kFirstSeed + 2, kFirstSeed + 5};
  const auto [jpeg, H] = shelf(seeds);
  const auto res = c.Post("/v1/recognize?objects=all", jpeg, "image/jpeg");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const json j = json::parse(res->body);
  ASSERT_EQ(j["objects"].size(), seeds.size()) << res->body;
  EXPECT_EQ(j["objects"][0], j["match"]);
  std::set<std::string> ids;
  for (const json& o : j["objects"]) {
    const std::string id = o["id"];
    ids.insert(id);
    const size_t i = id == "cover2" ? 0 : id == "cover5" ? 1 : 2;
    ASSERT_LT(i, seeds.size()) << id << " is not in the frame";
    const cv::Point2d want = synth::applyHomography(H[i], {-0.5, -0.5});
    EXPECT_LT(
        std::hypot(o["corners"][0][0].get<double>() - want.x, o["corners"][0][1].get<double>() - want.y), 4.0)
        << id;
  }
  EXPECT_EQ(ids.size(), seeds.size());
  const auto one = post(c, jpeg);
  ASSERT_TRUE(one);
  EXPECT_FALSE(json::parse(one->body).contains("objects"));
  for (const char* bad : {"none", "0", "17", "2x"}) {
    const auto r = c.Post(std::string("/v1/recognize?objects=") + bad, jpeg, "image/jpeg");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << bad;
    EXPECT_NE(r->body.find("objects must be all or a count"), std::string::npos) << r->body;
  }
}

TEST_F(ServerTest, BadInputsGetTheirStatusAndTheServerGoesOn) {
  ServerOptions o;
  o.max_body_bytes = 256 * 1024;
  start(o);
  httplib::Client c = client();
  const std::string jpeg = photo(kFirstSeed, 3).first;
  // A JPEG whose frame header claims 60000 x 60000 pixels.
  std::string huge = jpeg;
  for (size_t i = 2; i + 9 < huge.size(); ++i)
    if (uint8_t(huge[i]) == 0xFF && uint8_t(huge[i + 1]) == 0xC0) {
      huge[i + 5] = char(0xEA), huge[i + 6] = char(0x60), huge[i + 7] = char(0xEA), huge[i + 8] = char(0x60);
      break;
    }
  const struct {
    std::string body;
    int status;
    const char* kind;
  } cases[] = {{"", 400, "empty_body"},
               {"definitely not an image", 400, "not_an_image"},
               {jpeg.substr(0, jpeg.size() / 3), 400, "truncated_image"},
               {huge, 422, "too_many_pixels"},
               {std::string(300 * 1024, 'x'), 413, "body_too_large"}};
  for (const auto& k : cases) {
    const auto res = post(c, k.body);
    ASSERT_TRUE(res) << k.kind;
    EXPECT_EQ(res->status, k.status) << k.kind << ": " << res->body;
    EXPECT_EQ(json::parse(res->body)["error"]["kind"], k.kind) << res->body;
  }
  auto res = c.Get("/v1/recognize");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 405);
  EXPECT_EQ(res->get_header_value("Allow"), "POST");
  res = c.Get("/no/such/path");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  EXPECT_EQ(json::parse(res->body)["error"]["kind"], "not_found");
  res = c.Post("/v1/recognize?k=0", jpeg, "image/jpeg");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  for (const std::string bad : {"k=abc", "k=5x", "k=", "min_inliers=1e3"}) {  // named, not "stoi"
    res = c.Post("/v1/recognize?" + bad, jpeg, "image/jpeg");
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 400) << bad;
    EXPECT_NE(json::parse(res->body)["error"]["message"].get<std::string>().find(bad + " is not an integer"),
              std::string::npos)
        << res->body;
  }
  // The body is sniffed, whatever its Content-Type says: curl --data-binary @photo.jpg sends
  // application/x-www-form-urlencoded.
  res = c.Post("/v1/recognize", std::string(20000, 'x'), "application/x-www-form-urlencoded");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(json::parse(res->body)["error"]["kind"], "not_an_image") << res->body;
  res = c.Post("/v1/recognize", jpeg, "application/x-www-form-urlencoded");
  ASSERT_TRUE(res);
  EXPECT_EQ(json::parse(res->body)["match"]["id"], "cover0") << res->body;
  // Still answering, and recognising.
  res = c.Get("/healthz");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  res = post(c, jpeg);
  ASSERT_TRUE(res);
  EXPECT_EQ(json::parse(res->body)["match"]["id"], "cover0");
}

// What a browser does: the demo page at /, a FormData upload, and CORS for other origins.
TEST_F(ServerTest, BrowsersGetThePageFormUploadsAndCors) {
  ServerOptions o;
  o.cors_origins = {"https://app.example"};
  start(o);
  httplib::Client c = client();
  auto res = c.Get("/");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(res->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_NE(res->body.find("<title>Jaguar"), std::string::npos);
  res = c.Get("/demo/sample.jpg");  // started without --demo-image
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);

  const std::string jpeg = photo(kFirstSeed + 2, 4).first;
  res = c.Post("/v1/recognize", httplib::MultipartFormDataItems{{"image", jpeg, "frame.jpg", "image/jpeg"}});
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(json::parse(res->body)["match"]["id"], "cover2");
  {  // and a WebP, as Android's camera apps may send
    const cv::Mat decoded =
        cv::imdecode(cv::Mat(1, int(jpeg.size()), CV_8U, const_cast<char*>(jpeg.data())), cv::IMREAD_COLOR);
    std::vector<uint8_t> webp;
    ASSERT_TRUE(cv::imencode(".webp", decoded, webp, {cv::IMWRITE_WEBP_QUALITY, 90}));
    res = c.Post("/v1/recognize", std::string(webp.begin(), webp.end()), "image/webp");
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 200) << res->body;
    EXPECT_EQ(json::parse(res->body)["match"]["id"], "cover2");
  }
  res = c.Post("/v1/recognize", httplib::MultipartFormDataItems{{"note", "no image here", "", ""}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(json::parse(res->body)["error"]["kind"], "bad_form");

  const httplib::Headers preflight = {{"Origin", "https://app.example"},
                                      {"Access-Control-Request-Method", "POST"},
                                      {"Access-Control-Request-Headers", "content-type"}};
  res = c.Options("/v1/recognize", preflight);
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 204);
  EXPECT_EQ(res->get_header_value("Access-Control-Allow-Origin"), "https://app.example");
  EXPECT_NE(res->get_header_value("Access-Control-Allow-Methods").find("POST"), std::string::npos);
  EXPECT_NE(res->get_header_value("Access-Control-Allow-Headers").find("Authorization"), std::string::npos);
  res = c.Options("/v1/recognize", {{"Origin", "https://elsewhere.example"}, {"Access-Control-Request-Method", "POST"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 403);
  EXPECT_EQ(json::parse(res->body)["error"]["kind"], "cors_not_allowed");
  res = c.Get("/healthz", {{"Origin", "https://app.example"}});
  ASSERT_TRUE(res);
  EXPECT_EQ(res->get_header_value("Access-Control-Allow-Origin"), "https://app.example");
  EXPECT_EQ(res->get_header_value("Vary"), "Origin");
  res = c.Get("/healthz", {{"Origin", "https://elsewhere.example"}});
  ASSERT_TRUE(res);
  EXPECT_FALSE(res->has_header("Access-Control-Allow-Origin"));
}

TEST_F(ServerTest, ReadinessIsReportedOnceWarm) {
  start();  // waits until ready
  httplib::Client c = client();
  const auto ready = c.Get("/readyz");
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->status, 200);
  EXPECT_EQ(json::parse(ready->body)["status"], "ready");
  EXPECT_EQ(json::parse(ready->body)["pipelines_created"], 0);  // the CPU backend has no kernels
  const auto health = c.Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(json::parse(health->body)["ready"], true);
  const auto wrong = c.Post("/readyz", "", "text/plain");
  ASSERT_TRUE(wrong);
  EXPECT_EQ(wrong->status, 405);
}

TEST_F(ServerTest, ListsImages) {
  start();
  httplib::Client c = client();
  auto res = c.Get("/v1/images");
  ASSERT_TRUE(res);
  json j = json::parse(res->body);
  EXPECT_EQ(j["images"].size(), size_t(kCovers));
  EXPECT_EQ(j["total"], kCovers);
  EXPECT_TRUE(j["next_offset"].is_null());
  // In pages of 3: every reference once, in order.
  std::vector<std::string> paged;
  for (json next = 0; !next.is_null();) {
    res = c.Get("/v1/images?limit=3&offset=" + std::to_string(next.get<int>()));
    ASSERT_TRUE(res);
    j = json::parse(res->body);
    ASSERT_LE(j["images"].size(), 3u);
    for (const auto& image : j["images"]) paged.push_back(image["id"]);
    next = j["next_offset"];
  }
  ASSERT_EQ(paged.size(), size_t(kCovers));
  for (int i = 0; i < kCovers; ++i) EXPECT_EQ(paged[size_t(i)], "cover" + std::to_string(i));
  for (const std::string& past :
       std::vector<std::string>{"offset=1000", "offset=" + std::to_string(kCovers + 1) + "&limit=2"}) {
    res = c.Get("/v1/images?" + past);  // past the end: an empty last page
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200) << past;
    j = json::parse(res->body);
    EXPECT_TRUE(j["images"].is_array() && j["images"].empty()) << past;
    EXPECT_TRUE(j["next_offset"].is_null()) << past;
  }
  for (const char* bad : {"/v1/images?limit=0", "/v1/images?limit=x", "/v1/images?offset=-1"}) {
    res = c.Get(bad);
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 400) << bad;
  }
  res = c.Get("/v1/images/cover2");
  ASSERT_TRUE(res);
  EXPECT_EQ(json::parse(res->body)["name"], "Cover 2");
  res = c.Get("/v1/images/nope");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
}

TEST_F(ServerTest, MetricsCountRequestsErrorsAndStageTimes) {
  start();
  httplib::Client c = client();  // one connection: each request is counted before the next
  c.set_keep_alive(true);
  ASSERT_TRUE(post(c, photo(kFirstSeed + 2, 9).first));
  ASSERT_TRUE(post(c, "not an image"));
  ASSERT_TRUE(c.Get("/v1/images/cover1"));
  const auto res = c.Get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  const std::string& m = res->body;
  for (const char* want :
       {"jaguar_requests_total{path=\"/v1/recognize\",status=\"200\"} 1\n",
        "jaguar_requests_total{path=\"/v1/recognize\",status=\"400\"} 1\n",
        "jaguar_requests_total{path=\"/v1/images/{id}\",status=\"200\"} 1\n",
        "jaguar_errors_total{kind=\"not_an_image\"} 1\n", "jaguar_stage_duration_seconds_count{stage=\"sift\"} 1\n",
        "jaguar_stage_duration_seconds_bucket{stage=\"total\",le=\"+Inf\"} 1\n",
        "jaguar_build_info{version=\"" JAGUAR_VERSION "\",backend=\"cpu\",device=\"cpu\"} 1\n",
        "# TYPE jaguar_stage_duration_seconds histogram\n", "jaguar_queue_depth 0\n", "jaguar_pipelines_busy 0\n"})
    EXPECT_NE(m.find(want), std::string::npos) << want << " missing from\n" << m;
}

TEST_F(ServerTest, ConcurrentClientsAllGetCorrectAnswers) {
  start();  // two pipelines, a queue of 16: room for every client, so no answer may be a 503
  constexpr int kClients = 16, kRequests = 20;
  std::vector<std::pair<std::string, cv::Matx33d>> photos;
  for (int i = 0; i < kCovers; ++i) photos.push_back(photo(kFirstSeed + uint64_t(i), 60 + uint64_t(i)));
  std::atomic<int> correct{0};
  std::mutex mutex;
  std::vector<std::string> problems;
  std::vector<std::thread> threads;
  for (int t = 0; t < kClients; ++t)
    threads.emplace_back([&, t] {
      httplib::Client c = client();  // one keep-alive connection per client
      c.set_keep_alive(true);
      for (int r = 0; r < kRequests; ++r) {
        const int i = (t + r) % kCovers;
        const auto res = post(c, photos[size_t(i)].first);
        std::string problem;
        if (!res)
          problem = "no answer (" + httplib::to_string(res.error()) + ")";
        else if (res->status != 200)
          problem = std::to_string(res->status) + ": " + res->body;
        else if (json::parse(res->body)["match"]["id"] != "cover" + std::to_string(i))
          problem = "wrong answer: " + res->body;
        if (problem.empty()) {
          ++correct;
        } else {
          std::lock_guard lock(mutex);
          problems.push_back("client " + std::to_string(t) + ", request " + std::to_string(r) + ": " +
                             problem);
        }
      }
    });
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(correct.load(), kClients * kRequests);
  for (size_t i = 0; i < std::min<size_t>(problems.size(), 5); ++i) ADD_FAILURE() << problems[i];
}

// With every pipeline held, a request waits in the queue; with the queue full the next one
// is answered 503 with Retry-After at once; released, the waiting one is served. No step
// depends on how fast the machine is.
TEST_F(ServerTest, AFullQueueAnswers503WithRetryAfter) {
  ServerOptions o;
  o.pipelines = 1;
  o.queue = 1;
  start(o);
  const std::string jpeg = photo(kFirstSeed + 1, 5).first;
  std::optional<RecognitionServer::Hold> hold = server->holdPipelines();
  int waited_status = 0;
  std::string waited_body;
  std::thread waiting([&] {
    httplib::Client c = client();
    const auto res = post(c, jpeg);
    waited_status = res ? res->status : -1;
    waited_body = res ? res->body : httplib::to_string(res.error());
  });
  httplib::Client c = client();
  for (;;) {  // until the request waits for a pipeline
    const auto metrics = c.Get("/metrics");
    ASSERT_TRUE(metrics);
    if (metrics->body.find("\njaguar_queue_depth 1\n") != std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const auto busy = post(c, jpeg);
  ASSERT_TRUE(busy);
  EXPECT_EQ(busy->status, 503);
  EXPECT_EQ(busy->get_header_value("Retry-After"), "1");
  EXPECT_EQ(json::parse(busy->body)["error"]["kind"], "overloaded");
  hold.reset();
  waiting.join();
  ASSERT_EQ(waited_status, 200) << waited_body;
  EXPECT_EQ(json::parse(waited_body)["match"]["id"], "cover1");
  const auto after = post(c, jpeg);  // and the pool is whole again
  ASSERT_TRUE(after);
  EXPECT_EQ(after->status, 200);
}

// A request waits in the queue at most queue_timeout_s, then it too is answered 503.
TEST_F(ServerTest, AQueuedRequestWaitsAtMostItsDeadline) {
  ServerOptions o;
  o.pipelines = 1;
  o.queue = 4;
  o.queue_timeout_s = 1;
  start(o);
  std::optional<RecognitionServer::Hold> hold = server->holdPipelines();
  httplib::Client c = client();
  const auto t = std::chrono::steady_clock::now();
  const auto res = post(c, photo(kFirstSeed + 1, 5).first);
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 503);
  EXPECT_EQ(json::parse(res->body)["error"]["kind"], "overloaded");
  EXPECT_GE(waited, 0.9);
  EXPECT_LT(waited, 10.0);
  hold.reset();
}

// A second server cannot take a port in use (the library's SO_REUSEPORT would have let it,
// and taken half the first one's connections).
TEST_F(ServerTest, ASecondServerOnTheSamePortIsRefused) {
  start();
  ServerOptions o;
  o.port = server->port();
  o.log_requests = false;
  o.pipelines = 1;
  o.warm_up = false;
  RecognitionServer second(index, nullptr, ExtractorPolicy::RequireSame, o);
  try {
    second.start();
    FAIL() << "a second server listens on port " << o.port;
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot listen on"), std::string::npos) << e.what();
  }
}

// Updates rewrite the index file: each such test serves a copy of its own.
class ServerUpdateTest : public ServerTest {
 protected:
  void SetUp() override {
    copy = dir /
           ("copy_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + ".jgx");
    std::filesystem::copy_file(index->path(), copy, std::filesystem::copy_options::overwrite_existing);
    served = std::make_shared<const IndexFile>(IndexFile::open(copy.string()));
  }
  void startWithToken(int min_rating = 0) {
    ServerOptions o;
    o.admin_token = kToken;
    o.min_rating = min_rating;
    start(o);
  }
  static httplib::Headers bearer(const std::string& token = kToken) {
    return {{"Authorization", "Bearer " + token}};
  }
  static httplib::Result add(httplib::Client& c, const std::string& id, const std::string& image,
                             const std::string& metadata = "", const httplib::Headers& headers = bearer()) {
    httplib::MultipartFormDataItems form = {
        {"image", image, "cover.png", "image/png"}, {"id", id, "", ""}, {"name", "Added " + id, "", ""}};
    if (!metadata.empty()) form.push_back({"metadata", metadata, "", "application/json"});
    return c.Post("/v1/images", headers, form);
  }
  std::filesystem::path copy;
};

TEST_F(ServerUpdateTest, WithoutTheTokenUpdatesAnswer401AndChangeNothing) {
  startWithToken();
  httplib::Client c = client();
  const auto before = std::filesystem::last_write_time(copy);
  const std::string png = coverPng(999);
  for (const httplib::Headers& h : {httplib::Headers{}, bearer("wrong-token-0123456789"),
                                    httplib::Headers{{"Authorization", std::string("Basic ") + kToken}}}) {
    auto res = add(c, "new", png, "", h);
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 401) << res->body;
    EXPECT_EQ(json::parse(res->body)["error"]["kind"], "unauthorized");
    EXPECT_EQ(res->get_header_value("WWW-Authenticate"), "Bearer");
    res = c.Delete("/v1/images/cover1", h);
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 401) << res->body;
  }
  EXPECT_EQ(std::filesystem::last_write_time(copy), before);
  EXPECT_EQ(IndexFile::open(copy.string()).size(), size_t(kCovers));
  EXPECT_EQ(server->index()->size(), size_t(kCovers));
  auto res = c.Get("/v1/images/cover1");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST_F(ServerUpdateTest, AServerWithoutATokenRefusesUpdates) {
  start();
  httplib::Client c = client();
  const auto res = add(c, "new", coverPng(999));
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 403);
  EXPECT_EQ(json::parse(res->body)["error"]["kind"], "updates_disabled");
  EXPECT_EQ(server->index()->size(), size_t(kCovers));
}

TEST_F(ServerUpdateTest, AddedReferencesAreRecognisedWithMetadataAndRemovedOnesNoLonger) {
  startWithToken();
  httplib::Client c = client();
  const std::string query = photo(999, 7).first;
  auto res = post(c, query);
  ASSERT_TRUE(res);
  ASSERT_TRUE(json::parse(res->body)["match"].is_null()) << res->body;

  // Recognitions go on, all correct, while the index changes under them.
  std::atomic<bool> done{false};
  std::atomic<int> right{0}, wrong{0};
  std::thread background([&] {
    httplib::Client b = client();
    const std::string jpeg = photo(kFirstSeed, 11).first;
    while (!done) {
      const auto r = post(b, jpeg);
      (r && r->status == 200 && json::parse(r->body)["match"]["id"] == "cover0" ? right : wrong)++;
    }
  });

  const json metadata = {{"title", "A new cover"}, {"price", 3.5}, {"tags", {"dvd", "new"}}};
  res = add(c, "new/one", coverPng(999), metadata.dump());
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 201) << res->body;
  EXPECT_EQ(res->get_header_value("Location"), "/v1/images/new/one");
  EXPECT_EQ(json::parse(res->body)["references"], kCovers + 1);
  res = post(c, query);
  ASSERT_TRUE(res);
  json j = json::parse(res->body);
  ASSERT_FALSE(j["match"].is_null()) << res->body;
  EXPECT_EQ(j["match"]["id"], "new/one");
  EXPECT_EQ(j["match"]["name"], "Added new/one");
  EXPECT_EQ(j["match"]["metadata"], metadata);
  res = c.Get("/v1/images/new/one");
  ASSERT_TRUE(res);
  EXPECT_EQ(json::parse(res->body)["metadata"], metadata);

  res = c.Delete("/v1/images/cover1", bearer());
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(json::parse(res->body)["references"], kCovers);
  res = post(c, photo(kFirstSeed + 1, 5).first);
  ASSERT_TRUE(res);
  EXPECT_TRUE(json::parse(res->body)["match"].is_null()) << res->body;
  res = c.Get("/v1/images/cover1");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  done = true;
  background.join();
  EXPECT_GT(right.load(), 0);
  EXPECT_EQ(wrong.load(), 0);

  // Durable: the file on disk holds both changes, as a restarted server would read it.
  const IndexFile reread = IndexFile::open(copy.string());
  EXPECT_EQ(reread.size(), size_t(kCovers));
  EXPECT_LT(reread.find("cover1"), 0);
  const int64_t row = reread.find("new/one");
  ASSERT_GE(row, 0);
  EXPECT_EQ(json::parse(reread.reference(size_t(row)).metadata), metadata);
  EXPECT_GT(reread.keypoints(size_t(row)).size(), 100u);
}

TEST_F(ServerUpdateTest, BadUpdatesGetTheirStatusAndChangeNothing) {
  startWithToken();
  httplib::Client c = client();
  const std::string png = coverPng(999);
  const std::string flat = [] {
    std::vector<uint8_t> b;
    cv::imencode(".png", cv::Mat(200, 200, CV_8UC3, cv::Scalar(90, 90, 90)), b);
    return std::string(b.begin(), b.end());
  }();
  const struct {
    const char* what;
    std::string id, image, metadata;
    int status;
    const char* kind;
  } cases[] = {{"an id that exists", "cover2", png, "", 409, "exists"},
               {"an empty id", "", png, "", 400, "bad_id"},
               {"a control character in the id", "a\nb", png, "", 400, "bad_id"},
               {"an id that is not UTF-8", "\xff\xfe", png, "", 400, "bad_id"},
               {"metadata that is not JSON", "x", png, "{not json", 400, "bad_metadata"},
               {"metadata over 64 KiB", "x", png, json({{"a", std::string(70000, 'a')}}).dump(), 413,
                "metadata_too_large"},
               {"bytes that are no image", "x", "not an image at all", "", 400, "not_an_image"},
               {"a flat image", "x", flat, "", 422, "no_features"}};
  for (const auto& k : cases) {
    const auto res = add(c, k.id, k.image, k.metadata);
    ASSERT_TRUE(res) << k.what;
    EXPECT_EQ(res->status, k.status) << k.what << ": " << res->body;
    EXPECT_EQ(json::parse(res->body)["error"]["kind"], k.kind) << k.what << ": " << res->body;
  }
  auto res = c.Post("/v1/images", bearer(), png, "image/png");  // not a form
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 400);
  EXPECT_EQ(json::parse(res->body)["error"]["kind"], "bad_form");
  res = c.Delete("/v1/images/nope", bearer());
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  res = c.Put("/v1/images/cover1", "x", "text/plain");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 405);
  EXPECT_EQ(res->get_header_value("Allow"), "GET, DELETE, PATCH");
  // Bytes of a path that are not UTF-8: a JSON 404, nothing internal.
  res = c.Get("/v1/images/%ff%fe");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404) << res->body;
  EXPECT_EQ(json::parse(res->body)["error"]["kind"], "not_found");
  EXPECT_FALSE(res->has_header("EXCEPTION_WHAT"));
  res = c.Get("/v1/images");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  EXPECT_EQ(json::parse(res->body)["images"].size(), size_t(kCovers));
  EXPECT_EQ(IndexFile::open(copy.string()).size(), size_t(kCovers));
  EXPECT_EQ(server->index()->size(), size_t(kCovers));
}

// Several references in one request: each group of fields after its image, answered each.
TEST_F(ServerUpdateTest, ABatchAddAnswersPerImage) {
  startWithToken();
  httplib::Client c = client();
  const httplib::MultipartFormDataItems form = {{"image", coverPng(999), "a.png", "image/png"},
                                                {"id", "batch-a", "", ""},
                                                {"name", "Batch A", "", ""},
                                                {"image", coverPng(998), "b.png", "image/png"},
                                                {"id", "batch-b", "", ""},
                                                {"metadata", R"({"shelf": 2})", "", ""},
                                                {"image", coverPng(997), "c.png", "image/png"},
                                                {"id", "cover3", "", ""},  // exists
                                                {"image", "not an image", "d.png", "image/png"},
                                                {"id", "batch-d", "", ""}};
  const auto res = c.Post("/v1/images", bearer(), form);
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const json j = json::parse(res->body);
  ASSERT_EQ(j["results"].size(), 4u);
  EXPECT_EQ(j["results"][0]["status"], 201);
  EXPECT_EQ(j["results"][0]["image"]["name"], "Batch A");
  EXPECT_EQ(j["results"][1]["status"], 201);
  EXPECT_EQ(j["results"][1]["image"]["metadata"]["shelf"], 2);
  EXPECT_EQ(j["results"][2]["status"], 409);
  EXPECT_EQ(j["results"][2]["error"]["kind"], "exists");
  EXPECT_EQ(j["results"][3]["status"], 400);
  EXPECT_EQ(j["results"][3]["error"]["kind"], "not_an_image");
  EXPECT_EQ(j["references"], kCovers + 2);
  for (const auto& [seed, id] : {std::pair{999, "batch-a"}, std::pair{998, "batch-b"}}) {
    const auto r = post(c, photo(uint64_t(seed), 7).first);
    ASSERT_TRUE(r);
    EXPECT_EQ(json::parse(r->body)["match"]["id"], id) << r->body;
  }
  const IndexFile reread = IndexFile::open(copy.string());  // one rewrite, both in it
  EXPECT_GE(reread.find("batch-a"), 0);
  EXPECT_GE(reread.find("batch-b"), 0);
  EXPECT_LT(reread.find("batch-d"), 0);
}

TEST_F(ServerUpdateTest, NamesAndMetadataChangeWithoutReextracting) {
  startWithToken();
  httplib::Client c = client();
  const json metadata = {{"shelf", "B2"}, {"price", 4.5}};
  auto res = c.Patch("/v1/images/cover1", bearer(),
                     json({{"name", "Cover one"}, {"metadata", metadata}}).dump(), "application/json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  EXPECT_EQ(json::parse(res->body)["name"], "Cover one");
  res = post(c, photo(kFirstSeed + 1, 5).first);  // recognised with the new name and metadata
  ASSERT_TRUE(res);
  json j = json::parse(res->body);
  EXPECT_EQ(j["match"]["id"], "cover1");
  EXPECT_EQ(j["match"]["name"], "Cover one");
  EXPECT_EQ(j["match"]["metadata"], metadata);
  res = c.Patch("/v1/images/cover1", bearer(), R"({"metadata": null})", "application/json");
  ASSERT_TRUE(res);
  EXPECT_TRUE(json::parse(res->body)["metadata"].is_null());
  const struct {
    const char* what;
    std::string path, body;
    httplib::Headers headers;
    int status;
  } bad[] = {{"no token", "/v1/images/cover1", R"({"name": "x"})", {}, 401},
             {"unknown id", "/v1/images/nope", R"({"name": "x"})", bearer(), 404},
             {"not JSON", "/v1/images/cover1", "name=x", bearer(), 400},
             {"an empty object", "/v1/images/cover1", "{}", bearer(), 400},
             {"another field", "/v1/images/cover1", R"({"id": "other"})", bearer(), 400},
             {"a name that is not a string", "/v1/images/cover1", R"({"name": 3})", bearer(), 400},
             {"a name that is not UTF-8", "/v1/images/cover1", "{\"name\": \"\xff\"}", bearer(), 400}};
  for (const auto& k : bad) {
    res = c.Patch(k.path, k.headers, k.body, "application/json");
    ASSERT_TRUE(res) << k.what;
    EXPECT_EQ(res->status, k.status) << k.what << ": " << res->body;
  }
  // Durable, and nothing else changed.
  const IndexFile reread = IndexFile::open(copy.string());
  EXPECT_EQ(reread.size(), size_t(kCovers));
  EXPECT_EQ(reread.reference(size_t(reread.find("cover1"))).name, "Cover one");
  EXPECT_EQ(reread.reference(size_t(reread.find("cover1"))).metadata, "");
  EXPECT_EQ(reread.keypoints(size_t(reread.find("cover1"))).size(),
            served->keypoints(size_t(served->find("cover1"))).size());
}

// Every add's answer rates the image and names the references it is too close to; with
// --min-rating an image that rates below is refused and nothing is stored.
TEST_F(ServerUpdateTest, AddsAreRatedAndLowRatingsRefusedWhereAsked) {
  startWithToken(40);
  httplib::Client c = client();
  const auto good = add(c, "fresh", coverPng(990));
  ASSERT_TRUE(good);
  ASSERT_EQ(good->status, 201) << good->body;
  const json g = json::parse(good->body);
  EXPECT_GE(g["rating"]["score"].get<int>(), 40);
  EXPECT_TRUE(g["rating"]["similar"].empty()) << good->body;
  const auto twin = add(c, "twin", coverPng(kFirstSeed + 2));  // cover2 under another id
  ASSERT_TRUE(twin);
  ASSERT_EQ(twin->status, 201) << twin->body;
  EXPECT_EQ(json::parse(twin->body)["rating"]["similar"][0]["id"], "cover2") << twin->body;
  synth::TextureOptions plain = cover(5);  // two shapes and no text: a few features only
  plain.shapes = 2;
  plain.text_lines = 0;
  plain.noise_sigma = 0;
  std::vector<uint8_t> png;
  cv::imencode(".png", synth::makeTexturedImage(plain), png);
  const auto low = add(c, "flat", std::string(png.begin(), png.end()));
  ASSERT_TRUE(low);
  EXPECT_EQ(low->status, 422) << low->body;
  EXPECT_NE(low->body.find("low_rating"), std::string::npos) << low->body;
  EXPECT_EQ(c.Get("/v1/images/flat")->status, 404);
}

TEST_F(ServerUpdateTest, ASecondWriterOfTheIndexIsRefused) {
  startWithToken();
  ServerOptions o;
  o.port = 0;
  o.log_requests = false;
  o.pipelines = 1;
  o.warm_up = false;
  o.admin_token = kToken;
  try {
    RecognitionServer second(served, nullptr, ExtractorPolicy::RequireSame, o);
    FAIL() << "a second server took updates of " << copy;
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("is being updated by jaguar-server (pid"), std::string::npos) << e.what();
  }
  // jaguar-index add/remove/vocab take the same lock.
  EXPECT_THROW(IndexLock::acquire(copy.string(), "jaguar-index"), std::runtime_error);
  // A server without updates only reads (it keeps the file it mapped): it may run beside.
  o.admin_token.clear();
  RecognitionServer reader(served, nullptr, ExtractorPolicy::RequireSame, o);
  server->stop();
  server.reset();
  EXPECT_TRUE(IndexLock::acquire(copy.string(), "jaguar-index").held());
}

// A replica follows the file another process writes: reloadIfChanged() maps a replaced file
// once; a broken replacement is reported once while the old file is served; its repair is mapped.
TEST_F(ServerUpdateTest, AReplicaMapsAReplacedFileOnceAndServesOnThroughABrokenOne) {
  ServerOptions o;
  o.watch_index_s = 0;  // checked by hand here
  start(o);
  EXPECT_FALSE(server->reloadIfChanged()) << "nothing changed";
  IndexContents fewer = served->load();
  const std::string gone = served->reference(0).id;
  removeReferences(fewer, {gone});
  writeIndex(copy.string(), fewer);  // as another process would: a new file renamed over it
  EXPECT_TRUE(server->reloadIfChanged());
  EXPECT_EQ(server->index()->size(), size_t(kCovers - 1));
  EXPECT_LT(server->index()->find(gone), 0);
  EXPECT_FALSE(server->reloadIfChanged()) << "mapped again without a change";

  // Renamed over it, as the mapped file must not change in place.
  const std::string good = copy.string() + ".good", broken = copy.string() + ".broken";
  std::filesystem::copy_file(copy, good);
  std::ofstream(broken, std::ios::binary) << "not an index";
  std::filesystem::rename(broken, copy);
  EXPECT_THROW(server->reloadIfChanged(), std::runtime_error);
  EXPECT_FALSE(server->reloadIfChanged()) << "the same broken file reported twice";
  EXPECT_EQ(server->index()->size(), size_t(kCovers - 1)) << "the old file is no longer served";
  std::filesystem::rename(good, copy);
  EXPECT_TRUE(server->reloadIfChanged());
  EXPECT_EQ(server->index()->size(), size_t(kCovers - 1));
}

// The server's answers, as they come, against its OpenAPI document (GET /openapi.json, kept in
// host/web/openapi.json): every field the document requires, of its type, and nothing else.
TEST_F(ServerUpdateTest, AnswersConformToTheOpenApiDocument) {
  startWithToken();
  httplib::Client c = client();
  auto res = c.Get("/openapi.json");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200);
  const json doc = json::parse(res->body);
  EXPECT_EQ(doc["openapi"], "3.0.3");
  EXPECT_EQ(doc["info"]["version"], JAGUAR_VERSION);
  const auto expectConforms = [&](const std::string& path, const std::string& method,
                                  const httplib::Result& r) {
    ASSERT_TRUE(r) << method << " " << path;
    EXPECT_EQ(test::answerProblem(doc, path, method, r->status, r->body), "") << r->body;
  };
  expectConforms("/v1/recognize", "post", post(c, photo(kFirstSeed, 3).first));  // a match
  expectConforms("/v1/recognize", "post", post(c, photo(999, 7).first));         // none
  expectConforms(
      "/v1/recognize", "post",
      c.Post("/v1/recognize?objects=all", shelf({kFirstSeed, kFirstSeed + 1}).first, "image/jpeg"));
  expectConforms("/v1/recognize", "post",
                 c.Post("/v1/recognize?objects=3", photo(999, 7).first, "image/jpeg"));
  expectConforms("/v1/recognize", "post", c.Post("/v1/recognize", "not an image", "image/jpeg"));  // 400
  expectConforms("/v1/recognize", "post",
                 c.Post("/v1/recognize?k=0", photo(kFirstSeed, 3).first, "image/jpeg"));
  expectConforms("/v1/images", "get", c.Get("/v1/images"));
  expectConforms("/v1/images/{id}", "get", c.Get("/v1/images/cover1"));
  expectConforms("/v1/images/{id}", "get", c.Get("/v1/images/nope"));                         // 404
  expectConforms("/v1/images", "post", add(c, "added-1", coverPng(999), R"({"price": 3})"));  // 201
  expectConforms("/v1/images", "post", add(c, "added-1", coverPng(999)));                     // 409
  expectConforms("/v1/images", "post",
                 c.Post("/v1/images", bearer(),
                        httplib::MultipartFormDataItems{{"image", coverPng(996), "a.png", "image/png"},
                                                        {"id", "added-2", "", ""},
                                                        {"image", coverPng(995), "b.png", "image/png"},
                                                        {"id", "added-1", "", ""}}));  // 200: 201 and 409
  expectConforms("/v1/images", "post", add(c, "x", coverPng(999), "", {}));            // 401
  expectConforms("/v1/images/{id}", "patch",
                 c.Patch("/v1/images/added-1", bearer(), R"({"name": "Renamed"})", "application/json"));
  expectConforms("/v1/images/{id}", "patch",
                 c.Patch("/v1/images/added-1", bearer(), "[1]", "application/json"));
  expectConforms("/v1/images/{id}", "delete", c.Delete("/v1/images/added-1", bearer()));
  expectConforms("/healthz", "get", c.Get("/healthz"));
  expectConforms("/readyz", "get", c.Get("/readyz"));
  // The check itself fails on a wrong answer.
  EXPECT_NE(test::answerProblem(doc, "/healthz", "get", 200, R"({"status": "ok"})"), "");
  EXPECT_NE(test::answerProblem(
                doc, "/healthz", "get", 200,
                R"({"status": "ok", "ready": 1, "references": 3, "backend": "cpu", "updates": false})"),
            "");
}

TEST_F(ServerTest, SlowAndStalledClientsTimeOutWhileOthersAreServed) {
  ServerOptions o;
  o.read_timeout_s = 1;
  o.idle_timeout_s = 1;
  start(o);
  test::Raw silent(server->port()), half_header(server->port()), half_body(server->port());
  ASSERT_TRUE(silent.connected() && half_header.connected() && half_body.connected());
  half_header.send("POST /v1/recognize HTTP/1.1\r\nHost: x\r\nContent-Ty");
  half_body.send(
      "POST /v1/recognize HTTP/1.1\r\nHost: x\r\nContent-Type: image/jpeg\r\n"
      "Content-Length: 50000\r\n\r\n\xFF\xD8\xFF\xE0");
  // Served meanwhile.
  httplib::Client c = client();
  const auto res = post(c, photo(kFirstSeed + 3, 2).first);
  ASSERT_TRUE(res);
  EXPECT_EQ(json::parse(res->body)["match"]["id"], "cover3");
  // The stalled ones are dropped after the read timeout.
  EXPECT_TRUE(silent.readUntilClosed(10));
  EXPECT_TRUE(half_header.readUntilClosed(10));
  EXPECT_TRUE(half_body.readUntilClosed(10));
  // And the server still answers.
  const auto health = c.Get("/healthz");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
}

}  // namespace
}  // namespace jaguar
