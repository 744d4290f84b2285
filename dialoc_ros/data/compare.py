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
Paired comparison of two prediction files on the episodes they share, with bootstrap intervals.

Two runs on the same ground truth (two models, two decodes, template against hand-written
dialogs of the same spots, a clean root against its one-wrong-answer twin) are compared episode
by episode: each run's final error against the split's final location, then the difference of
LE and Acc@k with :func:`dialoc_ros.data.scoring.paired_difference`. Data layer: no torch, no
rclpy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dialoc_ros.data.scoring import (
    ACC_THRESHOLDS_M, paired_difference, Prediction, read_predictions, score_episodes)
from dialoc_ros.data.way import WayDataset, WayFormatError


def _predictions_path(path: Path | str) -> Path:
    """Return the predictions file of a run folder (or the file itself)."""
    path = Path(path)
    return path / 'predictions.json' if path.is_dir() else path


def compare_runs(dataset: WayDataset, split: str, run_a: Path | str, run_b: Path | str,
                 rounds: int = 2000) -> dict[str, Any]:
    """
    Compare the predictions of ``run_b`` against ``run_a`` on the episodes both predicted.

    Each run is a folder with ``predictions.json`` or the file; both are scored against the
    final locations of ``split`` of ``dataset``. Raises :class:`WayFormatError` when the two
    share no episode of the split.
    """
    paths = [_predictions_path(run_a), _predictions_path(run_b)]
    preds = [read_predictions(p) for p in paths]
    episodes = {e.episode_id: e for e in dataset.episodes(split)}
    for path, pred in zip(paths, preds):
        unknown = sorted(set(pred) - set(episodes))
        if unknown:
            raise WayFormatError(f'{path}: episodes {", ".join(unknown[:5])} are not in '
                                 f'{split} of {dataset.root}')
    shared = [episodes[i] for i in episodes if i in preds[0] and i in preds[1]]
    if not shared:
        raise WayFormatError(f'{paths[0]} and {paths[1]}: no episode of {split} in common')
    # The final answer only: a run of other dialogs (a swapped control, hand-written ones) has
    # other turn counts than the split's dialogs, and the final error is what is compared.
    errors = [[s.error_m for s in score_episodes(
        dataset, shared, {e.episode_id: Prediction(p[e.episode_id].viewpoint) for e in shared},
        str(path))] for path, p in zip(paths, preds)]
    acc = [{str(k): round(100.0 * sum(v <= k for v in e) / len(e), 2) for k in ACC_THRESHOLDS_M}
           for e in errors]
    le = [round(sum(e) / len(e), 3) for e in errors]
    return {'split': split, 'a': str(paths[0]), 'b': str(paths[1]), 'count': len(shared),
            'a_le_m': le[0], 'b_le_m': le[1], 'a_acc_pct': acc[0], 'b_acc_pct': acc[1],
            'b_minus_a': paired_difference(errors[0], errors[1], rounds=rounds)}


def format_comparison(result: dict[str, Any], k_m: int = 5) -> str:
    """Two lines: each run's LE and Acc@k, then b minus a with its interval."""
    d = result['b_minus_a']
    acc = d['acc_pct'][str(k_m)]
    return '\n'.join([
        f'{result["count"]} episodes of {result["split"]} in common',
        f'  a {result["a"]}: LE {result["a_le_m"]:.2f} m, Acc@{k_m} '
        f'{result["a_acc_pct"][str(k_m)]:.1f} %',
        f'  b {result["b"]}: LE {result["b_le_m"]:.2f} m, Acc@{k_m} '
        f'{result["b_acc_pct"][str(k_m)]:.1f} %',
        f'  b - a: Acc@{k_m} {acc["mean"]:+.1f} points [{acc["low"]:+.1f}, {acc["high"]:+.1f}], '
        f'LE {d["le_m"]["mean"]:+.2f} m [{d["le_m"]["low"]:+.2f}, {d["le_m"]["high"]:+.2f}] '
        f'({d["level_pct"]:.0f} % bootstrap, {d["rounds"]} rounds)'])
