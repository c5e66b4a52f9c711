# Offline training (PCA, GMM), the index file and its builder; jaguar-index is the program.
file(GLOB JAGUAR_INDEX_BUILDER_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
list(FILTER JAGUAR_INDEX_BUILDER_SOURCES EXCLUDE REGEX "jaguar_index\\.cpp$")
add_library(jaguar_index_builder STATIC ${JAGUAR_INDEX_BUILDER_SOURCES})
target_link_libraries(jaguar_index_builder PUBLIC jaguar_retrieval Threads::Threads)

add_executable(jaguar-index jaguar_index.cpp)
target_link_libraries(jaguar-index PRIVATE jaguar_index_builder CLI11::CLI11)
install(TARGETS jaguar-index RUNTIME DESTINATION bin)
