add_library(jaguar_pipeline STATIC gaussian_blur.cpp primitives.cpp)
target_link_libraries(jaguar_pipeline PUBLIC jaguar_runtime jaguar_shaders ${OpenCV_LIBS})
target_include_directories(jaguar_pipeline PUBLIC ${OpenCV_INCLUDE_DIRS})
