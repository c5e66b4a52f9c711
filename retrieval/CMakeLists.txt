# Retrieval: which references a frame may show. The visual vocabulary and its inverted file,
# exact and LSH search over Fisher vectors, and the reference database they read.
file(GLOB JAGUAR_RETRIEVAL_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
add_library(jaguar_retrieval STATIC ${JAGUAR_RETRIEVAL_SOURCES})
target_link_libraries(jaguar_retrieval PUBLIC jaguar_pipeline)
