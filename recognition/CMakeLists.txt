# Recognition: a frame -> the reference it shows and where, from the stages of pipeline/ and
# the shortlists of retrieval/ (the recognizer, its steps, and verification's checks).
file(GLOB JAGUAR_RECOGNITION_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
add_library(jaguar_recognition STATIC ${JAGUAR_RECOGNITION_SOURCES})
target_link_libraries(jaguar_recognition PUBLIC jaguar_retrieval)
