cmake_minimum_required(VERSION 3.25)
project(jaguar VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(JAGUAR_WERROR "Treat compiler warnings as errors (on in CI)" OFF)
option(JAGUAR_BUILD_TESTS "Build the GoogleTest suites" ON)

add_compile_options(-Wall -Wextra -Wpedantic)
# Every program's --version.
add_compile_definitions(JAGUAR_VERSION="${PROJECT_VERSION}")
# Vulkan structs are written `VkFooInfo info{VK_STRUCTURE_TYPE_FOO_INFO};`, which
# value-initialises the other members; -Wextra would flag every one of them.
add_compile_options(-Wno-missing-field-initializers)
if(JAGUAR_WERROR)
  add_compile_options(-Werror)
endif()

# Vulkan headers only: the loader is opened at run time (runtime/loader.cpp), so that a
# machine without libvulkan gets an actionable message instead of a dynamic-linker error.
find_path(VULKAN_INCLUDE_DIR vulkan/vulkan.h REQUIRED)
# OpenCV, the modules the CPU pipeline uses, from Debian's per-module packages.
include(cmake/OpenCVModules.cmake)
jaguar_find_opencv(core imgproc imgcodecs features2d calib3d)
# FreeType: titles in TrueType fonts on jaguar-synth's covers.
find_package(Freetype REQUIRED)
find_package(Eigen3 3.3 CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Threads REQUIRED)
# SPIRV-Cross (Debian libspirv-cross-c-shared-dev): reflection of each kernel's SPIR-V, so a
# kernel's description is checked against what its shader declares.
find_package(PkgConfig REQUIRED)
pkg_check_modules(SPIRV_CROSS REQUIRED IMPORTED_TARGET spirv-cross-c-shared)

include(cmake/Shaders.cmake)

# VLFeat (Debian libvlfeat-dev): the reference the tests compare our GMM and Fisher vectors
# with, and a column of jaguar-bench encode. Not used by any library or program otherwise.
find_path(VLFEAT_INCLUDE_DIR vl/fisher.h)
find_library(VLFEAT_LIBRARY vl)
if(VLFEAT_INCLUDE_DIR AND VLFEAT_LIBRARY)
  add_library(VLFeat::vl UNKNOWN IMPORTED)
  set_target_properties(VLFeat::vl PROPERTIES IMPORTED_LOCATION "${VLFEAT_LIBRARY}"
    INTERFACE_INCLUDE_DIRECTORIES "${VLFEAT_INCLUDE_DIR}")
endif()

add_subdirectory(shaders)
add_subdirectory(runtime)
add_subdirectory(pipeline)
add_subdirectory(retrieval)
add_subdirectory(recognition)
add_subdirectory(index_builder)
add_subdirectory(host)
add_subdirectory(fuzz)
add_subdirectory(tools)

if(JAGUAR_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  if(NOT TARGET VLFeat::vl)
    message(FATAL_ERROR "the tests compare with VLFeat: install libvlfeat-dev (scripts/setup.sh does)")
  endif()
  include(GoogleTest)
  add_subdirectory(tests)
endif()
