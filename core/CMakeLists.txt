# auxft_core: tensors, the autograd tape and the primitive ops. Eigen only.
file(GLOB AUXFT_CORE_SOURCES CONFIGURE_DEPENDS
  ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/autograd/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/kernels/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/ops/*.cpp)
add_library(auxft_core STATIC ${AUXFT_CORE_SOURCES})
target_include_directories(auxft_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(auxft_core PUBLIC auxft_util Eigen3::Eigen OpenMP::OpenMP_CXX Threads::Threads)
# gemm_row_pointers' `acc += a * b` on vector types must contract to FMAs, which
# -std=c++20 (ISO mode) turns off by default. gcc 12 implements only off/fast; clang
# gets `on`: its front end then emits each as one fused multiply-add, where with
# `fast` its back end fuses only what stays in one basic block, and the sanitizer
# build's checks split them (GemmRowPointers.* failed bitwise under clang ASan/UBSan).
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/kernels/gemm_row_pointers.cpp
  PROPERTIES COMPILE_OPTIONS $<IF:$<CXX_COMPILER_ID:Clang>,-ffp-contract=on,-ffp-contract=fast>)
