# Tests of `auxft serve` (label: serve): unit tests of serve/ and API tests
# against the real binary started on 127.0.0.1 (tests/serve/serve_process.h).
file(GLOB SERVE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
if(SERVE_TEST_SOURCES AND TARGET auxft_serve AND TARGET auxft)
  add_executable(serve_tests ${SERVE_TEST_SOURCES})
  target_link_libraries(serve_tests PRIVATE auxft_serve auxft_nn GTest::gtest_main)
  target_compile_definitions(serve_tests PRIVATE AUXFT_CLI_EXE="$<TARGET_FILE:auxft>")
  target_include_directories(serve_tests PRIVATE ${PROJECT_SOURCE_DIR})
  add_dependencies(serve_tests auxft)
  gtest_discover_tests(serve_tests PROPERTIES LABELS serve ENVIRONMENT OMP_WAIT_POLICY=PASSIVE DISCOVERY_TIMEOUT 60)
endif()
# The headless-Chromium test of the page (serve-page helper's file).
if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/browser.cmake)
  include(${CMAKE_CURRENT_SOURCE_DIR}/browser.cmake)
endif()
