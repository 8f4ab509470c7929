# auxft_train: losses, assigner, optimizers, schedules, trainer.
file(GLOB_RECURSE AUXFT_TRAIN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(auxft_train STATIC ${AUXFT_TRAIN_SOURCES})
target_include_directories(auxft_train PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(auxft_train PUBLIC auxft_core auxft_nn auxft_data auxft_oracle auxft_dist)
# sqrt without errno lets the Adam loop vectorize; results are unchanged (IEEE sqrt is exact either way).
set_source_files_properties(optimizer_updates.cpp PROPERTIES COMPILE_OPTIONS -fno-math-errno)
