#!/usr/bin/env bash
# Rebuild the bundled DiaLoc-e checkpoint from scratch (about 40 minutes on a 2-core CPU):
# the default synthetic benchmark with seed 0, the tiny-cpu preset (both map styles mixed),
# then copy the best checkpoint (selected on valUnseen Acc@5) into the package.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -f data/synth0/summary.json ] || .venv/bin/dialoc synth --out data/synth0 --seed 0
.venv/bin/dialoc train --preset tiny-cpu --data data/synth0 --out runs/dialoc_e_tiny_cpu "$@"
mkdir -p dialoc_ros/checkpoints
cp runs/dialoc_e_tiny_cpu/best.pt dialoc_ros/checkpoints/dialoc_e_tiny_cpu.pt
echo "bundled: dialoc_ros/checkpoints/dialoc_e_tiny_cpu.pt"
