# auxft_oracle: the self-supervised oracle (DINOv2 or the built-in one), its
# feature cache (shards, checksums, writer) and the training targets read
# from it. Training-only: inference never links it.
file(GLOB AUXFT_ORACLE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(auxft_oracle STATIC ${AUXFT_ORACLE_SOURCES})
target_include_directories(auxft_oracle PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(auxft_oracle PUBLIC auxft_nn auxft_data auxft_core auxft_dist auxft_util)
