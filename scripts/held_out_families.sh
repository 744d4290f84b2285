#!/usr/bin/env bash
# Score a checkpoint on the building families no training mixture has (ring, comb; see
# dialoc_ros/data/synth/families.py, HELD_OUT_FAMILIES): for each SEED, a fresh root of 240
# valUnseen episodes on 16 buildings, scored in floor plans, occupancy and lidar-SLAM maps, acc5,
# after the last turn, then `dialoc report` per family and style against the ceiling. Each seed
# scored is retired from evaluation (docs/selection-2026-12-16.md).
#   [CHECKPOINT=default] [OUT=runs/held] scripts/held_out_families.sh SEED...
set -euo pipefail
cd "$(dirname "$0")/.."
[ $# -ge 1 ] || { echo "scripts/held_out_families.sh: name at least one fresh SEED" >&2; exit 2; }
CHECKPOINT=${CHECKPOINT:-default}
OUT=${OUT:-runs/held}
STYLES=(floorplan occupancy slam)
FAMILIES=$(.venv/bin/python -c 'from dialoc_ros.data.synth.families import HELD_OUT_FAMILIES as f
print(",".join(f))')
for seed in "$@"; do
  root=data/held$seed
  [ -f "$root/summary.json" ] || .venv/bin/dialoc synth --out "$root" --seed "$seed" --preset small \
    --val-unseen-buildings 16 --val-unseen-episodes 240 --families "$FAMILIES" \
    --map-styles "$(IFS=,; echo "${STYLES[*]}")" --quiet > /dev/null
  runs=()
  for style in "${STYLES[@]}"; do
    run=$OUT/${seed}_$style
    .venv/bin/dialoc eval --checkpoint "$CHECKPOINT" --data "$root" --split valUnseen \
      --map-style "$style" --out "$run" --quiet > /dev/null
    runs+=("$run")
  done
  .venv/bin/dialoc report --data "$root" "${runs[@]}"
done
