# OpenCV from Debian's per-module packages (libopencv-core-dev, -imgproc-dev, ...), which ship
# headers and libraries but no CMake package (OpenCVConfig.cmake comes only with libopencv-dev,
# which pulls every module, docs/performance.md "Install size"). Also finds a full OpenCV.
# jaguar_find_opencv(MODULES...) sets OpenCV_INCLUDE_DIRS and OpenCV_LIBS (imported targets
# Jaguar::opencv_<module>), or stops naming the Debian package that is missing.
function(jaguar_find_opencv)
  find_path(JAGUAR_OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4)
  if(NOT JAGUAR_OPENCV_INCLUDE_DIR)
    message(FATAL_ERROR "OpenCV's headers are missing: install libopencv-core-dev (scripts/setup.sh)")
  endif()
  set(libs "")
  foreach(module IN LISTS ARGN)
    find_path(JAGUAR_OPENCV_${module}_HEADER opencv2/${module}.hpp HINTS "${JAGUAR_OPENCV_INCLUDE_DIR}" NO_DEFAULT_PATH)
    find_library(JAGUAR_OPENCV_${module}_LIBRARY opencv_${module})
    if(NOT JAGUAR_OPENCV_${module}_HEADER OR NOT JAGUAR_OPENCV_${module}_LIBRARY)
      message(FATAL_ERROR "OpenCV's ${module} module is missing: install libopencv-${module}-dev (scripts/setup.sh)")
    endif()
    if(NOT TARGET Jaguar::opencv_${module})
      add_library(Jaguar::opencv_${module} UNKNOWN IMPORTED GLOBAL)
      set_target_properties(Jaguar::opencv_${module} PROPERTIES
        IMPORTED_LOCATION "${JAGUAR_OPENCV_${module}_LIBRARY}"
        INTERFACE_INCLUDE_DIRECTORIES "${JAGUAR_OPENCV_INCLUDE_DIR}")
    endif()
    list(APPEND libs Jaguar::opencv_${module})
  endforeach()
  set(OpenCV_INCLUDE_DIRS "${JAGUAR_OPENCV_INCLUDE_DIR}" PARENT_SCOPE)
  set(OpenCV_LIBS "${libs}" PARENT_SCOPE)
  message(STATUS "OpenCV: ${JAGUAR_OPENCV_INCLUDE_DIR} (${ARGN})")
endfunction()
