# auxft_util: small utilities: atomic file writes (and the skip-if-same
# variant) with the test fault hook, stale temp-file cleanup, the run-folder
# incrementer (run_dir.h), the thread-count bound (threads.h), number parsing
# with named errors (parse.h), the progress bar, and sha256 (OpenSSL's
# libcrypto). May include nothing else of the project (docs/design.md).
file(GLOB AUXFT_UTIL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
find_package(OpenSSL REQUIRED COMPONENTS Crypto)
add_library(auxft_util STATIC ${AUXFT_UTIL_SOURCES})
target_include_directories(auxft_util PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(auxft_util PUBLIC OpenSSL::Crypto)
