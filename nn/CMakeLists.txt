# auxft_nn: modules (YOLOv8 layers, Translator) and weights I/O (safetensors).
find_package(nlohmann_json 3 REQUIRED)
file(GLOB_RECURSE AUXFT_NN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(auxft_nn STATIC ${AUXFT_NN_SOURCES})
target_include_directories(auxft_nn PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(auxft_nn PUBLIC auxft_core auxft_util nlohmann_json::nlohmann_json)
