# The edge server: cpp-httplib for HTTP/1.1 with keep-alive, nlohmann/json for JSON (README).
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET GLOBAL cpp-httplib)  # GLOBAL: jaguar-client links it too
find_package(nlohmann_json 3 CONFIG REQUIRED)
add_library(jaguar_host STATIC server.cpp answer_json.cpp image_check.cpp metrics.cpp)
target_link_libraries(jaguar_host PUBLIC jaguar_recognition jaguar_index_builder PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)

add_executable(jaguar-server main.cpp)
target_link_libraries(jaguar-server PRIVATE jaguar_host CLI11::CLI11)
install(TARGETS jaguar-server RUNTIME DESTINATION bin)
