# Benchmarks (not part of ctest). bench_core: GEMM and conv2d throughput.
add_executable(bench_core bench_core.cpp)
target_link_libraries(bench_core PRIVATE auxft_core)
# bench_oracle: DINOv2 ViT-S/14 images/s at 672 and the built-in oracle's ms/image.
add_executable(bench_oracle bench_oracle.cpp)
target_link_libraries(bench_oracle PRIVATE auxft_oracle)
# bench_yolo: YOLOv8 eval ms/image at 640 and train fwd+bwd ms/image at 672 x4, next to PyTorch.
add_executable(bench_yolo bench_yolo.cpp)
target_link_libraries(bench_yolo PRIVATE auxft_nn)
target_compile_definitions(bench_yolo PRIVATE AUXFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# bench_train: a training step (forward + backward + Adam) ms/image with and without the Translator, next to PyTorch.
add_executable(bench_train bench_train.cpp)
target_link_libraries(bench_train PRIVATE auxft_train)
target_compile_definitions(bench_train PRIVATE AUXFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# bench_optimizer: Adam / AdamW / SGD step and EMA update ms on YOLOv8n's parameters.
add_executable(bench_optimizer bench_optimizer.cpp)
target_link_libraries(bench_optimizer PRIVATE auxft_train)
