add_library(jaguar_runtime STATIC
  buffer.cpp context.cpp device.cpp error.cpp kernel.cpp loader.cpp memory.cpp pipeline_cache.cpp sequence.cpp
  spirv_layout.cpp)
target_include_directories(jaguar_runtime PUBLIC "${PROJECT_SOURCE_DIR}" "${VULKAN_INCLUDE_DIR}")
target_compile_definitions(jaguar_runtime PUBLIC VK_NO_PROTOTYPES)
target_link_libraries(jaguar_runtime PUBLIC ${CMAKE_DL_LIBS} Threads::Threads PRIVATE PkgConfig::SPIRV_CROSS)
