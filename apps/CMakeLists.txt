# The auxft CLI: apps/main.cpp plus one apps/cmd_*.cpp per command group.
file(GLOB AUXFT_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_executable(auxft ${AUXFT_APP_SOURCES})
target_link_libraries(auxft PRIVATE auxft_core)
target_include_directories(auxft PRIVATE ${PROJECT_SOURCE_DIR})
