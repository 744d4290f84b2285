#!/usr/bin/env bash
# Write the pre-trained map encoder (ViT) as it was before any fine-tuning: the one inside the
# checkpoint bundled at commit COMMIT (default 8a01682), whose recipe froze it; read with git
# show, so a full clone is needed. Used by rebuild_checkpoint.sh and paper_comparison.sh.
#   scripts/frozen_vit.sh OUT.pt [COMMIT]
set -euo pipefail
cd "$(dirname "$0")/.."
out=$1
from=${2:-8a01682}
[ -f "$out" ] && exit 0
mkdir -p "$(dirname "$out")"
frozen=$(mktemp)
trap 'rm -f "$frozen"' EXIT
git show "$from:dialoc_ros/checkpoints/dialoc_e_tiny_cpu.pt" > "$frozen"
.venv/bin/python - "$frozen" "$out" <<'PY'
import sys

import torch

from dialoc_ros.model import checkpoint

state = checkpoint.read(sys.argv[1])['model']
torch.save({k[4:]: v for k, v in state.items() if k.startswith('vit.')}, sys.argv[2])
PY
