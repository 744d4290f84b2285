# Copyright 2026 dialoc_ros developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
Score a checkpoint trained as a diagnostic handed the generator's facts: map and/or turn facts.

    python scripts/oracle_map_facts.py --checkpoint RUN/best.pt --data ROOT --split valUnseen \
        --out DIR [--decode acc5 ...] [--limit N] [--threads N]

It writes what ``dialoc eval`` writes (``predictions.json``, ``metrics.json`` with the
ceiling's breakdown, per decode rule), but every belief is made with what the checkpoint was
trained with: the root's per-cell facts written into the map tokens
(``train.oracle_map_facts``), each turn's planned facts written into its text tokens
(``train.oracle_turn_facts``), or both. Its figures bound what a perfect reading of the map, of
the words, or of both would give that fusion; they are not a localizer's, and every command
that localizes refuses such a checkpoint. ROOT must be a synthetic root (its ``summary.json``
and ``facts/``).
"""

from __future__ import annotations

import argparse
import sys

from dialoc_ros.data.way import WayDataset
from dialoc_ros.model import checkpoint
from dialoc_ros.model.data import MapStore
from dialoc_ros.model.evaluate import evaluate
from dialoc_ros.model.text import text_cache_dir
from dialoc_ros.model.train import oracle_inputs
import torch


def score(path: str, root: str, split: str, out: str, decodes: list[str], limit: int = 0,
          progress: bool = True):
    """Evaluate the oracle checkpoint ``path`` on ``root``'s ``split``; return the metrics."""
    model, config, meta = checkpoint.load(path, oracle=True)
    maps = MapStore(WayDataset(root), model.input_hw)
    try:
        map_extra, text_extra_for = oracle_inputs(model, config, meta, root, split, maps)
    except checkpoint.CheckpointError as e:
        raise checkpoint.CheckpointError(f'checkpoint {path}: {e}') from None
    return evaluate(model, config, root, split, out, device='cpu', limit=limit,
                    cache_dir=text_cache_dir(), progress=progress,
                    decode=decodes[0] if len(decodes) == 1 else decodes, maps=maps,
                    map_extra=map_extra, text_extra_for=text_extra_for)


def main(argv: list[str] | None = None) -> int:
    """Parse the command line and score."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--checkpoint', required=True)
    parser.add_argument('--data', required=True)
    parser.add_argument('--split', default='valUnseen')
    parser.add_argument('--out', required=True)
    parser.add_argument('--decode', nargs='+', default=['acc5'],
                        choices=['argmax', 'acc5', 'le'])
    parser.add_argument('--limit', type=int, default=0)
    parser.add_argument('--threads', type=int, default=0)
    args = parser.parse_args(argv)
    if args.threads:
        torch.set_num_threads(args.threads)
    try:
        score(args.checkpoint, args.data, args.split, args.out,
              list(dict.fromkeys(args.decode)), args.limit)
    except (checkpoint.CheckpointError, ValueError, OSError) as e:
        print(f'error: {e}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
