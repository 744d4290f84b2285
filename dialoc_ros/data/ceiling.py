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
The synthetic benchmark's ceiling, and the figures that read a model against it.

After every turn the benchmark knows the *consistent set*: the waypoints of the given floor where
everything said so far holds (:mod:`dialoc_ros.data.facts`). No locator can tell those apart
from the dialog, so answering the set's geodesic medoid (the waypoint with the least summed
graph distance to the others) is what the dialog allows: the oracle baseline, the benchmark's
ceiling. It reads the facts; a model never does.

:func:`ceiling_report` compares predictions with it: the share of the ceiling's Acc@5, Acc@5
by whether the observer stands in a room or in the hallway, the right-room and right-room-type
rates, how often an episode found within 5 m is lost again, and the Acc@5 change a turn makes
by the kind of fact it added.
"""

from __future__ import annotations

from typing import Any, Mapping, Sequence

from dialoc_ros.data.facts import BenchmarkFacts, FACT_GROUPS
from dialoc_ros.data.floors import FLOOR_SELECTIONS
from dialoc_ros.data.scoring import EpisodeScore, Prediction, score_episodes
from dialoc_ros.data.way import Episode, ScanNodes, WayDataset
import numpy as np

FOUND_M = 5.0


def medoid(nodes: ScanNodes, viewpoints: Sequence[str]) -> str:
    """Return the geodesic medoid of ``viewpoints`` (ties: the first in the given order)."""
    idx = np.array([nodes.index[vp] for vp in viewpoints])
    geo = nodes.geodesic_m[np.ix_(idx, idx)]
    finite = np.isfinite(geo)
    penalty = 2 * geo[finite].max() if finite.any() else 1.0
    return viewpoints[int(np.argmin(np.where(finite, geo, penalty).sum(1)))]


def oracle_predictions(dataset: WayDataset, episodes: Sequence[Episode],
                       facts: BenchmarkFacts, floors: str = 'given') -> dict[str, Prediction]:
    """
    Per-turn medoids of the consistent sets, in the submission format.

    ``floors`` 'given': the set on the observer's floor; 'all': the set on every floor of the
    building, its medoid by geodesic distance across floors (by the stairs), the ceiling of a
    locator that is not told the floor. A turn whose set is empty (it cannot be, for a
    benchmark written by the generator, but a hand-edited file may) answers the medoid of the
    whole floor (of the building, with 'all'). Raises
    :class:`~dialoc_ros.data.facts.FactsMismatch` when the facts do not fit the episodes'
    dialogs (an episode missing, another number of turns).
    """
    if floors not in FLOOR_SELECTIONS:
        raise ValueError(f'floors {floors!r}: expected {" or ".join(FLOOR_SELECTIONS)}')
    facts.check(episodes)
    out = {}
    for e in episodes:
        nodes = dataset.scan_nodes(e.scan)
        turns = []
        for t in range(e.num_turns):
            floor = e.turn_location(t).floor
            said = facts.turns[e.episode_id][t].consistent if floors == 'all' else \
                facts.consistent_on_floor(e.episode_id, t, floor)
            vps = [vp for vp in said if vp in nodes.index]
            if not vps:
                vps = list(nodes.viewpoints) if floors == 'all' else \
                    [nodes.viewpoints[i] for i in nodes.on_floor(floor)]
            turns.append(medoid(nodes, vps))
        out[e.episode_id] = Prediction(turns[-1], turns)
    return out


def _acc(errors: Sequence[float]) -> float | None:
    return round(100.0 * float(np.mean(np.asarray(errors) <= FOUND_M)), 2) if errors else None


def per_turn_acc5(scores: Sequence[EpisodeScore]) -> list[float | None]:
    """Acc@5 (%) after each turn index, over the episodes that have that turn."""
    longest = max((s.num_turns for s in scores), default=0)
    return [_acc([s.turn_errors_m[t] for s in scores if s.num_turns > t])
            for t in range(longest)]


def ceiling_report(dataset: WayDataset, episodes: Sequence[Episode],
                   predictions: Mapping[str, Prediction], facts: BenchmarkFacts,
                   floors: str = 'given') -> dict[str, Any]:
    """
    Read ``predictions`` (one viewpoint per turn) against the ceiling; plain data for JSON.

    Acc figures are percentages within 5 m, after the last turn unless named per turn. The
    ceiling is told the floor as the predictions were (``floors``, :func:`oracle_predictions`).
    """
    scores = score_episodes(dataset, episodes, predictions, 'ceiling')
    oracle = score_episodes(dataset, episodes,
                            oracle_predictions(dataset, episodes, facts, floors), 'oracle')
    by_id = {e.episode_id: e for e in episodes}
    model_acc = _acc([s.error_m for s in scores])
    ceiling_acc = _acc([s.error_m for s in oracle])
    report: dict[str, Any] = {
        'episodes': len(scores), 'floors': floors,
        'acc5_pct': model_acc, 'ceiling_acc5_pct': ceiling_acc,
        'share_of_ceiling': round(model_acc / ceiling_acc, 4) if ceiling_acc else None,
        'ceiling_le_m': round(float(np.mean([s.error_m for s in oracle])), 4),
        'per_turn': {'acc5_pct': per_turn_acc5(scores), 'ceiling_acc5_pct': per_turn_acc5(oracle)},
    }
    # Where the observer stands after the last turn: a room or the hallway.
    where: dict[str, list[EpisodeScore]] = {'room': [], 'hallway': []}
    right_room = right_type = 0
    for s in scores:
        e = by_id[s.episode_id]
        truth = facts.room(e.scan, e.final.viewpoint)
        where['hallway' if truth.is_hallway else 'room'].append(s)
        guess = facts.room(e.scan, predictions[s.episode_id].viewpoint)
        right_room += (guess.floor, guess.index) == (truth.floor, truth.index)
        right_type += guess.room_type == truth.room_type
    report['by_location'] = {
        name: {'episodes': len(group), 'acc5_pct': _acc([s.error_m for s in group]),
               'acc5_pct_per_turn': per_turn_acc5(group)} for name, group in where.items()}
    report['right_room_pct'] = round(100.0 * right_room / max(1, len(scores)), 2)
    report['right_room_type_pct'] = round(100.0 * right_type / max(1, len(scores)), 2)
    report['found_then_lost'] = found_then_lost(scores, facts)
    report['acc5_change_by_fact'] = change_by_fact(scores, facts)
    return report


def found_then_lost(scores: Sequence[EpisodeScore], facts: BenchmarkFacts) -> dict[str, Any]:
    """
    Of multi-turn episodes within 5 m after some turn, how many are farther after a later one.

    ``without_move`` counts the losses at a turn in which the observer did not walk.
    """
    found = lost = still = 0
    for s in scores:
        errors = s.turn_errors_m or []
        if len(errors) < 2:
            continue
        first = next((t for t, d in enumerate(errors) if d <= FOUND_M), None)
        if first is None:
            continue
        found += 1
        later = [t for t in range(first + 1, len(errors)) if errors[t] > FOUND_M]
        if later:
            lost += 1
            still += not facts.turns[s.episode_id][later[0]].moved
    return {'found': found, 'lost': lost, 'lost_without_move': still,
            'lost_pct': round(100.0 * lost / found, 2) if found else None}


def change_by_fact(scores: Sequence[EpisodeScore], facts: BenchmarkFacts
                   ) -> dict[str, dict[str, Any]]:
    """
    Acc@5 before and after turns (from the second, without a walk) by the kind of fact added.

    A turn with two kinds of fact counts for both.
    """
    groups: dict[str, list[tuple[float, float]]] = {}
    for s in scores:
        errors = s.turn_errors_m or []
        turns = facts.turns[s.episode_id]
        for t in range(1, len(errors)):
            if turns[t].moved:
                continue
            for group in sorted({FACT_GROUPS.get(k, k) for k in turns[t].kinds}):
                groups.setdefault(group, []).append((errors[t - 1], errors[t]))
    return {g: {'turns': len(pairs), 'acc5_before_pct': _acc([a for a, _ in pairs]),
                'acc5_after_pct': _acc([b for _, b in pairs])}
            for g, pairs in sorted(groups.items())}


def format_ceiling(report: Mapping[str, Any]) -> str:
    """Format the report as a few terminal lines."""
    share = report['share_of_ceiling']
    told = ', floor unknown' if report.get('floors') == 'all' else ''
    lines = [f'ceiling (consistent-set medoid{told}): Acc@5 {report["ceiling_acc5_pct"]:.1f} %, '
             f'LE {report["ceiling_le_m"]:.2f} m; this model: Acc@5 {report["acc5_pct"]:.1f} % '
             f'= {100 * share:.0f} % of the ceiling' if share is not None else
             'ceiling: no episode reaches it']
    turns = ' '.join(f'{v:5.1f}' if v is not None else '    -'
                     for v in report['per_turn']['acc5_pct'])
    ceil = ' '.join(f'{v:5.1f}' if v is not None else '    -'
                    for v in report['per_turn']['ceiling_acc5_pct'])
    lines += [f'  Acc@5 per turn, model:   {turns}', f'  Acc@5 per turn, ceiling: {ceil}']
    for name, entry in report['by_location'].items():
        per = entry['acc5_pct_per_turn']
        if entry['episodes']:
            lines.append(f'  observers in the {name}: {entry["episodes"]}, Acc@5 '
                         f'{entry["acc5_pct"]:.1f} % (after turn 1: {per[0]:.1f} %)')
    lines.append(f'  right room {report["right_room_pct"]:.1f} %, right room type '
                 f'{report["right_room_type_pct"]:.1f} %')
    ftl = report['found_then_lost']
    if ftl['found']:
        lines.append(f'  found then lost: {ftl["lost"]} of {ftl["found"]} multi-turn episodes '
                     f'found within 5 m ({ftl["lost_pct"]:.1f} %; {ftl["lost_without_move"]} '
                     'without a walk)')
    for group, entry in report['acc5_change_by_fact'].items():
        lines.append(f'  turns adding {group:<15} n={entry["turns"]:<5} Acc@5 '
                     f'{entry["acc5_before_pct"]:5.1f} -> {entry["acc5_after_pct"]:5.1f}')
    return '\n'.join(lines)
