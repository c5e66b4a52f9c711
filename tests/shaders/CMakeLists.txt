# The tests' kernels (the runtime's test patterns, and the scans and reductions of
# tests/support/primitives): not in the library the server links.
file(GLOB_RECURSE JAGUAR_TEST_SHADER_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.comp")
jaguar_add_shaders(TARGET jaguar_test_shaders ROOT "${CMAKE_CURRENT_SOURCE_DIR}" NAMESPACE test_shaders
  INCLUDE_DIRS "${PROJECT_SOURCE_DIR}/shaders" SOURCES ${JAGUAR_TEST_SHADER_SOURCES})
