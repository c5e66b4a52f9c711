// The transport's HTTPS (Server::useTls): a client that trusts the certificate is served, one
// that does not and a plain-HTTP client are refused without harm to others, bad files are
// reported by name, and a replaced certificate is what new connections get.
#include <gtest/gtest.h>

#include <fstream>
#include <memory>
#include <string>

#include "host/http.hpp"
#include "tests/support/raw_connection.hpp"
#include "tests/support/temp_folder.hpp"
#include "tests/support/tls_certificate.hpp"

#include <httplib.h>

namespace jaguar::http {
namespace {

class TlsTest : public test::TempFolderTest {
 protected:
  void SetUp() override {
    TempFolderTest::SetUp();
    test::writeSelfSignedCertificate(path("cert.pem"), path("key.pem"));
    server_ = std::make_unique<Server>(Limits{}, 2, [](Request& req, Response& res) {
      res.body = "hello " + req.path;
      res.content_type = "text/plain";
    });
  }
  int serve() {
    const int port = server_->listen("127.0.0.1", 0);
    server_->start();
    return port;
  }
  // GET /x over HTTPS trusting only `ca_file`: the body, or "error: ..." when no answer came.
  static std::string get(int port, const std::string& ca_file) {
    httplib::SSLClient c("127.0.0.1", port);
    c.set_ca_cert_path(ca_file.c_str());
    c.enable_server_certificate_verification(true);
    c.set_connection_timeout(5, 0);
    c.set_read_timeout(5, 0);
    const httplib::Result r = c.Get("/x");
    return r ? r->body : "error: " + httplib::to_string(r.error());
  }
  std::unique_ptr<Server> server_;
};

TEST_F(TlsTest, ServesHttpsToAClientThatTrustsTheCertificate) {
  server_->useTls(path("cert.pem"), path("key.pem"));
  EXPECT_TRUE(server_->tls());
  EXPECT_EQ(get(serve(), path("cert.pem")), "hello /x");
}

TEST_F(TlsTest, RefusesClientsThatDoNotTrustItOrSpeakPlainHttp) {
  server_->useTls(path("cert.pem"), path("key.pem"));
  const int port = serve();
  test::writeSelfSignedCertificate(path("other.pem"), path("other-key.pem"));
  EXPECT_EQ(get(port, path("other.pem")), "error: SSLServerVerification");

  test::Raw plain(port);
  ASSERT_TRUE(plain.connected());
  plain.send("GET /x HTTP/1.1\r\nHost: t\r\n\r\n");
  EXPECT_TRUE(plain.readUntilClosed(5)) << "a plain-HTTP client is closed";
  EXPECT_EQ(plain.received.find("HTTP/1.1"), std::string::npos) << plain.received;
  EXPECT_EQ(get(port, path("cert.pem")), "hello /x") << "and the server still serves";
}

TEST_F(TlsTest, BadFilesAreReportedByName) {
  std::ofstream(path("garbage.pem")) << "not a certificate\n";
  test::writeSelfSignedCertificate(path("other.pem"), path("other-key.pem"));
  const auto message = [&](const std::string& cert, const std::string& key) {
    try {
      server_->useTls(cert, key);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message(path("missing.pem"), path("key.pem"))
                .find("cannot use " + path("missing.pem") + " as the TLS certificate"),
            std::string::npos);
  EXPECT_NE(message(path("garbage.pem"), path("key.pem"))
                .find("cannot use " + path("garbage.pem") + " as the TLS certificate"),
            std::string::npos);
  EXPECT_NE(message(path("cert.pem"), path("garbage.pem"))
                .find("cannot use " + path("garbage.pem") + " as the TLS private key"),
            std::string::npos);
  const std::string mismatch = message(path("cert.pem"), path("other-key.pem"));
  EXPECT_TRUE(mismatch.find("is not the key of the certificate") != std::string::npos ||
              mismatch.find("cannot use " + path("other-key.pem") + " as the TLS private key") !=
                  std::string::npos)
      << mismatch;
  EXPECT_FALSE(server_->tls()) << "a failed useTls changes nothing";
}

TEST_F(TlsTest, NewConnectionsGetAReplacedCertificate) {
  server_->useTls(path("cert.pem"), path("key.pem"));
  const int port = serve();
  ASSERT_EQ(get(port, path("cert.pem")), "hello /x");
  test::writeSelfSignedCertificate(path("renewed.pem"), path("renewed-key.pem"));
  server_->useTls(path("renewed.pem"), path("renewed-key.pem"));
  EXPECT_EQ(get(port, path("renewed.pem")), "hello /x");
  EXPECT_EQ(get(port, path("cert.pem")), "error: SSLServerVerification");
  // A failed replacement keeps the pair in use.
  EXPECT_THROW(server_->useTls(path("missing.pem"), path("renewed-key.pem")), std::runtime_error);
  EXPECT_EQ(get(port, path("renewed.pem")), "hello /x");
}

}  // namespace
}  // namespace jaguar::http
