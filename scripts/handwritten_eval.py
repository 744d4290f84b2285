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
Score a checkpoint on hand-written dialog files against their template dialogs and a control.

    python scripts/handwritten_eval.py ROOT FILE.json... --out runs/hw70 [--checkpoint default]

For each file (a WAY split file of hand-written dialogs for episodes of ROOT's valUnseen, such
as ``dialoc_ros/data/handwritten/seed70/author2_test.json``) it runs ``dialoc eval`` three
times on the same episodes: the root's template dialogs (``--episodes``) and the hand-written
dialogs (``--dialogs``); the swapped control (``--swap-dialogs``) runs once on all the files'
episodes together, so that every building has spots enough to swap among. Hand-written is
compared with template and with swapped, paired (``dialoc compare``: final error, 2000
bootstrap rounds, 95 %); a pooled row takes every file's episodes together. It prints one table
and writes ``OUT/summary.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dialoc_ros.cli import main as dialoc
from dialoc_ros.data.compare import compare_runs
from dialoc_ros.data.scoring import read_predictions
from dialoc_ros.data.way import WayDataset


def _eval(root: Path, checkpoint: str, out: Path, *extra: str) -> Path:
    if not (out / 'predictions.json').is_file():
        code = dialoc(['eval', '--checkpoint', checkpoint, '--data', str(root), '--split',
                       'valUnseen', '--out', str(out), '--quiet', *extra])
        if code:
            raise SystemExit(f'dialoc eval into {out} failed ({code})')
    return out


def _pooled(runs: list[Path], out: Path) -> Path:
    """Write one predictions.json holding every run's predictions (ids are distinct)."""
    merged: dict = {}
    for run in runs:
        merged.update(json.loads((run / 'predictions.json').read_text(encoding='utf-8')))
    out.mkdir(parents=True, exist_ok=True)
    (out / 'predictions.json').write_text(json.dumps(merged) + '\n', encoding='utf-8')
    read_predictions(out / 'predictions.json')        # the merged file reads back
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('root', type=Path)
    p.add_argument('files', type=Path, nargs='+')
    p.add_argument('--out', type=Path, required=True)
    p.add_argument('--checkpoint', default='default')
    args = p.parse_args()
    dataset = WayDataset(args.root)
    records = [json.loads(path.read_text(encoding='utf-8')) for path in args.files]
    every = args.out / 'pooled' / 'dialogs.json'
    every.parent.mkdir(parents=True, exist_ok=True)
    every.write_text(json.dumps([r for file in records for r in file]) + '\n', encoding='utf-8')
    swapped = _eval(args.root, args.checkpoint, args.out / 'pooled' / 'swapped',
                    '--dialogs', str(every), '--swap-dialogs')
    rows, runs = [], {'template': [], 'handwritten': []}
    for path, file in zip(args.files, records):
        base = args.out / path.stem
        done = {'template': _eval(args.root, args.checkpoint, base / 'template',
                                  '--episodes', *[r['episodeId'] for r in file]),
                'handwritten': _eval(args.root, args.checkpoint, base / 'handwritten',
                                     '--dialogs', str(path))}
        for k, v in done.items():
            runs[k].append(v)
        rows.append((path.stem, {**done, 'swapped': swapped}))
    if len(rows) > 1:
        rows.append(('pooled', {**{k: _pooled(v, args.out / 'pooled' / k)
                                   for k, v in runs.items()}, 'swapped': swapped}))
    summary = []
    print(f'{"file":<16}{"n":>4}{"template":>10}{"hand":>7}{"swapped":>9}'
          f'{"hand - template":>26}{"hand - swapped":>26}  (Acc@5 %, points [95 %])')
    for name, done in rows:
        vs_t = compare_runs(dataset, 'valUnseen', done['template'], done['handwritten'])
        vs_s = compare_runs(dataset, 'valUnseen', done['swapped'], done['handwritten'])
        d_t, d_s = vs_t['b_minus_a']['acc_pct']['5'], vs_s['b_minus_a']['acc_pct']['5']
        summary.append({'file': name, 'vs_template': vs_t, 'vs_swapped': vs_s})
        print(f'{name:<16}{vs_t["count"]:>4}{vs_t["a_acc_pct"]["5"]:>10.1f}'
              f'{vs_t["b_acc_pct"]["5"]:>7.1f}{vs_s["a_acc_pct"]["5"]:>9.1f}'
              f'{d_t["mean"]:>+10.1f} [{d_t["low"]:+.1f}, {d_t["high"]:+.1f}]'
              f'{d_s["mean"]:>+10.1f} [{d_s["low"]:+.1f}, {d_s["high"]:+.1f}]')
    (args.out / 'summary.json').write_text(json.dumps(summary, indent=1) + '\n',
                                           encoding='utf-8')


if __name__ == '__main__':
    main()
