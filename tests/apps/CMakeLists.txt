# Tests of the auxft CLI (label: apps): they run the built binary as a child
# process and check its exit status (never a signal) and its messages.
file(GLOB APPS_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
if(APPS_TEST_SOURCES AND TARGET auxft)
  add_executable(cli_tests ${APPS_TEST_SOURCES})
  target_link_libraries(cli_tests PRIVATE auxft_data auxft_nn auxft_gradcheck GTest::gtest_main)  # gradcheck: tests/support/reference.cpp
  find_package(OpenCV REQUIRED COMPONENTS core videoio)  # personalize_cli_test writes a short video
  target_link_libraries(cli_tests PRIVATE ${OpenCV_LIBS})
  target_compile_definitions(cli_tests PRIVATE AUXFT_CLI_EXE="$<TARGET_FILE:auxft>")
  target_sources(cli_tests PRIVATE ${PROJECT_SOURCE_DIR}/apps/kv_args.cpp)  # issue 14: its unit test
  target_include_directories(cli_tests PRIVATE ${PROJECT_SOURCE_DIR})
  add_dependencies(cli_tests auxft)
  gtest_discover_tests(cli_tests PROPERTIES LABELS apps ENVIRONMENT OMP_WAIT_POLICY=PASSIVE DISCOVERY_TIMEOUT 60)
endif()

# issue 13: `mpirun -np 2 auxft train` against one process (label: mpi; skipped without MPI or mpirun).
if(TARGET auxft)
  add_executable(ddp_tests ${CMAKE_CURRENT_SOURCE_DIR}/ddp_cli.cpp)
  target_link_libraries(ddp_tests PRIVATE auxft_data auxft_nn auxft_dist GTest::gtest_main)
  target_compile_definitions(ddp_tests PRIVATE AUXFT_CLI_EXE="$<TARGET_FILE:auxft>")
  add_dependencies(ddp_tests auxft)
  gtest_discover_tests(ddp_tests PROPERTIES LABELS "apps;mpi" ENVIRONMENT OMP_WAIT_POLICY=PASSIVE DISCOVERY_TIMEOUT 60)
endif()
