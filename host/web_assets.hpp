// What the server serves from host/web/, embedded at build time: the demo page at GET / (choose
// or take a photo, see the answer and the reference's outline drawn on the frame) and the
// OpenAPI 3 document at GET /openapi.json.
#pragma once

#include <string_view>

namespace jaguar {
extern const std::string_view kDemoPage;
extern const std::string_view kOpenApi;
}  // namespace jaguar
