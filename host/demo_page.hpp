// The demo page (host/web/index.html, embedded at build time): choose or take a photo, see the
// server's answer and the reference's outline drawn on the frame. Served at GET /.
#pragma once

#include <string_view>

namespace jaguar {
extern const std::string_view kDemoPage;
}  // namespace jaguar
