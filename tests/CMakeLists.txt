# Tests: GoogleTest executables registered with ctest (one ctest entry per TEST).
include(GoogleTest)

# The gradient-check harness (Ceres numeric differentiation).
# The source tree, for tests that read fixtures or run Python reference scripts.
add_compile_definitions(AUXFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# Debian's python3 (with python3-torch / python3-numpy), never a pyenv or venv
# one that may come first on PATH: the reference scripts need Debian's packages.
find_program(AUXFT_PYTHON_EXE python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(NOT AUXFT_PYTHON_EXE)
  find_program(AUXFT_PYTHON_EXE python3)
endif()
add_compile_definitions(AUXFT_PYTHON="${AUXFT_PYTHON_EXE}")

add_library(auxft_gradcheck STATIC gradcheck/gradcheck.cpp support/reference.cpp)
target_compile_definitions(auxft_gradcheck PRIVATE AUXFT_REFERENCE_CACHE="${CMAKE_BINARY_DIR}/reference_cache")
target_link_libraries(auxft_gradcheck PUBLIC auxft_core Ceres::ceres GTest::gtest)
target_include_directories(auxft_gradcheck PUBLIC ${PROJECT_SOURCE_DIR})

# Gradient checks of every differentiable op (label: gradcheck).
file(GLOB GRADCHECK_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ops/*_grad_test.cpp)
add_executable(gradcheck_tests ${GRADCHECK_SOURCES} ops/coverage_test.cpp)
target_link_libraries(gradcheck_tests PRIVATE auxft_gradcheck GTest::gtest_main)
gtest_discover_tests(gradcheck_tests PROPERTIES LABELS gradcheck ENVIRONMENT OMP_WAIT_POLICY=PASSIVE DISCOVERY_TIMEOUT 60)

# Forward-value tests of ops against independent references, and core tests.
file(GLOB OPS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/ops/*_forward_test.cpp
                                        ${CMAKE_CURRENT_SOURCE_DIR}/core/*_test.cpp)
add_executable(core_tests ${OPS_SOURCES})
target_link_libraries(core_tests PRIVATE auxft_gradcheck GTest::gtest_main)
find_package(OpenCV QUIET COMPONENTS core imgproc)
if(OpenCV_FOUND)
  target_link_libraries(core_tests PRIVATE ${OpenCV_LIBS})
  target_include_directories(core_tests PRIVATE ${OpenCV_INCLUDE_DIRS})
  target_compile_definitions(core_tests PRIVATE AUXFT_HAVE_OPENCV=1)
endif()
gtest_discover_tests(core_tests PROPERTIES LABELS core ENVIRONMENT OMP_WAIT_POLICY=PASSIVE DISCOVERY_TIMEOUT 60)

# Tests of the other libraries live in tests/<lib>/ with their own CMakeLists.
foreach(dir util nn data datasets oracle train export personalize serve apps)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

# The library include rules (docs/design.md, Library map; label: layout): no
# library includes or links a folder its row does not allow, and the check
# itself catches each kind of violation on small scratch trees.
add_test(NAME layout.include_rules
         COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/layout/check_includes.cmake)
add_test(NAME layout.include_rules_catch_violations
         COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/layout_selftest
                 -P ${CMAKE_CURRENT_SOURCE_DIR}/layout/check_includes_selftest.cmake)
set_tests_properties(layout.include_rules layout.include_rules_catch_violations PROPERTIES LABELS layout)
