#!/usr/bin/env bash
# Rebuild the bundled DiaLoc-e checkpoint from scratch (about 50 minutes on a 2-core CPU with
# native bf16; on an AVX2-only CPU it runs in fp32, and a frozen-encoder epoch takes about
# 7 minutes instead of 3.6):
#   1. the default synthetic benchmark with seed 0 (skipped when data/synth0 exists);
#   2. map-only pre-training of the ViT on 1500 other synthetic buildings (12 minutes);
#   3. tiny-cpu training from those weights, both map styles mixed, the ViT's weights frozen
#      (train.encoder_lr_scale=0), training seed 1 (37 minutes), then the best checkpoint
#      (valUnseen Acc@5) into the package.
# Extra arguments go to `dialoc train` and win over the ones above, e.g. --set train.seed=0.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -f data/synth0/summary.json ] || .venv/bin/dialoc synth --out data/synth0 --seed 0
[ -f runs/pretrain_maps/vit.pt ] || .venv/bin/dialoc pretrain --preset tiny-cpu --out runs/pretrain_maps
.venv/bin/dialoc train --preset tiny-cpu --data data/synth0 --out runs/dialoc_e_tiny_cpu \
  --set model.vit_weights=runs/pretrain_maps/vit.pt --set train.encoder_lr_scale=0 \
  --set train.seed=1 "$@"
mkdir -p dialoc_ros/checkpoints
cp runs/dialoc_e_tiny_cpu/best.pt dialoc_ros/checkpoints/dialoc_e_tiny_cpu.pt
echo "bundled: dialoc_ros/checkpoints/dialoc_e_tiny_cpu.pt"
