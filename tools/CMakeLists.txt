add_subdirectory(synth)
add_subdirectory(shaders)

add_library(jaguar_tool_common STATIC common/tool_common.cpp)
target_link_libraries(jaguar_tool_common PUBLIC jaguar_runtime CLI11::CLI11)

add_executable(jaguar-info info.cpp)
target_link_libraries(jaguar-info PRIVATE jaguar_tool_common jaguar_retrieval)

add_executable(jaguar-runtime-bench runtime_bench.cpp)
target_link_libraries(jaguar-runtime-bench PRIVATE jaguar_tool_common jaguar_pipeline jaguar_tool_shaders)

add_executable(jaguar-demo demo.cpp)
target_link_libraries(jaguar-demo PRIVATE jaguar_tool_common jaguar_pipeline jaguar_synth)

# Labelled query lists (CSV query,reference), for the load test and evaluation.
add_library(jaguar_tool_queries STATIC common/labelled_queries.cpp)
target_link_libraries(jaguar_tool_queries PUBLIC jaguar_index_builder)

add_executable(jaguar-bench bench.cpp bench_encode.cpp bench_search.cpp bench_load.cpp bench_latency.cpp host_cpu.cpp
                            bench_scaling.cpp bench_server.cpp bench_stream.cpp bench_scale.cpp)
target_link_libraries(jaguar-bench PRIVATE jaguar_tool_common jaguar_tool_queries jaguar_eval jaguar_pipeline
                                           jaguar_index_builder jaguar_host jaguar_synth PkgConfig::HTTPLIB)
# FLANN (Debian libflann-dev) is a column of `jaguar-bench search`: its C++ API is header-only but
# includes LZ4's headers (index serialisation), so LZ4 is linked too.
find_path(FLANN_INCLUDE_DIR flann/flann.hpp REQUIRED)
find_path(LZ4_INCLUDE_DIR lz4.h REQUIRED)
find_library(LZ4_LIBRARY lz4 REQUIRED)
target_include_directories(jaguar-bench SYSTEM PRIVATE ${FLANN_INCLUDE_DIR} ${LZ4_INCLUDE_DIR})
target_link_libraries(jaguar-bench PRIVATE ${LZ4_LIBRARY})
# VLFeat is a column of `jaguar-bench encode` and `gmm` where it is installed; optional.
if(TARGET VLFeat::vl)
  target_link_libraries(jaguar-bench PRIVATE VLFeat::vl)
  target_compile_definitions(jaguar-bench PRIVATE JAGUAR_HAVE_VLFEAT)
endif()

install(TARGETS jaguar-info jaguar-runtime-bench jaguar-demo jaguar-bench RUNTIME DESTINATION bin)

add_executable(jaguar-eval-features eval_features.cpp)
target_link_libraries(jaguar-eval-features PRIVATE jaguar_tool_common jaguar_pipeline)
install(TARGETS jaguar-eval-features RUNTIME DESTINATION bin)

add_executable(jaguar-recognize recognize.cpp)
target_link_libraries(jaguar-recognize PRIVATE jaguar_tool_common jaguar_recognition jaguar_index_builder jaguar_host)
install(TARGETS jaguar-recognize RUNTIME DESTINATION bin)

# Evaluation: metrics (tested) and the PNG line plots of the evaluation and benchmarks.
add_library(jaguar_eval STATIC eval/metrics.cpp eval/gallery.cpp common/plot.cpp)
target_include_directories(jaguar_eval PUBLIC "${PROJECT_SOURCE_DIR}" ${OpenCV_INCLUDE_DIRS})
target_link_libraries(jaguar_eval PUBLIC ${OpenCV_LIBS})

add_executable(jaguar-eval eval/eval_main.cpp)
target_link_libraries(jaguar-eval PRIVATE jaguar_tool_common jaguar_tool_queries jaguar_eval jaguar_recognition
                                          jaguar_index_builder)
install(TARGETS jaguar-eval RUNTIME DESTINATION bin)

add_executable(jaguar-eval-objects eval/objects_main.cpp)
target_link_libraries(jaguar-eval-objects PRIVATE jaguar_tool_common jaguar_tool_queries jaguar_recognition
                                                  jaguar_index_builder jaguar_synth)
install(TARGETS jaguar-eval-objects RUNTIME DESTINATION bin)

# The reference AR client's geometry adapter (issue 8).
add_library(jaguar_client STATIC client/geometry.cpp client/preprocess.cpp client/simulator.cpp)
target_include_directories(jaguar_client PUBLIC "${PROJECT_SOURCE_DIR}" ${OpenCV_INCLUDE_DIRS})
target_link_libraries(jaguar_client PUBLIC Eigen3::Eigen ${OpenCV_LIBS})

find_package(nlohmann_json 3 CONFIG REQUIRED)
add_executable(jaguar-client client/client_main.cpp)
target_link_libraries(jaguar-client PRIVATE jaguar_client jaguar_tool_common jaguar_tool_queries
                                            PkgConfig::HTTPLIB nlohmann_json::nlohmann_json)
install(TARGETS jaguar-client RUNTIME DESTINATION bin)

add_executable(jaguar-synth synth_main.cpp)
target_link_libraries(jaguar-synth PRIVATE jaguar_tool_common jaguar_synth jaguar_index_builder)
install(TARGETS jaguar-synth RUNTIME DESTINATION bin)

add_executable(jaguar-demo-data demo_data.cpp)
target_link_libraries(jaguar-demo-data PRIVATE jaguar_tool_common jaguar_synth)
install(TARGETS jaguar-demo-data RUNTIME DESTINATION bin)
