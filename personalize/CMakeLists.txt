# auxft_personalize: DDFP, few-shot learners, prototype store, episodic evaluation.
file(GLOB AUXFT_PERSONALIZE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(auxft_personalize STATIC ${AUXFT_PERSONALIZE_SOURCES})
target_include_directories(auxft_personalize PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(auxft_personalize PUBLIC auxft_export auxft_train auxft_datasets auxft_data auxft_nn)
