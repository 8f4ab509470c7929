file(GLOB EXPORT_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
if(EXPORT_TEST_SOURCES)
  add_executable(export_tests ${EXPORT_TEST_SOURCES})
  # train: the tests write checkpoints with the trainer's writer (train/checkpoint.h).
  target_link_libraries(export_tests PRIVATE auxft_personalize auxft_export auxft_train auxft_gradcheck GTest::gtest_main)
  # The ONNX test loads our graph with OpenCV's DNN module.
  find_package(OpenCV REQUIRED COMPONENTS core dnn)
  target_link_libraries(export_tests PRIVATE ${OpenCV_LIBS})
  target_include_directories(export_tests PRIVATE ${OpenCV_INCLUDE_DIRS})
  gtest_discover_tests(export_tests PROPERTIES LABELS export ENVIRONMENT OMP_WAIT_POLICY=PASSIVE DISCOVERY_TIMEOUT 60)
endif()
