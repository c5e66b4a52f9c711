# The fuzz target of the server's request path (request_fuzzer.cpp). Two builds:
# - inside the project (add_subdirectory): jaguar-fuzz-replay, the committed corpus replayed as
#   a test with the project's compiler;
# - on its own with clang (scripts/fuzz.sh: cmake -S fuzz -B build-fuzz): jaguar-fuzz-request,
#   libFuzzer with AddressSanitizer and UndefinedBehaviorSanitizer, the same sources compiled in.
cmake_minimum_required(VERSION 3.22)
if(NOT DEFINED PROJECT_NAME)
  project(jaguar_fuzz CXX)
  set(CMAKE_CXX_STANDARD 20)
  set(CMAKE_CXX_STANDARD_REQUIRED ON)
  find_package(Boost 1.74 REQUIRED)
  find_package(Threads REQUIRED)
  find_package(OpenSSL 3 REQUIRED)
  find_package(nlohmann_json 3 CONFIG REQUIRED)
  include("${CMAKE_CURRENT_SOURCE_DIR}/../cmake/OpenCVModules.cmake")
  jaguar_find_opencv(core imgcodecs)
  set(root "${CMAKE_CURRENT_SOURCE_DIR}/..")
  add_executable(jaguar-fuzz-request request_fuzzer.cpp "${root}/host/http.cpp" "${root}/host/image_check.cpp"
                                     "${root}/recognition/frame_decode.cpp")
  target_include_directories(jaguar-fuzz-request PRIVATE "${root}")
  target_include_directories(jaguar-fuzz-request SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_compile_options(jaguar-fuzz-request PRIVATE -g -O1 -fsanitize=fuzzer,address,undefined
                                                     -fno-sanitize-recover=undefined)
  target_link_options(jaguar-fuzz-request PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_libraries(jaguar-fuzz-request PRIVATE Boost::headers OpenSSL::SSL nlohmann_json::nlohmann_json Threads::Threads ${OpenCV_LIBS})
else()
  add_executable(jaguar-fuzz-replay request_fuzzer.cpp replay_main.cpp)
  target_link_libraries(jaguar-fuzz-replay PRIVATE jaguar_host)
endif()
