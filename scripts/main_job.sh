#!/usr/bin/env bash
# The main job on the built-in default data, from a fresh machine:
#   1. set up (apt, only what is missing) and build;
#   2. render the small synthetic benchmark (OpenImages layout + POD layout);
#   3. import it as the AuXFT 31-class YOLO dataset;
#   4. cache the built-in oracle's features (no weights needed);
#   5. train YOLOv8n + the 3x3 Translator with distillation;
# then print where the results are. Everything goes under runs/main/ (override
# with AUXFT_MAIN_DIR); extra arguments are passed to `auxft train`.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
AUXFT=./build/apps/auxft
WORK=${AUXFT_MAIN_DIR:-runs/main}
IMGSZ=224   # the smallest size that is a multiple of both 32 (YOLOv8) and 14 (the oracle grid)
mkdir -p "$WORK"
echo "== 1/4 synthetic benchmark -> $WORK/synth"
$AUXFT data synth --out "$WORK/synth" --scale small --seed 0
echo "== 2/4 OpenImages import -> $WORK/dataset"
$AUXFT data openimages --src "$WORK/synth/openimages" --out "$WORK/dataset"
echo "== 3/4 built-in oracle cache -> $WORK/oracle_cache"
$AUXFT cache-oracle --data "$WORK/dataset/data.yaml" --oracle builtin --imgsz $IMGSZ --out "$WORK/oracle_cache"
echo "== 4/4 training with distillation -> $WORK/train"
$AUXFT train --data "$WORK/dataset/data.yaml" --oracle-cache "$WORK/oracle_cache" --imgsz $IMGSZ \
  --epochs 40 --batch 4 --warmup-iters 100 --val-period 5 --translator 3x3 --out "$WORK/train" --exist-ok "$@"
echo
echo "Results: $WORK/train/results.csv, $WORK/train/results.png, $WORK/train/weights/{last,best}.safetensors"
echo "Personalization set (POD layout): $WORK/synth/pod"
