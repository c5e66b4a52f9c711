# The edge server. Its HTTP/1.1 transport is Boost.Beast on Boost.Asio (header-only, Debian
# libboost-dev): event-driven, with parser limits and per-operation deadlines (README). JSON:
# nlohmann/json. HTTPS (--tls-cert): Boost.Asio's TLS stream on OpenSSL (Debian libssl-dev, which
# cpp-httplib's clients use too). cpp-httplib stays for the HTTP clients (jaguar-client, jaguar-bench, tests).
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)  # GLOBAL: the clients link it
find_package(nlohmann_json 3 CONFIG REQUIRED)
find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL 3 REQUIRED)
add_library(jaguar_http STATIC http.cpp)
target_include_directories(jaguar_http PUBLIC "${PROJECT_SOURCE_DIR}")
target_link_libraries(jaguar_http PUBLIC Boost::headers OpenSSL::SSL Threads::Threads PRIVATE nlohmann_json::nlohmann_json)
# The demo page and the OpenAPI document, embedded: a change to either reconfigures and rebuilds.
file(READ "${CMAKE_CURRENT_SOURCE_DIR}/web/index.html" JAGUAR_DEMO_PAGE)
file(READ "${CMAKE_CURRENT_SOURCE_DIR}/web/openapi.json" JAGUAR_OPENAPI)
configure_file(web/web_assets.cpp.in "${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp" @ONLY)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS web/index.html web/openapi.json)
add_library(jaguar_host STATIC server.cpp server_updates.cpp answer_json.cpp image_check.cpp log.cpp metrics.cpp
                               "${CMAKE_CURRENT_BINARY_DIR}/web_assets.cpp")
target_link_libraries(jaguar_host PUBLIC jaguar_http jaguar_recognition jaguar_index_builder nlohmann_json::nlohmann_json)

add_executable(jaguar-server main.cpp)
target_link_libraries(jaguar-server PRIVATE jaguar_host CLI11::CLI11)
install(TARGETS jaguar-server RUNTIME DESTINATION bin)

# The systemd unit and an example config (deploy/): the unit's ExecStart names the installed
# server; a copy naming this build's is what the tests verify (systemd-analyze verify).
include(GNUInstallDirs)
set(JAGUAR_BINDIR "${CMAKE_INSTALL_FULL_BINDIR}")
configure_file("${PROJECT_SOURCE_DIR}/deploy/jaguar-server.service.in" "${CMAKE_BINARY_DIR}/deploy/jaguar-server.service" @ONLY)
set(JAGUAR_BINDIR "${CMAKE_CURRENT_BINARY_DIR}")
configure_file("${PROJECT_SOURCE_DIR}/deploy/jaguar-server.service.in"
               "${CMAKE_BINARY_DIR}/deploy/test/jaguar-server.service" @ONLY)
install(FILES "${CMAKE_BINARY_DIR}/deploy/jaguar-server.service" DESTINATION lib/systemd/system)
install(FILES "${PROJECT_SOURCE_DIR}/deploy/server.toml" DESTINATION "${CMAKE_INSTALL_DATADIR}/jaguar")

