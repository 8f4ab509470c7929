# Benchmarks (not part of ctest). bench_core: GEMM and conv2d throughput.
add_executable(bench_core bench_core.cpp)
target_link_libraries(bench_core PRIVATE auxft_core)
