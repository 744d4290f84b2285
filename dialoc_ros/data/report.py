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
The generalization report: Acc@5 and share of the ceiling per building family and map style.

It reads evaluation runs (``dialoc eval`` output folders: ``predictions.json`` and
``metrics.json``, whose ``split`` and ``map_style`` it takes) of one synthetic benchmark root,
groups their episodes by the scan's family (``facts/scans.json``) and by the run's map style,
and scores each group against the ceiling (:mod:`dialoc_ros.data.ceiling`): the model's Acc@5
after the last turn, the ceiling's, and their ratio.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Mapping, Sequence

from dialoc_ros.data.ceiling import _acc, oracle_predictions
from dialoc_ros.data.facts import BenchmarkFacts
from dialoc_ros.data.scoring import read_predictions, score_episodes
from dialoc_ros.data.way import WayDataset, WayFormatError

ALL = 'all'


def _row(model: Sequence[float], ceiling: Sequence[float]) -> dict[str, Any]:
    acc, top = _acc(list(model)), _acc(list(ceiling))
    return {'episodes': len(model), 'acc5_pct': acc, 'ceiling_acc5_pct': top,
            'share_of_ceiling': round(acc / top, 4) if acc is not None and top else None}


def run_report(dataset: WayDataset, run: Path | str) -> dict[str, Any]:
    """
    Group one evaluation run's final errors, and the ceiling's, by the scans' families.

    Returns ``{'split', 'map_style', 'floors', 'families': {family: row}}`` where a row has
    episodes, acc5_pct, ceiling_acc5_pct and share_of_ceiling, and family ``all`` pools them. A
    run made with the floor unknown (``dialoc eval --floors all``, its metrics hold a floor
    report) is read against the ceiling that is not told the floor either.
    """
    run = Path(run)
    metrics_path, predictions_path = run / 'metrics.json', run / 'predictions.json'
    for path in (metrics_path, predictions_path):
        if not path.is_file():
            raise WayFormatError(f'{run}: no {path.name}; expected a `dialoc eval` output folder')
    metrics = json.loads(metrics_path.read_text(encoding='utf-8'))
    split, style = metrics.get('split'), metrics.get('map_style', '?')
    if not split:
        raise WayFormatError(f'{metrics_path}: no "split"; expected `dialoc eval` metrics')
    predictions = read_predictions(predictions_path)
    facts = BenchmarkFacts(dataset.root, split)
    episodes = [e for e in dataset.episodes(split) if e.episode_id in predictions]
    if len(episodes) != len(predictions):
        raise WayFormatError(f'{predictions_path}: {len(predictions) - len(episodes)} '
                             f'predictions for episodes not in {split} of {dataset.root}')
    scores = score_episodes(dataset, episodes, predictions, str(predictions_path))
    floors = 'all' if 'floors' in metrics else 'given'
    oracle = score_episodes(dataset, episodes,
                            oracle_predictions(dataset, episodes, facts, floors), 'ceiling')
    groups: dict[str, tuple[list[float], list[float]]] = {}
    for e, s, o in zip(episodes, scores, oracle):
        for family in (facts.family.get(e.scan, 'hallway'), ALL):
            model, ceiling = groups.setdefault(family, ([], []))
            model.append(s.error_m)
            ceiling.append(o.error_m)
    order = sorted(k for k in groups if k != ALL) + [ALL]
    return {'run': str(run), 'split': split, 'map_style': style, 'floors': floors,
            'families': {k: _row(*groups[k]) for k in order}}


def generalization_report(data_root: Path | str, runs: Sequence[Path | str]) -> dict[str, Any]:
    """Return :func:`run_report` of every run and, per family, a pool over the runs' styles."""
    dataset = WayDataset(data_root)
    reports = [run_report(dataset, r) for r in runs]
    splits = {r['split'] for r in reports}
    if len(splits) > 1:
        raise WayFormatError(f'runs of different splits ({", ".join(sorted(splits))}): report '
                             'one split at a time')
    return {'data': str(data_root), 'split': splits.pop() if splits else None, 'runs': reports}


def format_report(report: Mapping[str, Any]) -> str:
    """Format the report as one table: a row per map style and family."""
    lines = [f'Acc@5 and share of the ceiling per family and map style, {report["split"]} of '
             f'{report["data"]} (final turn, 5 m)',
             f'{"map style":<12}{"family":<12}{"episodes":>9}{"Acc@5":>8}{"ceiling":>9}'
             f'{"share":>8}']

    def cell(v: float | None, pct: bool = True) -> str:
        return '-' if v is None else (f'{v:.1f}' if pct else f'{100 * v:.0f}%')

    for run in report['runs']:
        style = run['map_style'] + ('*' if run.get('floors') == 'all' else '')
        for family, row in run['families'].items():
            lines.append(f'{style:<12}{family:<12}{row["episodes"]:>9}'
                         f'{cell(row["acc5_pct"]):>8}{cell(row["ceiling_acc5_pct"]):>9}'
                         f'{cell(row["share_of_ceiling"], False):>8}')
    if any(run.get('floors') == 'all' for run in report['runs']):
        lines.append('* the floor unknown (--floors all): read against the ceiling not told it')
    return '\n'.join(lines)
