# auxft_data: the only OpenCV user: decode, letterbox, augment, datasets,
# OpenImages import, oracle cache, synthetic benchmark.
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
file(GLOB_RECURSE AUXFT_DATA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(auxft_data STATIC ${AUXFT_DATA_SOURCES})
target_include_directories(auxft_data PUBLIC ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(auxft_data PUBLIC auxft_core auxft_util auxft_nn ${OpenCV_LIBS} yaml-cpp nlohmann_json::nlohmann_json)
# Where find_table() (data/remap.h) looks first for data/tables/* in a build tree.
target_compile_definitions(auxft_data PRIVATE AUXFT_TABLES_DIR="${PROJECT_SOURCE_DIR}/data/tables")
