# Offline training (PCA, GMM), the index file and its builder; jaguar-index is the program.
file(GLOB JAGUAR_INDEX_BUILDER_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
list(FILTER JAGUAR_INDEX_BUILDER_SOURCES EXCLUDE REGEX "jaguar_index\\.cpp$")
add_library(jaguar_index_builder STATIC ${JAGUAR_INDEX_BUILDER_SOURCES})
target_link_libraries(jaguar_index_builder PUBLIC jaguar_retrieval Threads::Threads)

add_executable(jaguar-index jaguar_index.cpp)
find_package(nlohmann_json 3 CONFIG REQUIRED)
target_link_libraries(jaguar-index PRIVATE jaguar_index_builder jaguar_recognition CLI11::CLI11 nlohmann_json::nlohmann_json)
install(TARGETS jaguar-index RUNTIME DESTINATION bin)
