# auxft_dist: the process group of a data-parallel launch (MPI COMM_WORLD
# under mpirun, one process otherwise). MPI is optional: AUXFT_MPI (ON when
# found) links OpenMPI and defines AUXFT_WITH_MPI; without it every
# collective is the one-process no-op.
add_library(auxft_dist STATIC process_group.cpp)
target_include_directories(auxft_dist PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(auxft_dist PUBLIC auxft_util)
if(AUXFT_MPI AND MPI_CXX_FOUND)
  target_link_libraries(auxft_dist PUBLIC MPI::MPI_CXX)
  target_compile_definitions(auxft_dist PUBLIC AUXFT_WITH_MPI)
endif()
