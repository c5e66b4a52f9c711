# The benchmarks' kernels (copies, a page toucher): not in the library the server links.
file(GLOB_RECURSE JAGUAR_TOOL_SHADER_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.comp")
jaguar_add_shaders(TARGET jaguar_tool_shaders ROOT "${CMAKE_CURRENT_SOURCE_DIR}" NAMESPACE tool_shaders
  INCLUDE_DIRS "${PROJECT_SOURCE_DIR}/shaders" SOURCES ${JAGUAR_TOOL_SHADER_SOURCES})
