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
Scoring of WAY localization, the Graph_LED definition that DiaLoc uses (floor given).

A prediction is a viewpoint per episode (and optionally one per turn). Heatmap predictions are
turned into viewpoints with :func:`snap_heatmap`: upsample to the native 700 x 1200 map, take the
argmax on the true floor, snap to the nearest node (Euclidean, in pixels) of that floor that has
geodesic distances (:class:`BeliefDecoder` also has two decision rules that use the whole
belief). The localization error LE is the geodesic distance in metres between the
ground-truth node and the predicted one; Acc@k is the share of episodes with LE <= k.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

from dialoc_ros.data.way import (
    Episode, MAP_HEIGHT_PX, MAP_WIDTH_PX, ScanNodes, WayDataset, WayFormatError)
import numpy as np

ACC_THRESHOLDS_M = (0, 3, 5, 10)
CMC_THRESHOLDS_M = tuple(range(21))


# -- heatmap helpers ----------------------------------------------------------------------

def upsample_heatmap(heatmap: np.ndarray,
                     shape: tuple[int, int] = (MAP_HEIGHT_PX, MAP_WIDTH_PX)) -> np.ndarray:
    """
    Bilinearly resize a [row, col] heatmap to ``shape`` = (rows, cols), e.g. 56x56 to 700x1200.

    Pixel centres are aligned (half-pixel convention), as torch's ``align_corners=False``.
    """
    heatmap = np.asarray(heatmap, dtype=np.float64)
    if heatmap.ndim != 2 or heatmap.size == 0:
        raise ValueError(f'heatmap should be a non-empty 2-D array, got shape {heatmap.shape}')
    rows, cols = shape
    out = heatmap
    for axis, n_out in ((0, rows), (1, cols)):
        n_in = out.shape[axis]
        pos = np.clip((np.arange(n_out) + 0.5) * n_in / n_out - 0.5, 0, n_in - 1)
        lo = np.floor(pos).astype(int)
        hi = np.minimum(lo + 1, n_in - 1)
        w = pos - lo
        a, b = np.take(out, lo, axis=axis), np.take(out, hi, axis=axis)
        w = w[:, None] if axis == 0 else w[None, :]
        out = a * (1 - w) + b * w
    return out


def heatmap_argmax(heatmap: np.ndarray) -> tuple[int, int]:
    """(row, col) of the maximum; the first one in row-major order on ties."""
    heatmap = np.asarray(heatmap)
    row, col = np.unravel_index(int(np.argmax(heatmap)), heatmap.shape)
    return int(row), int(col)


def scored_nodes_on(nodes: ScanNodes, floor: int) -> np.ndarray:
    """Return the indices of ``floor``'s nodes; a floor without any is a format error."""
    candidates = nodes.on_floor(floor)
    if candidates.size == 0:
        raise WayFormatError(f'scan {nodes.scan}: no node with geodesic distances on floor '
                             f'{floor}')
    return candidates


def snap_to_node(nodes: ScanNodes, floor: int, pixel_xy: tuple[float, float]) -> str:
    """Return the node of ``floor`` nearest (Euclidean, pixels) to ``pixel_xy`` [x, y]."""
    candidates = scored_nodes_on(nodes, floor)
    d2 = ((nodes.pixels_xy[candidates] - np.asarray(pixel_xy, dtype=float)) ** 2).sum(axis=1)
    return nodes.viewpoints[int(candidates[int(np.argmin(d2))])]


def snap_heatmap(nodes: ScanNodes, floor: int, heatmap: np.ndarray,
                 shape: tuple[int, int] = (MAP_HEIGHT_PX, MAP_WIDTH_PX)) -> str:
    """Upsample ``heatmap`` to the native map ``shape``, take its argmax and snap it to a node."""
    row, col = heatmap_argmax(upsample_heatmap(heatmap, shape))
    return snap_to_node(nodes, floor, (col, row))


def nearest_on_grid(points_xy: np.ndarray, grid: tuple[int, int], shape: tuple[int, int]
                    ) -> np.ndarray:
    """
    Return, per cell of a ``grid`` (rows, cols) laid over a map of ``shape``, its nearest point.

    ``points_xy`` [N, 2] are map pixels (x, y); the result [rows * cols] holds indices into
    them, row-major, the first of equally near points winning. The squared distance is the
    column's term plus the row's, computed once per column and once per row, so a grid of
    60,000 cells takes a few milliseconds per hundred points where a distance per cell and
    point did in tens.
    """
    (rows, cols), (h, w) = grid, shape
    points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    dx2 = ((np.arange(cols) + 0.5) * w / cols)[:, None] - points[None, :, 0]
    dy2 = ((np.arange(rows) + 0.5) * h / rows)[:, None] - points[None, :, 1]
    dx2, dy2 = dx2 * dx2, dy2 * dy2
    nearest = np.empty(rows * cols, dtype=np.int64)
    step = max(1, 8192 // max(1, cols))              # bounded memory on big floors
    for r0 in range(0, rows, step):
        d2 = dx2[None] + dy2[r0:r0 + step, None]     # [rows part, cols, N]
        nearest[r0 * cols:(r0 + len(d2)) * cols] = d2.reshape(-1, len(points)).argmin(1)
    return nearest


DECODERS = ('argmax', 'acc5', 'le', 'capped')
# The cap of the ``capped`` rule, metres: picked on the seed-3 benchmark (the thirty-third round
# of docs/selection-2026-12-16.md), between acc5 (which only counts 5 m) and le (every metre).
CAP_M = 7.5
# Decode scores this close (relative) to the best tie; ties go to the node nearest the peak.
TIE_TOLERANCE = 1e-6


class BeliefDecoder:
    """
    Turn a heatmap into a viewpoint of a floor by one of the ``DECODERS`` rules.

    - ``argmax`` (the paper's, :func:`snap_heatmap`): the node nearest the heatmap's maximum.
    - ``acc5``: the node with the most belief within 5 m of it along the graph, which maximises
      the expected Acc@5.
    - ``le``: the node with the least expected geodesic distance to the belief, which minimises
      the expected LE.
    - ``capped``: the node with the least expected geodesic distance capped at ``cap_m``
      (:data:`CAP_M`), E[min(d, cap)]: far belief costs no more than the cap, so a wide belief
      does not pull the answer into the middle of the floor as under ``le``.

    For the last two the belief of a node is the heatmap's mass over the map cells nearest to it
    (cells of ``cell_px`` pixels of the native map). Those assignments are kept per floor.
    """

    def __init__(self, rule: str = 'argmax', cell_px: int = 4,
                 shape: tuple[int, int] = (MAP_HEIGHT_PX, MAP_WIDTH_PX), cap_m: float = CAP_M):
        if rule not in DECODERS:
            raise ValueError(f'decoder {rule!r}: expected one of {", ".join(DECODERS)}')
        if not cap_m > 0:
            raise ValueError(f'decoder cap {cap_m!r} m: expected a positive distance')
        self.rule, self.shape, self.cap_m = rule, shape, float(cap_m)
        self.grid = (max(1, shape[0] // cell_px), max(1, shape[1] // cell_px))
        self._floors: dict[tuple[str, int], tuple[ScanNodes, np.ndarray, np.ndarray]] = {}

    def _floor(self, nodes: ScanNodes, floor: int) -> tuple[np.ndarray, np.ndarray]:
        """Return the floor's node indices and, per grid cell, the position of its nearest."""
        key = (nodes.scan, floor)
        if key not in self._floors or self._floors[key][0] is not nodes:
            candidates = scored_nodes_on(nodes, floor)
            self._floors[key] = (nodes, candidates,
                                 nearest_on_grid(nodes.pixels_xy[candidates], self.grid,
                                                 self.shape))
        return self._floors[key][1], self._floors[key][2]

    def prepare(self, nodes: ScanNodes, floor: int) -> None:
        """Build the floor's table of each cell's nearest node now, not on the first decode."""
        self._floor(nodes, floor)

    def node_belief(self, nodes: ScanNodes, floor: int, heatmap: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """Return the floor's node indices and the share of ``heatmap``'s mass of each."""
        candidates, nearest = self._floor(nodes, floor)
        cells = np.clip(upsample_heatmap(heatmap, self.grid), 0, None).ravel()
        mass = np.bincount(nearest, weights=cells, minlength=candidates.size)
        total = mass.sum()
        return candidates, mass / total if total > 0 else np.full(mass.shape, 1 / mass.size)

    def scores(self, nodes: ScanNodes, floor: int, heatmap: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the floor's node indices and each one's score under the rule, higher better.

        ``acc5``: the belief mass within 5 m; ``le`` and ``capped``: minus the expected
        (capped) distance in metres. ``argmax`` has no score per node: it snaps the heatmap's
        maximum (:func:`snap_heatmap`).
        """
        if self.rule == 'argmax':
            raise ValueError('the argmax decode snaps the maximum; it scores no nodes')
        candidates, mass = self.node_belief(nodes, floor, heatmap)
        geo = nodes.geodesic_m[np.ix_(candidates, candidates)]
        if self.rule == 'acc5':
            return candidates, (geo <= 5.0) @ mass
        if self.rule == 'capped':
            return candidates, -(np.where(np.isfinite(geo), np.minimum(geo, self.cap_m),
                                          self.cap_m) @ mass)
        finite = np.isfinite(geo)
        penalty = 2 * geo[finite].max() if finite.any() else 1.0   # unreachable: far
        return candidates, -(np.where(finite, geo, penalty) @ mass)

    def best(self, nodes: ScanNodes, candidates: np.ndarray, scores: np.ndarray,
             heatmap: np.ndarray) -> int:
        """
        Return the position in ``candidates`` of the best score; ties go toward the peak.

        Scores within ``TIE_TOLERANCE`` (relative) of the best tie, as every node does under
        ``acc5`` on a floor smaller than 5 m across: of those, the node nearest (pixels) to
        the heatmap's maximum wins, not the first one listed.
        """
        top = float(scores.max())
        tied = np.flatnonzero(scores >= top - TIE_TOLERANCE * max(1.0, abs(top)))
        if len(tied) == 1:
            return int(tied[0])
        h, w = np.asarray(heatmap).shape
        row, col = heatmap_argmax(heatmap)
        peak = np.array([(col + 0.5) * self.shape[1] / w, (row + 0.5) * self.shape[0] / h])
        d2 = ((nodes.pixels_xy[candidates[tied]] - peak) ** 2).sum(1)
        return int(tied[int(np.argmin(d2))])

    def __call__(self, nodes: ScanNodes, floor: int, heatmap: np.ndarray) -> str:
        """Return the viewpoint of ``floor`` that ``heatmap`` decodes to."""
        if self.rule == 'argmax':
            return snap_heatmap(nodes, floor, heatmap, self.shape)
        candidates, scores = self.scores(nodes, floor, heatmap)
        return nodes.viewpoints[int(candidates[self.best(nodes, candidates, scores, heatmap)])]


def probability_at_pixel(probabilities: np.ndarray, pixel_xy: tuple[float, float],
                         shape: tuple[int, int] = (MAP_HEIGHT_PX, MAP_WIDTH_PX)) -> float:
    """
    Return the probability of the heatmap cell holding a map pixel.

    ``pixel_xy`` is [x=col, y=row] on a map of ``shape`` = (rows, cols).

    ``probabilities`` is a normalised heatmap at its own resolution (e.g. a 56x56 softmax), so
    the value is comparable across map sizes: the paper's per-turn "confidence".
    """
    probabilities = np.asarray(probabilities, dtype=np.float64)
    rows, cols = probabilities.shape
    row = min(max(int(pixel_xy[1] * rows / shape[0]), 0), rows - 1)
    col = min(max(int(pixel_xy[0] * cols / shape[1]), 0), cols - 1)
    return float(probabilities[row, col])


# -- predictions --------------------------------------------------------------------------

@dataclass
class EpisodeBelief:
    """What a model believed after each turn of one episode."""

    episode: Episode
    probabilities: np.ndarray          # [T, rows, cols] softmax of each turn's heatmap
    viewpoints: list[str]              # snapped prediction after each turn
    confidences: list[float]           # probability at the ground-truth cell, per turn
    floors: list[int] | None = None    # the floor given at each turn


@dataclass
class Prediction:
    """A submission entry: the final viewpoint and optionally one per turn."""

    viewpoint: str
    turns: list[str] | None = None


def read_predictions(path: Path | str) -> dict[str, Prediction]:
    """Read ``{episodeId: {"viewpoint": vp, "turns": [vp, ...]}}``; ``turns`` is optional."""
    path = Path(path)
    if not path.is_file():
        raise WayFormatError(f'{path}: predictions file not found')
    try:
        raw = json.loads(path.read_text(encoding='utf-8'))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise WayFormatError(f'{path}: malformed JSON ({e})') from None
    if not isinstance(raw, dict):
        raise WayFormatError(f'{path}: expected an object keyed by episodeId')
    out = {}
    for episode_id, entry in raw.items():
        where = f'{path}: episode {episode_id}'
        if not isinstance(entry, dict) or not isinstance(entry.get('viewpoint'), str):
            raise WayFormatError(f'{where}: expected {{"viewpoint": "<id>", "turns": [...]}}')
        turns = entry.get('turns')
        if turns is not None and (not isinstance(turns, list)
                                  or not all(isinstance(t, str) for t in turns)):
            raise WayFormatError(f"{where}: field 'turns' should be a list of viewpoint ids")
        out[str(episode_id)] = Prediction(entry['viewpoint'], turns)
    return out


def write_predictions(path: Path | str, predictions: Mapping[str, Prediction]) -> None:
    """Write predictions in the submission format, episodes in the given order."""
    out = {}
    for episode_id, p in predictions.items():
        out[episode_id] = {'viewpoint': p.viewpoint}
        if p.turns is not None:
            out[episode_id]['turns'] = list(p.turns)
    Path(path).write_text(json.dumps(out, indent=1) + '\n', encoding='utf-8')


# -- metrics ------------------------------------------------------------------------------

def summarize_errors(errors_m: Sequence[float]) -> dict[str, Any]:
    """Mean LE (metres) and Acc@0/3/5/10 (percent) of a list of errors."""
    e = np.asarray(errors_m, dtype=float)
    if e.size == 0:
        return {'count': 0, 'le_m': None, 'acc_pct': {str(k): None for k in ACC_THRESHOLDS_M}}
    return {'count': int(e.size), 'le_m': round(float(e.mean()), 4),
            'acc_pct': {str(k): round(100.0 * float((e <= k).mean()), 4)
                        for k in ACC_THRESHOLDS_M}}


def cmc_curve(errors_m: Sequence[float]) -> dict[str, list[float]]:
    """Acc@k in percent for k = 0..20 metres."""
    e = np.asarray(errors_m, dtype=float)
    return {'k_m': list(CMC_THRESHOLDS_M),
            'acc_pct': [round(100.0 * float((e <= k).mean()), 4) if e.size else 0.0
                        for k in CMC_THRESHOLDS_M]}


def paired_difference(errors_a: Sequence[float], errors_b: Sequence[float],
                      rounds: int = 2000, seed: int = 0, level_pct: float = 95.0
                      ) -> dict[str, Any]:
    """
    LE and Acc@k of ``b`` minus those of ``a`` on the same episodes, with bootstrap intervals.

    ``errors_a[i]`` and ``errors_b[i]`` are two models' errors (metres) on episode i. Episodes
    are resampled with replacement ``rounds`` times, the same draw for both models, and the
    interval is the central ``level_pct`` of the resampled differences. A negative LE and a
    positive Acc favour ``b``.
    """
    a = np.asarray(errors_a, dtype=float)
    b = np.asarray(errors_b, dtype=float)
    if a.ndim != 1 or a.shape != b.shape or a.size == 0:
        raise ValueError(f'paired errors need two equal, non-empty lists; got {a.shape} and '
                         f'{b.shape}')
    draws = np.random.default_rng(seed).integers(0, a.size, size=(rounds, a.size))
    tail = (100.0 - level_pct) / 2

    def summary(per_episode: np.ndarray) -> dict[str, float]:
        low, high = np.percentile(per_episode[draws].mean(axis=1), [tail, 100.0 - tail])
        return {'mean': round(float(per_episode.mean()), 4), 'low': round(float(low), 4),
                'high': round(float(high), 4)}

    return {'count': int(a.size), 'rounds': rounds, 'level_pct': level_pct,
            'le_m': summary(b - a),
            'acc_pct': {str(k): summary(100.0 * ((b <= k).astype(float) - (a <= k)))
                        for k in ACC_THRESHOLDS_M}}


@dataclass
class EpisodeScore:
    """Errors of one episode: the final prediction, and per turn when turns were given."""

    episode_id: str
    num_turns: int
    error_m: float
    turn_errors_m: list[float] | None = None          # vs the location after each turn
    turn_errors_final_m: list[float] | None = None    # vs the final location
    confidences: list[float] | None = None


@dataclass
class Scorer:
    """Scores viewpoint predictions against a split; the distance tables are read once."""

    dataset: WayDataset
    _nodes: dict[str, ScanNodes] = field(default_factory=dict)

    def nodes(self, scan: str) -> ScanNodes:
        """Arrays of ``scan`` (cached here and in the dataset)."""
        if scan not in self._nodes:
            self._nodes[scan] = self.dataset.scan_nodes(scan)
        return self._nodes[scan]

    def distance_m(self, scan: str, gt_viewpoint: str, viewpoint: str, where: str) -> float:
        """Geodesic distance between two viewpoints of ``scan``; ``where`` names the caller."""
        nodes = self.nodes(scan)
        if viewpoint not in nodes.index:
            raise WayFormatError(f'{where}: viewpoint {viewpoint!r} is not a node of scan {scan} '
                                 'with geodesic distances')
        if gt_viewpoint not in nodes.index:
            raise WayFormatError(f'{where}: ground-truth viewpoint {gt_viewpoint!r} has no '
                                 f'geodesic distances in scan {scan}')
        d = nodes.geodesic_m[nodes.index[gt_viewpoint], nodes.index[viewpoint]]
        if not math.isfinite(d):
            raise WayFormatError(f'{where}: no geodesic distance between {gt_viewpoint} and '
                                 f'{viewpoint} in scan {scan}')
        return float(d)

    def score_episode(self, episode: Episode, prediction: Prediction,
                      where: str = 'predictions') -> EpisodeScore:
        """Errors of one episode's prediction."""
        if episode.final is None:
            raise WayFormatError(f'{where}: episode {episode.episode_id} has no finalLocation '
                                 '(the test split is not scored here)')
        at = f'{where}: episode {episode.episode_id}'
        final_vp = episode.final.viewpoint
        score = EpisodeScore(episode.episode_id, episode.num_turns,
                             self.distance_m(episode.scan, final_vp, prediction.viewpoint, at))
        if prediction.turns is not None:
            if len(prediction.turns) != episode.num_turns:
                raise WayFormatError(f"{at}: 'turns' has {len(prediction.turns)} entries, the "
                                     f'dialog has {episode.num_turns} turns')
            score.turn_errors_m = [
                self.distance_m(episode.scan, episode.turn_location(t).viewpoint, vp, at)
                for t, vp in enumerate(prediction.turns)]
            score.turn_errors_final_m = [
                self.distance_m(episode.scan, final_vp, vp, at) for vp in prediction.turns]
        return score


def score_episodes(dataset: WayDataset, episodes: Sequence[Episode],
                   predictions: Mapping[str, Prediction], where: str = 'predictions'
                   ) -> list[EpisodeScore]:
    """
    Score each episode of a split, in order.

    Every episode of the split needs a prediction; predictions for unknown episodes are an error
    too, since they mean the wrong split or file.
    """
    known = {e.episode_id for e in episodes}
    missing = [e.episode_id for e in episodes if e.episode_id not in predictions]
    extra = [k for k in predictions if k not in known]
    if missing:
        raise WayFormatError(f'{where}: no prediction for {len(missing)} of {len(episodes)} '
                             f'episodes (first: {", ".join(missing[:5])})')
    if extra:
        raise WayFormatError(f'{where}: {len(extra)} predictions for episodes not in the split '
                             f'(first: {", ".join(extra[:5])}); is it the right split?')
    scorer = Scorer(dataset)
    return [scorer.score_episode(e, predictions[e.episode_id], where) for e in episodes]


def score_predictions(dataset: WayDataset, episodes: Sequence[Episode],
                      predictions: Mapping[str, Prediction],
                      where: str = 'predictions',
                      confidences: Mapping[str, Sequence[float]] | None = None
                      ) -> dict[str, Any]:
    """
    Score a split's predictions: the dictionary written to ``metrics.json``.

    The predictions are checked as by :func:`score_episodes`. ``confidences`` (episodeId to the
    probability at the ground-truth pixel per turn) is added per turn when given.
    """
    scores = score_episodes(dataset, episodes, predictions, where)
    if confidences is not None:
        for s in scores:
            values = list(confidences.get(s.episode_id, []))
            if len(values) != s.num_turns:
                raise WayFormatError(f'{where}: episode {s.episode_id}: {len(values)} '
                                     f'confidences for {s.num_turns} turns')
            s.confidences = values
    errors = [s.error_m for s in scores]
    metrics: dict[str, Any] = {'num_episodes': len(scores), 'final': summarize_errors(errors),
                               'cmc': cmc_curve(errors)}
    per_turn = [s for s in scores if s.turn_errors_m is not None]
    if per_turn:
        metrics['per_turn'] = per_turn_metrics(per_turn)
    return metrics


def per_turn_metrics(scores: Sequence[EpisodeScore]) -> dict[str, Any]:
    """Per-turn LE grouped by dialog length T, and by turn index over all dialogs."""
    by_length: dict[str, Any] = {}
    for length in sorted({s.num_turns for s in scores}):
        group = [s for s in scores if s.num_turns == length]
        entry = {
            'num_episodes': len(group),
            'le_m': [round(float(np.mean([s.turn_errors_m[t] for s in group])), 4)
                     for t in range(length)],
            'le_m_vs_final': [round(float(np.mean([s.turn_errors_final_m[t] for s in group])), 4)
                              for t in range(length)]}
        if all(s.confidences for s in group):
            entry['confidence'] = [round(float(np.mean([s.confidences[t] for s in group])), 6)
                                   for t in range(length)]
        by_length[str(length)] = entry
    max_turns = max(s.num_turns for s in scores)
    by_index = []
    for t in range(max_turns):
        group = [s for s in scores if s.num_turns > t]
        row = summarize_errors([s.turn_errors_m[t] for s in group])
        row['turn'] = t + 1
        if all(s.confidences for s in group):
            row['confidence'] = round(float(np.mean([s.confidences[t] for s in group])), 6)
        by_index.append(row)
    return {'by_dialog_length': by_length, 'by_turn': by_index}


def format_metrics(metrics: Mapping[str, Any], title: str = '') -> str:
    """Format a metrics dictionary as a plain-text table for the terminal."""
    lines = [title] if title else []
    accs = ''.join(f'{"Acc@" + str(k):>8}' for k in ACC_THRESHOLDS_M)
    head = f'{"":<14}{"n":>6}{"LE (m)":>9}' + accs

    def row(name: str, s: Mapping[str, Any]) -> str:
        le = f'{s["le_m"]:9.2f}' if s['le_m'] is not None else f'{"-":>9}'
        accs = ''.join(f'{s["acc_pct"][str(k)]:8.2f}' if s['acc_pct'][str(k)] is not None
                       else f'{"-":>8}' for k in ACC_THRESHOLDS_M)
        return f'{name:<14}{s["count"]:>6}{le}{accs}'

    lines += [head, row('final', metrics['final'])]
    for r in metrics.get('per_turn', {}).get('by_turn', []):
        lines.append(row(f'after turn {r["turn"]}', r))
    by_length = metrics.get('per_turn', {}).get('by_dialog_length', {})
    if by_length:
        lines.append('LE (m) per turn, by dialog length T:')
        for length, entry in by_length.items():
            values = ' '.join(f'{v:6.2f}' for v in entry['le_m'])
            lines.append(f'  T={length:<3} n={entry["num_episodes"]:<5} {values}')
    return '\n'.join(lines)


def write_metrics(out_dir: Path | str, metrics: Mapping[str, Any]) -> Path:
    """Write ``metrics.json`` under ``out_dir`` (created) and return its path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / 'metrics.json'
    path.write_text(json.dumps(metrics, indent=1) + '\n', encoding='utf-8')
    return path


def mean_metrics(runs: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """
    Average metrics dictionaries of the same episodes (e.g. one per seed), leaf by leaf.

    Numbers become their mean (rounded to 4 places; counts that agree stay integers), lists
    are averaged element-wise, ``None`` stays ``None`` and other values are the first run's.
    """
    def mean(values: list[Any]) -> Any:
        first = values[0]
        if isinstance(first, Mapping):
            return {k: mean([v[k] for v in values]) for k in first}
        if isinstance(first, list):
            return [mean([v[i] for v in values]) for i in range(len(first))]
        if isinstance(first, bool) or first is None or not isinstance(first, (int, float)):
            return first
        if isinstance(first, int) and all(v == first for v in values):
            return first
        return round(float(np.mean(values)), 4)

    if not runs:
        raise ValueError('mean_metrics: no runs to average')
    return mean(list(runs))
