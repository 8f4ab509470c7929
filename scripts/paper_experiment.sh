#!/usr/bin/env bash
# The paper's experiment (issue 11; docs/results.md), from nothing, on this machine:
#   0. render the synthetic world v2 (paper scale), import it as the 31-class YOLO set,
#      train BASE without distillation (it stands in for the COCO-pretrained yolov8n
#      the paper starts from);
#   1. per seed, twins initialised from BASE (`--weights` re-initialises the class branch
#      cv3, as the reference does), same seed and schedule, the reference's augmentation
#      (mosaic, perspective, HSV, flip): DISTILLED (built-in oracle computed online on the
#      augmented batch) and NODISTILL (`--no-distill`);
#   2. the diagnostic: NODISTILL of the first seed frozen, only a Translator trained
#      (`--train-only translator`): separates "a better metric" from "a better backbone";
#   3. evaluation as the reference: `eval fewshot --model DISTILLED --base-model NODISTILL`
#      (last, concat, oracle-single, upper limit from NODISTILL; auxft from DISTILLED),
#      100 episodes, 1 and 5 shots, fine top-1 on the GT query boxes, the R^2 of pooled R1
#      from pooled concat; queries val_crop (light + dark, the reference's default), then
#      val_crop_light and val_crop_dark separately;
#   4. $W/table.csv (row,model,seed,shots,gt_acc,acc,map50_95,map50; val_crop),
#      $W/table_light.csv, $W/table_dark.csv, $W/diagnostic.csv, $W/summary.md.
# Everything goes under runs/paper (AUXFT_PAPER_DIR); the run takes ~25 min on the 2-core
# machine when it is otherwise idle (25 min measured, docs/results.md). Knobs (environment) for smoke runs only:
# AUXFT_PAPER_SEEDS ("1 2"), AUXFT_PAPER_BASE_EPOCHS (7), AUXFT_PAPER_TWIN_EPOCHS (4),
# AUXFT_PAPER_MAX_BATCHES (0 = all), AUXFT_PAPER_EPISODES (100).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
AUXFT=./build/apps/auxft
W=${AUXFT_PAPER_DIR:-runs/paper}
SEEDS=${AUXFT_PAPER_SEEDS:-"1 2"}
BASE_EPOCHS=${AUXFT_PAPER_BASE_EPOCHS:-7}
TWIN_EPOCHS=${AUXFT_PAPER_TWIN_EPOCHS:-4}
MAX_BATCHES=${AUXFT_PAPER_MAX_BATCHES:-0}
EPISODES=${AUXFT_PAPER_EPISODES:-100}
IMGSZ=224   # the smallest multiple of both 32 (YOLOv8) and 14 (the oracle grid)
COMMON=(--imgsz $IMGSZ --batch 4 --workers 2 --max-batches "$MAX_BATCHES" --exist-ok)
START=$(date +%s)
stamp() { echo "== [$(( $(date +%s) - START )) s] $*"; }
mkdir -p "$W/parts"

stamp "0/4 world v2 -> $W/synth, import -> $W/dataset"
$AUXFT data synth --world v2 --scale paper --seed 0 --out "$W/synth" --quiet
$AUXFT data openimages --src "$W/synth/openimages" --out "$W/dataset" --quiet
DATA="$W/dataset/data.yaml"

stamp "0/4 BASE: $BASE_EPOCHS epochs without distillation -> $W/base"
# No mosaic for BASE: it only stands in for a pretrained detector, and 7 epochs of
# mosaic on 1200 images learn nothing (measured: mAP50 0.013 vs 0.89 without).
$AUXFT train --data "$DATA" --no-distill --epochs "$BASE_EPOCHS" --warmup-iters 100 --mosaic 0 \
  --val-period "$BASE_EPOCHS" --seed 0 --out "$W/base" "${COMMON[@]}"
BASE="$W/base/weights/last.safetensors"

for s in $SEEDS; do
  for twin in distilled nodistill; do
    stamp "1/4 seed $s: $twin twin, $TWIN_EPOCHS epochs from BASE -> $W/${twin}_s$s"
    extra=(); [ "$twin" = nodistill ] && extra=(--no-distill)
    $AUXFT train --data "$DATA" --weights "$BASE" --epochs "$TWIN_EPOCHS" --warmup-iters 100 \
      --val-period "$TWIN_EPOCHS" --seed "$s" --out "$W/${twin}_s$s" "${COMMON[@]}" "${extra[@]}"
  done
done

FIRST=${SEEDS%% *}
stamp "2/4 diagnostic: NODISTILL seed $FIRST frozen, Translator only -> $W/frozen_s$FIRST"
$AUXFT train --data "$DATA" --weights "$W/nodistill_s$FIRST/weights/last.safetensors" --train-only translator \
  --epochs "$TWIN_EPOCHS" --warmup-iters 100 --val-period "$TWIN_EPOCHS" --seed "$FIRST" \
  --out "$W/frozen_s$FIRST" "${COMMON[@]}"

evaluate() {  # evaluate MODEL BASE_MODEL TAG SEED FEATURES [extra...]
  local model=$1 base=$2 tag=$3 seed=$4 features=$5; shift 5
  for mode in 3 4 5; do
    $AUXFT eval fewshot --model "$model" --base-model "$base" --dataset synth --root "$W/synth" --shots 1,5 \
      --episodes "$EPISODES" --features "$features" --learner conditional --oracle builtin --query-gt-boxes \
      --val-mode $mode --table-csv "$W/parts/${tag}_m$mode.csv" --seed-tag "$seed" \
      --csv "$W/parts/${tag}_m${mode}_full.csv" --quiet "$@" | tee "$W/parts/${tag}_m$mode.txt"
  done
}
for s in $SEEDS; do
  stamp "3/4 seed $s: evaluation (val_crop, light, dark)"
  evaluate "$W/distilled_s$s/weights/last.safetensors" "$W/nodistill_s$s/weights/last.safetensors" "s$s" "$s" \
    last,concat,auxft,oracle-single --r2-concat
done
stamp "3/4 diagnostic evaluation"
evaluate "$W/frozen_s$FIRST/weights/last.safetensors" "$W/nodistill_s$FIRST/weights/last.safetensors" \
  "frozen_s$FIRST" "$FIRST" auxft,concat --r2-concat

stamp "4/4 tables -> $W"
join_parts() {  # join_parts OUT MODE [TAG_GLOB]
  local out=$1 mode=$2 glob=${3:-s}
  { echo "row,model,seed,shots,gt_acc,acc,map50_95,map50"
    for f in "$W"/parts/${glob}*_m$mode.csv; do tail -n +2 "$f"; done; } > "$out.tmp"
  mv "$out.tmp" "$out"
}
join_parts "$W/table.csv" 3
join_parts "$W/table_light.csv" 4
join_parts "$W/table_dark.csv" 5
join_parts "$W/diagnostic.csv" 3 frozen_s
scripts/paper_summary.sh "$W" > "$W/summary.md.tmp" && mv "$W/summary.md.tmp" "$W/summary.md"
cat "$W/summary.md"
stamp "done: $W/table.csv, $W/summary.md"
