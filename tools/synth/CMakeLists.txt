# Deterministic synthetic test images (textured images, known homographies, degradations).
add_library(jaguar_synth STATIC synthetic_image.cpp dataset.cpp)
target_include_directories(jaguar_synth PUBLIC "${PROJECT_SOURCE_DIR}" ${OpenCV_INCLUDE_DIRS})
target_link_libraries(jaguar_synth PUBLIC ${OpenCV_LIBS} PRIVATE Freetype::Freetype)
