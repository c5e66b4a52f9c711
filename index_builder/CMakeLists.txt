# Offline training (PCA, GMM) now; the index file and LSH tables arrive with issue 5.
file(GLOB JAGUAR_INDEX_BUILDER_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
add_library(jaguar_index_builder STATIC ${JAGUAR_INDEX_BUILDER_SOURCES})
target_link_libraries(jaguar_index_builder PUBLIC jaguar_pipeline Threads::Threads)
