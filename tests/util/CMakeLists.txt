# Tests of auxft_util (label: util): atomic writes and their fault hook, the
# thread-count bound, number parsing.
file(GLOB UTIL_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
if(UTIL_TEST_SOURCES)
  add_executable(util_tests ${UTIL_TEST_SOURCES})
  target_link_libraries(util_tests PRIVATE auxft_util GTest::gtest_main)
  gtest_discover_tests(util_tests PROPERTIES LABELS util DISCOVERY_TIMEOUT 60)
endif()
