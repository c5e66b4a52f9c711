# Every pipeline/*.cpp is part of the library: a new stage needs no edit here.
file(GLOB JAGUAR_PIPELINE_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
add_library(jaguar_pipeline STATIC ${JAGUAR_PIPELINE_SOURCES})
target_link_libraries(jaguar_pipeline PUBLIC jaguar_runtime jaguar_shaders Eigen3::Eigen ${OpenCV_LIBS})
target_include_directories(jaguar_pipeline PUBLIC ${OpenCV_INCLUDE_DIRS})
# The CPU twin of a kernel that must round as the device does: no fused multiply-add.
set_source_files_properties(homography_ransac.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
