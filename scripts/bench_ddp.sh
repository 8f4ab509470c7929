#!/usr/bin/env bash
# Scaling numbers of issue 13 (docs/distributed.md, "Scaling"): a data-parallel
# training step of YOLOv8n + Translator as 1 rank x 2 threads and as 2 ranks x
# 1 thread at the same global batch, at 320 (batch 16) and 672 (batch 4), with
# bench/bench_ddp.cpp (forward, backward, wait, exposed all-reduce, Adam ms;
# one JSON line per run), then the parameter count of the communication model.
# Run it on a quiet machine: about 2-3 minutes on 2 idle cores.
#
#   scripts/bench_ddp.sh [BUILD_DIR] [ITERS]        # defaults: build, 3
set -euo pipefail
build=${1:-build}
iters=${2:-3}
bench="$build/bench/bench_ddp"
[ -x "$bench" ] || { echo "bench_ddp.sh: $bench not built (cmake --build $build --target bench_ddp)" >&2; exit 1; }
command -v mpirun > /dev/null || { echo "bench_ddp.sh: mpirun not found (install openmpi-bin)" >&2; exit 1; }
mpi=(mpirun --allow-run-as-root --oversubscribe --bind-to none)
export OMP_WAIT_POLICY=PASSIVE
"$bench" --params
for c in "320 16" "672 4"; do
  set -- $c
  OMP_NUM_THREADS=2 "$bench" --imgsz "$1" --batch "$2" --threads 2 --iters "$iters"
  OMP_NUM_THREADS=1 "${mpi[@]}" -x OMP_NUM_THREADS -x OMP_WAIT_POLICY -np 2 \
    "$bench" --imgsz "$1" --batch "$2" --threads 1 --iters "$iters"
done
