# auxft_data: the training input pipeline: decode, labels, letterbox, augment,
# YOLO datasets (data.yaml), the batch loader, image checks, file helpers.
# OpenCV and yaml-cpp, no nn/ (docs/design.md).
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(yaml-cpp REQUIRED)
file(GLOB AUXFT_DATA_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(auxft_data STATIC ${AUXFT_DATA_SOURCES})
target_include_directories(auxft_data PUBLIC ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(auxft_data PUBLIC auxft_core auxft_util ${OpenCV_LIBS} yaml-cpp)
