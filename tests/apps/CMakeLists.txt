# gtest_discover_tests flattens a LABELS list ("apps;kill" becomes LABELS apps
# plus a bogus property "kill"): a binary with two labels gets them from a file
# ctest includes after the discovered tests (their names are in <target>_TESTS).
function(auxft_label_discovered_tests target labels)
  file(WRITE ${CMAKE_CURRENT_BINARY_DIR}/${target}_labels.cmake
       "if(${target}_TESTS)\n  set_tests_properties(\${${target}_TESTS} PROPERTIES LABELS \"${labels}\")\nendif()\n")
  set_property(DIRECTORY APPEND PROPERTY TEST_INCLUDE_FILES ${CMAKE_CURRENT_BINARY_DIR}/${target}_labels.cmake)
endfunction()

# Tests of the auxft CLI (label: apps): they run the built binary as a child
# process and check its exit status (never a signal) and its messages.
file(GLOB APPS_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
list(FILTER APPS_TEST_SOURCES EXCLUDE REGEX "/disk_full_[a-z_]*test\\.cpp$")  # its own binary below (label disk)
list(FILTER APPS_TEST_SOURCES EXCLUDE REGEX "/kill_[a-z_]*_test\\.cpp$")  # its own binary below (label kill)
if(APPS_TEST_SOURCES AND TARGET auxft)
  add_executable(cli_tests ${APPS_TEST_SOURCES})
  target_link_libraries(cli_tests PRIVATE auxft_data auxft_nn auxft_gradcheck GTest::gtest_main)  # gradcheck: tests/support/reference.cpp
  find_package(OpenCV REQUIRED COMPONENTS core videoio)  # personalize_cli_test writes a short video
  target_link_libraries(cli_tests PRIVATE ${OpenCV_LIBS})
  target_compile_definitions(cli_tests PRIVATE AUXFT_CLI_EXE="$<TARGET_FILE:auxft>")
  target_sources(cli_tests PRIVATE ${PROJECT_SOURCE_DIR}/apps/kv_args.cpp)  # issue 14: its unit test
  target_sources(cli_tests PRIVATE ${PROJECT_SOURCE_DIR}/apps/cli_limits.cpp)  # issue 15: CliLimits unit checks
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
  gtest_discover_tests(ddp_tests PROPERTIES LABELS apps ENVIRONMENT OMP_WAIT_POLICY=PASSIVE DISCOVERY_TIMEOUT 60)
  auxft_label_discovered_tests(ddp_tests "apps;mpi")
endif()

# A test binary of its own that runs the built auxft as a child (AUXFT_CLI_EXE),
# labelled `apps` and `extra_label`; further arguments are its libraries.
function(auxft_cli_child_tests target extra_label sources)
  add_executable(${target} ${sources})
  target_link_libraries(${target} PRIVATE ${ARGN} GTest::gtest_main)
  find_package(OpenCV REQUIRED COMPONENTS core imgcodecs imgproc videoio)  # videoio: the detect video tests
  target_link_libraries(${target} PRIVATE ${OpenCV_LIBS})
  target_compile_definitions(${target} PRIVATE AUXFT_CLI_EXE="$<TARGET_FILE:auxft>")
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR})
  add_dependencies(${target} auxft)
  gtest_discover_tests(${target} PROPERTIES LABELS apps ENVIRONMENT OMP_WAIT_POLICY=PASSIVE DISCOVERY_TIMEOUT 60)
  auxft_label_discovered_tests(${target} "apps;${extra_label}")
endfunction()

# issue 15 item 5: every writer on a full and on a read-only tmpfs (label: disk;
# skipped without mount rights; about a minute).
if(TARGET auxft)
  # gradcheck: tests/support/reference.cpp
  auxft_cli_child_tests(disk_tests disk
                        "${CMAKE_CURRENT_SOURCE_DIR}/disk_full_test.cpp;${CMAKE_CURRENT_SOURCE_DIR}/disk_full_train_test.cpp"
                        auxft_data auxft_nn auxft_gradcheck)
endif()

# issue 15 item 4: auxft train, personalize enroll, export, cache-oracle and data
# openimages SIGKILLed at random instants (and at their renames) (label: kill;
# about 2 minutes of one core, ~70 s wall with ctest -j2 on 2 busy cores).
if(TARGET auxft)
  file(GLOB KILL_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/kill_*_test.cpp)
  auxft_cli_child_tests(kill_tests kill "${KILL_TEST_SOURCES}" auxft_export auxft_personalize auxft_nn)
endif()
