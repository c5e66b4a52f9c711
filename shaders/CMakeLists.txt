# Every shaders/**/*.comp is compiled, validated and embedded (see cmake/Shaders.cmake).
file(GLOB_RECURSE JAGUAR_SHADER_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.comp")
jaguar_add_shaders(TARGET jaguar_shaders ROOT "${CMAKE_CURRENT_SOURCE_DIR}" SOURCES ${JAGUAR_SHADER_SOURCES})
