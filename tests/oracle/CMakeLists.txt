file(GLOB ORACLE_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp)
if(ORACLE_TEST_SOURCES)
  add_executable(oracle_tests ${ORACLE_TEST_SOURCES})
  target_link_libraries(oracle_tests PRIVATE auxft_oracle auxft_gradcheck GTest::gtest_main)
  gtest_discover_tests(oracle_tests PROPERTIES LABELS oracle ENVIRONMENT OMP_WAIT_POLICY=PASSIVE DISCOVERY_TIMEOUT 60)
endif()

# `mpirun -np N auxft cache-oracle` (label: mpi): the built CLI launched by
# mpirun as a child process; skipped without MPI or mpirun.
if(TARGET auxft)
  add_executable(oracle_mpi_tests oracle_cache_mpi.cpp)
  target_link_libraries(oracle_mpi_tests PRIVATE auxft_oracle GTest::gtest_main)
  target_compile_definitions(oracle_mpi_tests PRIVATE AUXFT_CLI_EXE="$<TARGET_FILE:auxft>")
  add_dependencies(oracle_mpi_tests auxft)
  gtest_discover_tests(oracle_mpi_tests PROPERTIES LABELS mpi ENVIRONMENT OMP_WAIT_POLICY=PASSIVE DISCOVERY_TIMEOUT 60)
endif()
