# Benchmarks (not part of ctest). bench_core: GEMM and conv2d throughput.
add_executable(bench_core bench_core.cpp)
target_link_libraries(bench_core PRIVATE auxft_core)
# The benches that compare with PyTorch share bench_torch.h (subprocess, JSON, tcmalloc, --threads lists).
# bench_oracle: DINOv2 ViT-S/14 ms/image at 672 next to a torch ViT (bench/ref/vit_ref.py), the built-in oracle.
add_executable(bench_oracle bench_oracle.cpp)
target_link_libraries(bench_oracle PRIVATE auxft_oracle)
target_compile_definitions(bench_oracle PRIVATE AUXFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# bench_yolo: YOLOv8 eval ms/image at 640 (eager and the frozen runtime) and train fwd+bwd at 672 x4, next to PyTorch.
add_executable(bench_yolo bench_yolo.cpp)
target_link_libraries(bench_yolo PRIVATE auxft_export auxft_nn)
target_compile_definitions(bench_yolo PRIVATE AUXFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# bench_train: a training step (forward + backward + Adam) ms/image with and without the Translator, next to PyTorch;
# --sweep: the cost table (batch 1-16 at 320, imgsz 224-672 at batch 4).
add_executable(bench_train bench_train.cpp)
target_link_libraries(bench_train PRIVATE auxft_train)
target_compile_definitions(bench_train PRIVATE AUXFT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# bench_optimizer: Adam / AdamW / SGD step and EMA update ms on YOLOv8n's parameters.
add_executable(bench_optimizer bench_optimizer.cpp)
target_link_libraries(bench_optimizer PRIVATE auxft_train)
# bench_ddp (run under mpirun): a data-parallel training step, forward / backward / exposed all-reduce / Adam ms per rank layout.
add_executable(bench_ddp bench_ddp.cpp)
target_link_libraries(bench_ddp PRIVATE auxft_train)
# bench_serve (issue 16): `auxft serve` detect / enroll ms per 640x480 image over loopback HTTP (docs/serve.md).
# Runs the auxft binary as a child process (--auxft); it links no server code.
add_executable(bench_serve bench_serve.cpp)
target_link_libraries(bench_serve PRIVATE auxft_export auxft_nn)
