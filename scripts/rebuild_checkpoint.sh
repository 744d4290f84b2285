#!/usr/bin/env bash
# Rebuild the bundled DiaLoc-e checkpoint from scratch. On a 2-core CPU without native bf16
# (AVX2 only) everything runs in fp32: a frozen-encoder epoch takes about 7 minutes, so the
# training takes about 106 minutes and the fp32 pre-training several hours. With native bf16
# an epoch took 3.6 minutes and the pre-training 12.
#   1. the default synthetic benchmark with seed 0 (skipped when data/synth0 exists);
#   2. map-only pre-training of the ViT on 1500 other synthetic buildings (skipped when
#      runs/pretrain_maps/vit.pt exists);
#   3. tiny-cpu training from those weights, both map styles mixed, the ViT's weights frozen
#      (train.encoder_lr_scale=0), 15 epochs, training seed 0, then the best checkpoint
#      (seed-0 valUnseen Acc@5) into the package.
# Extra arguments go to `dialoc train` and win over the ones above, e.g. --set train.seed=1.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -f data/synth0/summary.json ] || .venv/bin/dialoc synth --out data/synth0 --seed 0
[ -f runs/pretrain_maps/vit.pt ] || .venv/bin/dialoc pretrain --preset tiny-cpu --out runs/pretrain_maps
.venv/bin/dialoc train --preset tiny-cpu --data data/synth0 --out runs/dialoc_e_tiny_cpu \
  --set model.vit_weights=runs/pretrain_maps/vit.pt --set train.encoder_lr_scale=0 \
  --set train.epochs=15 --set train.seed=0 "$@"
mkdir -p dialoc_ros/checkpoints
cp runs/dialoc_e_tiny_cpu/best.pt dialoc_ros/checkpoints/dialoc_e_tiny_cpu.pt
echo "bundled: dialoc_ros/checkpoints/dialoc_e_tiny_cpu.pt"
