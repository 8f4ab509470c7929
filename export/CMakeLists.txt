# auxft_export: BatchNorm folding, the frozen inference graph and runtime, export
# files, the predict pipeline (letterbox -> forward -> NMS -> scale back) and drawing.
# OpenCV DNN runs `.onnx` models (export/detector_onnx.h).
# videoio: video sources and annotated videos of detect (export/predict_source.h).
find_package(OpenCV REQUIRED COMPONENTS core dnn videoio)
file(GLOB AUXFT_EXPORT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(auxft_export STATIC ${AUXFT_EXPORT_SOURCES})
target_include_directories(auxft_export PUBLIC ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(auxft_export PUBLIC auxft_nn auxft_data auxft_core ${OpenCV_LIBS})
