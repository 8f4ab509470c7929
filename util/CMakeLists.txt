# auxft_util: small dependency-free utilities (the standard library only):
# atomic file writes (and the skip-if-same variant) with the test fault hook,
# stale temp-file cleanup, the run-folder incrementer (run_dir.h), the
# thread-count bound (threads.h), number parsing with named errors (parse.h),
# the progress bar and sha256. May include nothing else (docs/design.md).
file(GLOB AUXFT_UTIL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(auxft_util STATIC ${AUXFT_UTIL_SOURCES})
target_include_directories(auxft_util PUBLIC ${PROJECT_SOURCE_DIR})
