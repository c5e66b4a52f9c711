// A self-signed certificate for 127.0.0.1 and localhost, made with OpenSSL's API, for tests of
// HTTPS: each call makes a new key, so two calls give two certificates that do not trust each
// other.
#pragma once

#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <openssl/x509v3.h>

#include <cstdio>
#include <memory>
#include <stdexcept>
#include <string>

namespace jaguar::test {

/// Writes a P-256 key to `key_file` (PEM, unencrypted) and its self-signed certificate, valid
/// for a day, to `cert_file` (PEM); throws std::runtime_error when OpenSSL fails.
inline void writeSelfSignedCertificate(const std::string& cert_file, const std::string& key_file,
                                       const std::string& common_name = "localhost") {
  const auto check = [](bool ok, const char* what) {
    if (!ok) throw std::runtime_error(std::string("writeSelfSignedCertificate: ") + what + " failed");
  };
  std::unique_ptr<EVP_PKEY, decltype(&EVP_PKEY_free)> key(EVP_EC_gen("P-256"), EVP_PKEY_free);
  check(key != nullptr, "EVP_EC_gen");
  std::unique_ptr<X509, decltype(&X509_free)> cert(X509_new(), X509_free);
  check(cert != nullptr, "X509_new");
  check(X509_set_version(cert.get(), 2) == 1, "X509_set_version");
  static long serial = 1;
  check(ASN1_INTEGER_set(X509_get_serialNumber(cert.get()), serial++) == 1, "serial");
  X509_gmtime_adj(X509_getm_notBefore(cert.get()), -60);
  X509_gmtime_adj(X509_getm_notAfter(cert.get()), 24 * 3600);
  check(X509_set_pubkey(cert.get(), key.get()) == 1, "X509_set_pubkey");
  X509_NAME* name = X509_get_subject_name(cert.get());
  check(
      X509_NAME_add_entry_by_txt(name, "CN", MBSTRING_ASC,
                                 reinterpret_cast<const unsigned char*>(common_name.c_str()), -1, -1, 0) == 1,
      "the common name");
  check(X509_set_issuer_name(cert.get(), name) == 1, "X509_set_issuer_name");
  X509V3_CTX ctx;
  X509V3_set_ctx_nodb(&ctx);
  X509V3_set_ctx(&ctx, cert.get(), cert.get(), nullptr, nullptr, 0);
  for (const auto& [nid, value] : {std::pair{NID_subject_alt_name, "DNS:localhost,IP:127.0.0.1"},
                                   std::pair{NID_basic_constraints, "critical,CA:TRUE"}}) {
    X509_EXTENSION* ext = X509V3_EXT_conf_nid(nullptr, &ctx, nid, value);
    check(ext != nullptr && X509_add_ext(cert.get(), ext, -1) == 1, "an extension");
    X509_EXTENSION_free(ext);
  }
  check(X509_sign(cert.get(), key.get(), EVP_sha256()) > 0, "X509_sign");
  const auto write = [&](const std::string& path, const auto& f) {
    FILE* out = std::fopen(path.c_str(), "w");
    check(out != nullptr, "opening the output");
    const bool ok = f(out) == 1;
    check(std::fclose(out) == 0 && ok, "writing PEM");
  };
  write(key_file,
        [&](FILE* f) { return PEM_write_PrivateKey(f, key.get(), nullptr, nullptr, 0, nullptr, nullptr); });
  write(cert_file, [&](FILE* f) { return PEM_write_X509(f, cert.get()); });
}

}  // namespace jaguar::test
