cmake_minimum_required(VERSION 3.20)
project(auxft LANGUAGES CXX)

# AuXFT in C++: a tensor/autograd engine, the YOLOv8 family, the AuXFT Translator,
# and the personalization tools. One static library per top-level folder.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_FLAGS_RELEASE "-O3 -DNDEBUG")

option(AUXFT_NATIVE "Compile for the build machine's CPU (-march=native)" ON)
option(AUXFT_WERROR "Treat warnings as errors" OFF)
option(AUXFT_SANITIZE "Build with ASan and UBSan" OFF)
option(AUXFT_BUILD_TESTS "Build the tests" ON)
option(AUXFT_MPI "Data-parallel training over MPI when an MPI is found (OpenMPI: libopenmpi-dev)" ON)
option(AUXFT_FUZZ "Build the libFuzzer targets of fuzz/ (clang only: scripts/fuzz.sh)" OFF)

add_compile_options(-Wall -Wextra)
if(AUXFT_WERROR)
  add_compile_options(-Werror)
endif()
if(AUXFT_NATIVE)
  add_compile_options(-march=native)
endif()
if(AUXFT_SANITIZE)
  # ASan + UBSan (scripts/test_sanitize.sh, configured by scripts/configure_sanitize.sh:
  # clang-14, together with AUXFT_FUZZ). float-cast-overflow is not part of gcc's
  # "undefined" group (clang's has it); -fno-sanitize-recover makes every UBSan finding
  # fail its test.
  set(AUXFT_SANITIZE_FLAGS -fsanitize=address,undefined,float-cast-overflow
      -fno-sanitize-recover=undefined,float-cast-overflow)
  # -ffp-contract=off: the instrumentation changes which multiply-adds the compiler fuses
  # into FMAs, differently in two copies of one loop, which bitwise tests compare
  # (docs/reliability.md).
  add_compile_options(${AUXFT_SANITIZE_FLAGS} -fno-omit-frame-pointer -ffp-contract=off)
  add_link_options(${AUXFT_SANITIZE_FLAGS})
endif()
if(AUXFT_FUZZ)  # every library gets libFuzzer's coverage hooks; fuzz/ links the fuzzer itself
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

find_package(OpenMP REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
if(AUXFT_MPI)
  find_package(MPI COMPONENTS CXX)  # optional: without it, dist/ is the one-process group
endif()

add_subdirectory(util)
add_subdirectory(dist)
add_subdirectory(core)
# One static library per folder, each depending only on the ones before it.
foreach(lib data nn datasets oracle train export personalize serve)
  if(EXISTS ${PROJECT_SOURCE_DIR}/${lib}/CMakeLists.txt)
    add_subdirectory(${lib})
  endif()
endforeach()
add_subdirectory(apps)
add_subdirectory(bench)

if(AUXFT_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  find_package(Ceres REQUIRED)
  add_subdirectory(tests)
endif()

# fuzz/: the libFuzzer targets (AUXFT_FUZZ) or, in a normal test build, their
# replay over the committed corpus and regressions (ctest label fuzz).
if(AUXFT_FUZZ OR AUXFT_BUILD_TESTS)
  add_subdirectory(fuzz)
endif()
