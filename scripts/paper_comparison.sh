#!/usr/bin/env bash
# The paper's main comparison at one matched budget (issue 40, item 7): DiaLoc-e, DiaLoc-i and
# single-shot LingUNet trained from scratch on the same dialogs (the first 4000 of the seed-107
# mixture: eight building families, five map styles, three wordings), for the same steps
# (EPOCHS epochs of 250 batches of 16), with the same training seed, schedule and selection
# set; then `dialoc tables` scores them on one fresh root, paired, under argmax and acc5.
# The two DiaLoc models share the frozen pre-trained ViT and the bundled checkpoint's room and
# object readers (model.room_reader=default); LingUNet reads the same map and dialog but its
# architecture takes no room facts. This is a matched short budget (about 15 minutes a model on
# 2 cores at EPOCHS=2), not the bundled model's ten stages.
#   [TRAIN_SEED=20] [OUT=runs/paper] scripts/paper_comparison.sh [SEED [EPOCHS]]
# SEED: the fresh root's seed (default 114); TRAIN_SEED: the training seed of all three.
set -euo pipefail
cd "$(dirname "$0")/.."
SEED=${1:-114}
EPOCHS=${2:-2}
TRAIN_SEED=${TRAIN_SEED:-20}
OUT=${OUT:-runs/paper}
VIT=${VIT:-runs/vit_from_bundled/vit.pt}
scripts/frozen_vit.sh "$VIT"
scripts/mixture_data.sh train107 fam74w "fam$SEED"
# train OUT [--set ...]: one model of the comparison.
train() {
  local out=$1
  shift
  .venv/bin/dialoc train --preset tiny-cpu-bayes --data data/train107 --out "$out" \
    --set train.epochs="$EPOCHS" --set train.train_limit=4000 --set train.seed="$TRAIN_SEED" \
    --set train.paraphrase_p=0 --set train.select_root=data/fam74w --set train.val_limit=60 \
    --set train.select_decode=acc5 --set train.threads=2 \
    --set train.map_style=mixed:floorplan,occupancy,slam,grey,mono "$@"
}
rooms=(--set model.vit_weights="$VIT" --set model.room_facts=true --set model.room_types=true
  --set model.room_objects=true --set model.room_reader=default
  --set model.room_object_reader=default --set train.evidence_weight=1.0)
train "$OUT/dialoc_e" "${rooms[@]}"
train "$OUT/dialoc_i" "${rooms[@]}" --set model.mode=i
train "$OUT/lingunet" --set model.accumulate=state --set model.arch=lingunet \
  --set model.mode=single
for decode in argmax acc5; do
  .venv/bin/dialoc tables --runs "$OUT/lingunet" "$OUT/dialoc_e" "$OUT/dialoc_i" \
    --data "data/fam$SEED" --decode "$decode" --out "$OUT/tables_${decode}_$SEED"
done
