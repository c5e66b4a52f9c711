# Every Vulkan test runs with the Khronos validation layer and synchronization validation
# on; tests/support fails a test on any validation message.
add_library(jaguar_test_support STATIC support/vulkan_test.cpp)
target_link_libraries(jaguar_test_support PUBLIC jaguar_runtime GTest::gtest)

set(JAGUAR_TEST_ENV "JAGUAR_VK_VALIDATION=1;JAGUAR_PIPELINE_CACHE=${CMAKE_BINARY_DIR}/pipeline-cache")

function(jaguar_add_test_suite name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE jaguar_test_support GTest::gtest_main ${ARG_LIBS})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "${JAGUAR_TEST_ENV}")
endfunction()

jaguar_add_test_suite(jaguar_runtime_tests
  SOURCES runtime/test_memory.cpp runtime/test_device_selection.cpp runtime/test_context.cpp
          runtime/test_kernels.cpp runtime/test_sequence.cpp
  LIBS jaguar_pipeline)
jaguar_add_test_suite(jaguar_pipeline_tests
  SOURCES pipeline/test_primitives.cpp pipeline/test_gaussian_blur.cpp
  LIBS jaguar_pipeline)
add_subdirectory(synth)
