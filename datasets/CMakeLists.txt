# auxft_datasets: dataset builders: the OpenImages import (CSV, class remap),
# the synthetic benchmark. Writes YOLO datasets that data/ reads.
find_package(nlohmann_json 3 REQUIRED)
file(GLOB AUXFT_DATASETS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(auxft_datasets STATIC ${AUXFT_DATASETS_SOURCES})
target_include_directories(auxft_datasets PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(auxft_datasets PUBLIC auxft_data auxft_core auxft_util nlohmann_json::nlohmann_json)
# Where find_table() (datasets/remap.h) looks first for data/tables/* in a build tree.
target_compile_definitions(auxft_datasets PRIVATE AUXFT_TABLES_DIR="${PROJECT_SOURCE_DIR}/data/tables")
