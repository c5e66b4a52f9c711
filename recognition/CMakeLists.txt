# Recognition: a frame -> the reference it shows and where, from the stages of pipeline/ and
# the shortlists of retrieval/ (the recognizer, its steps, and verification's checks).
file(GLOB JAGUAR_RECOGNITION_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
add_library(jaguar_recognition STATIC ${JAGUAR_RECOGNITION_SOURCES})
# libjpeg (libjpeg-dev): a frame's JPEG header, read before the decode is chosen (frame_decode.cpp).
target_link_libraries(jaguar_recognition PUBLIC jaguar_retrieval PRIVATE JPEG::JPEG)
