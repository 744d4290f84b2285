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
The cost of one wrong answer: a checkpoint on a clean root and its wrong-answer twin, per eps.

    python scripts/wrong_answer_cost.py --clean ROOT --wrong ROOT_W [--split valUnseen] \
        [--checkpoint default] [--eps 0 0.05 ...] [--decode acc5] [--out FILE.json]

ROOT_W is ROOT written again with ``dialoc synth --wrong-answer-share S`` (same seed and
preset): the same episodes and ground truth, one observer answer with one wrong fact in the
episodes it drew. For every robust-update floor eps (``model.evidence_floor``) it scores both
roots' final predictions and the paired difference, wrong minus clean, with a bootstrap
interval (``scoring.paired_difference``: episodes resampled, 2000 rounds, 95 %), over all
episodes and over those with a wrong answer. The text features are encoded once per root.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

from dialoc_ros.data.facts import BenchmarkFacts
from dialoc_ros.data.scoring import DECODERS, paired_difference, score_episodes
from dialoc_ros.data.way import WayDataset
from dialoc_ros.model import checkpoint
from dialoc_ros.model.dialoc import use_evidence_floor
from dialoc_ros.model.evaluate import build_eval_data, predict, to_predictions
from dialoc_ros.model.text import text_cache_dir, TextEncoder
import numpy as np
import torch


def final_errors(model, config, root: str, split: str, eps_values: list[float], decode: str,
                 limit: int) -> tuple[list[str], dict[float, list[float]]]:
    """Return the episode ids and, per eps, each episode's final error (metres) on ``root``."""
    dataset = WayDataset(root)
    encoder = TextEncoder(config.model.text_encoder, torch.device('cpu'),
                          config.model.text_layers)
    cache = text_cache_dir() / f'text_{encoder.fingerprint}_{split}.pt'
    data = build_eval_data(dataset, split, config, encoder, 'floorplan', True, limit, cache,
                           progress=False, model=model)
    out = {}
    for eps in eps_values:
        use_evidence_floor(model, config, eps)
        beliefs = predict(model, data, torch.device('cpu'), progress=False, decode=decode)
        scores = score_episodes(dataset, data.episodes, to_predictions(beliefs, True), root)
        out[eps] = [s.error_m for s in scores]
    return [e.episode_id for e in data.episodes], out


def acc5(errors: list[float]) -> float:
    """Acc@5 in percent."""
    return round(100.0 * float(np.mean(np.asarray(errors) <= 5.0)), 2)


def main(argv: list[str] | None = None) -> int:
    """Score both roots per eps and print and write the table."""
    p = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    p.add_argument('--clean', required=True)
    p.add_argument('--wrong', required=True)
    p.add_argument('--split', default='valUnseen')
    p.add_argument('--checkpoint', default='default')
    p.add_argument('--eps', type=float, nargs='+', default=[0.0, 0.01, 0.05, 0.1, 0.2])
    p.add_argument('--decode', choices=DECODERS, default='acc5')
    p.add_argument('--limit', type=int, default=0)
    p.add_argument('--out', help='JSON file for the results')
    args = p.parse_args(argv)
    model, config, _ = checkpoint.load(args.checkpoint)
    ids, clean = final_errors(model, config, args.clean, args.split, args.eps, args.decode,
                              args.limit)
    ids_w, wrong = final_errors(model, config, args.wrong, args.split, args.eps, args.decode,
                                args.limit)
    if ids != ids_w:
        print(f'{args.wrong}: not the episodes of {args.clean}', file=sys.stderr)
        return 1
    facts = BenchmarkFacts(args.wrong, args.split)
    hit = [i for i, e in enumerate(ids) if any(t.wrong for t in facts.turns[e])]
    results = {'clean': args.clean, 'wrong': args.wrong, 'split': args.split,
               'checkpoint': args.checkpoint, 'decode': args.decode, 'episodes': len(ids),
               'episodes_with_a_wrong_answer': len(hit), 'per_eps': {}}
    print(f'{args.split}, {len(ids)} episodes ({len(hit)} with a wrong answer), decode '
          f'{args.decode}; Acc@5 % after the last turn; difference wrong - clean [95 % CI]')
    print(f'{"eps":>6} {"clean":>7} {"wrong":>7} {"mean":>7}   all episodes            '
          'episodes with a wrong answer')
    for eps in args.eps:
        a, b = clean[eps], wrong[eps]
        d_all = paired_difference(a, b)['acc_pct']['5']
        d_hit = paired_difference([a[i] for i in hit], [b[i] for i in hit])['acc_pct']['5']
        entry = {'clean_acc5_pct': acc5(a), 'wrong_acc5_pct': acc5(b),
                 'mean_acc5_pct': round((acc5(a) + acc5(b)) / 2, 2),
                 'difference_acc5_pct': d_all, 'difference_acc5_pct_wrong_episodes': d_hit,
                 'clean_le_m': round(float(np.mean(a)), 3),
                 'wrong_le_m': round(float(np.mean(b)), 3)}
        results['per_eps'][str(eps)] = entry
        print(f'{eps:>6g} {entry["clean_acc5_pct"]:>7.2f} {entry["wrong_acc5_pct"]:>7.2f} '
              f'{entry["mean_acc5_pct"]:>7.2f}   {d_all["mean"]:+6.2f} [{d_all["low"]:+6.2f}, '
              f'{d_all["high"]:+6.2f}]   {d_hit["mean"]:+6.2f} [{d_hit["low"]:+6.2f}, '
              f'{d_hit["high"]:+6.2f}]')
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(results, indent=1) + '\n', encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
