# auxft_serve: `auxft serve`, the HTTP server and JSON API over the predict +
# personalize pipeline, with the page of serve/page/ compiled in.
# cpp-httplib: Debian's libcpp-httplib-dev ships a compiled libcpp-httplib.so
# whose header must be used with its pkg-config flags (OpenSSL/zlib/brotli
# support changes the classes' layout).
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgcodecs)

file(GLOB AUXFT_SERVE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(auxft_serve STATIC ${AUXFT_SERVE_SOURCES})
include(${PROJECT_SOURCE_DIR}/serve/page/embed_page.cmake)
auxft_embed_page(auxft_serve)
target_include_directories(auxft_serve PUBLIC ${PROJECT_SOURCE_DIR} ${OpenCV_INCLUDE_DIRS})
target_link_libraries(auxft_serve PUBLIC auxft_personalize auxft_export auxft_data auxft_nn PkgConfig::CPP_HTTPLIB
                      nlohmann_json::nlohmann_json ${OpenCV_LIBS} Threads::Threads)
