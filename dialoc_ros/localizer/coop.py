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
``dialoc coop``: cooperative localization played against the simulated observer.

Each episode of a synthetic split puts the observer at the episode's start waypoint (it does
not walk). For ``turns`` turns the locator asks a question, the observer answers it truthfully
(:mod:`dialoc_ros.data.synth.observer`) and the localizer session applies the turn; after each
turn the belief is decoded to a waypoint and scored (geodesic LE, Acc@k; scoring.py). Policies:

- ``chosen``: the :class:`~dialoc_ros.localizer.choose.QuestionChooser`'s proposal;
- ``dataset``: the episode's own Locator messages in order (mapped onto bank questions, asked
  in the dataset's words), then random bank questions once the dialog has run out;
- ``random``: bank questions drawn at random, none twice.

Every policy meets the same observer (same seed per episode). Written to ``out``:
``predictions_<policy>.json`` (submission format, one viewpoint per turn), ``dialogs.json``
(what was asked and answered), ``metrics.json`` (per-turn metrics, turns to 5 m, paired
bootstrap intervals, the answer model's fit, the chooser's cost) and ``coop_acc5.png``.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import statistics
from typing import Any, Sequence

from dialoc_ros.data.scoring import (
    BeliefDecoder, paired_difference, Prediction, Scorer, summarize_errors, write_metrics,
    write_predictions)
from dialoc_ros.data.synth.observer import load_scenes, node_of, Observer, true_answers
from dialoc_ros.data.way import Episode, WayDataset
from dialoc_ros.localizer import DEFAULT_DECODE
from dialoc_ros.localizer.choose import (
    DEFAULT_ANSWERS, DEFAULT_CRITERION, DEFAULT_START, DEFAULT_UPDATE, QuestionChooser)
from dialoc_ros.localizer.maps import from_image
from dialoc_ros.localizer.questions import choosable, match_question, Question, question
from dialoc_ros.localizer.session import LocalizerSession
import numpy as np

POLICIES = ('chosen', 'dataset', 'random')
RADIUS_M = 5.0


def dataset_questions(episode: Episode) -> list[tuple[Question, str]]:
    """Return the episode's Locator messages as bank questions, with the message itself."""
    out = []
    for locator, _ in episode.turns:
        q = match_question(locator)
        out.append((q if q is not None else question('open'), locator))
    return out


def turns_to_reach(errors_m: np.ndarray, radius_m: float = RADIUS_M) -> np.ndarray:
    """First turn (1-based) with an error within ``radius_m``; turns + 1 where none is."""
    hit = errors_m <= radius_m
    return np.where(hit.any(1), hit.argmax(1) + 1, errors_m.shape[1] + 1)


def _entropy(p: np.ndarray) -> float:
    p = p[p > 0]
    return float(-(p * np.log(p)).sum())


def play(data: Path | str, split: str, turns: int, out: Path | str,
         policies: Sequence[str] = POLICIES, checkpoint: str = 'default', limit: int = 0,
         decode: str = DEFAULT_DECODE, seed: int = 0, criterion: str = DEFAULT_CRITERION,
         prior: str = 'frequency', temperature: float | dict[str, float] = 0.5,
         device: str = 'cpu',
         ceiling: Sequence[float] | None = None, questions: Sequence[str] = (),
         progress: bool = True, answers: str = DEFAULT_ANSWERS, update: str = DEFAULT_UPDATE,
         start_belief: str = DEFAULT_START, horizon: int = 1) -> dict[str, Any]:
    """
    Play the split's episodes under each policy; write and return the metrics.

    ``questions`` (bank question ids) limits what chosen and random ask (default: the ones the
    chooser proposes, :func:`~dialoc_ros.localizer.choose.proposable`). ``decode`` is the rule
    from belief to waypoint (``scoring.DECODERS``), by default the node's
    (:data:`~dialoc_ros.localizer.DEFAULT_DECODE`).
    """
    import torch
    from tqdm import tqdm

    for p in policies:
        if p not in POLICIES:
            raise ValueError(f'policy {p!r}: expected one of {", ".join(POLICIES)}')
    if turns < 1:
        raise ValueError(f'turns must be at least 1, got {turns}')
    dataset = WayDataset(data)
    episodes = dataset.episodes(split)
    if limit:
        episodes = episodes[:limit]
    if not episodes or episodes[0].final is None:
        raise ValueError(f'{data}: split {split} has no episodes with ground truth to play')
    scenes = load_scenes(data, sorted({e.scan for e in episodes}))
    scorer = Scorer(dataset)
    decoder = BeliefDecoder(decode)
    session = LocalizerSession(checkpoint, device)
    chooser = QuestionChooser(session, [question(q) for q in questions] or None,
                              criterion=criterion, prior=prior,
                              temperature=temperature, radius_m=RADIUS_M,
                              answers=answers, update=update, start=start_belief,
                              horizon=horizon)
    index = {e.episode_id: k for k, e in enumerate(episodes)}
    starts = {e.episode_id: e.nav_path[0] for e in episodes}
    floors = {e.episode_id: dataset.node_pixels(e.scan)[starts[e.episode_id]].floor
              for e in episodes}
    order = sorted(episodes, key=lambda e: (e.scan, floors[e.episode_id], index[e.episode_id]))
    errors = {p: np.zeros((len(episodes), turns)) for p in policies}
    entropy = {p: np.zeros((len(episodes), turns)) for p in policies}
    played: dict[str, dict[str, Any]] = {p: {} for p in policies}
    predictions: dict[str, dict[str, Prediction]] = {p: {} for p in policies}
    suggest_s: list[float] = []
    stepped: list[int] = []                 # update='step': questions stepped per turn
    prepare_s: list[float] = []
    fit: dict[str, list[tuple[float, float]]] = {}
    current = None
    for e in tqdm(order, desc='coop episodes', unit='ep', disable=not progress):
        k, scan, floor = index[e.episode_id], e.scan, floors[e.episode_id]
        nodes = scorer.nodes(scan)
        if current != (scan, floor):
            grid = from_image(dataset.load_map(scan, floor), 1.0 / dataset.px_per_m(scan, floor),
                              source=f'{scan} floor {floor}')
            session.set_map(grid)
            on = nodes.on_floor(floor)
            session.set_waypoints(grid.pixels_to_metres(nodes.pixels_xy[on, 0],
                                                        nodes.pixels_xy[on, 1]))
            chooser.prepare()
            prepare_s.append(chooser.prepare_s)
            current = (scan, floor)
        scene = scenes[scan]
        start = node_of(scene, starts[e.episode_id])
        _answer_fit(chooser, scene, start, list(nodes.on_floor(floor)).index(
            nodes.index[starts[e.episode_id]]), fit)
        for policy in policies:
            session.reset()
            observer = Observer(scene, start, np.random.default_rng([seed, k]))
            rng = np.random.default_rng([seed, k, 1 + POLICIES.index(policy)])
            script = dataset_questions(e) if policy == 'dataset' else []
            asked: list[str] = []
            probabilities = None
            record = []
            for t in range(turns):
                gain = None
                if policy == 'chosen':
                    s = chooser.suggest(probabilities, asked, rng)
                    q, locator, gain = s.question, s.wording, s.gain
                    suggest_s.append(s.seconds)
                    stepped.append(len(chooser.stepped))
                elif policy == 'dataset' and t < len(script):
                    q, locator = script[t]
                else:
                    left = [x for x in chooser.questions if x.qid not in asked] or \
                        list(chooser.questions)
                    q = left[int(rng.integers(len(left)))]
                    locator = q.wordings[int(rng.integers(len(q.wordings)))]
                fact, answer = observer.answer(q.kind, q.subject)
                asked.append(q.qid)
                belief = session.add_turn(f'Locator: {locator}\nObserver: {answer}')
                probabilities = belief.probabilities
                vp = decoder(nodes, floor, probabilities)
                err = scorer.distance_m(scan, starts[e.episode_id], vp, f'coop {policy}')
                errors[policy][k, t] = err
                entropy[policy][k, t] = _entropy(chooser.node_belief(probabilities))
                record.append({'question': q.qid, 'locator': locator, 'observer': answer,
                               'fact': [fact.kind, *fact.values], 'viewpoint': vp,
                               'error_m': round(err, 3),
                               **({} if gain is None else {'expected_gain': round(gain, 4)})})
            played[policy][e.episode_id] = {'scan': scan, 'floor': floor,
                                            'start': starts[e.episode_id], 'turns': record}
            vps = [r['viewpoint'] for r in record]
            predictions[policy][e.episode_id] = Prediction(vps[-1], vps)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    metrics = coop_metrics(errors, entropy, turns)
    metrics.update(
        split=split, num_episodes=len(episodes), turns=turns, decode=decode, seed=seed,
        criterion=criterion, prior=prior, temperature=temperature, answers=answers,
        update=update, start_belief=start_belief, horizon=horizon,
        checkpoint=session.checkpoint,
        answer_model=_fit_summary(fit),
        cost={'suggest_ms_median': _ms(suggest_s, 50), 'suggest_ms_p95': _ms(suggest_s, 95),
              'suggest_ms_max': _ms(suggest_s, 100), 'prepare_s_median':
              round(statistics.median(prepare_s), 3) if prepare_s else None,
              'questions': len(chooser.questions),
              'stepped_per_turn_mean': round(float(np.mean(stepped)), 3) if stepped else None,
              'answers': int(0 if chooser.answer_model is None else len(chooser.answer_model)),
              'torch_threads': torch.get_num_threads(),
              'load_average_1min': round(os.getloadavg()[0], 2)})
    for policy in policies:
        ordered = {e.episode_id: predictions[policy][e.episode_id] for e in episodes}
        write_predictions(out / f'predictions_{policy}.json', ordered)
    (out / 'dialogs.json').write_text(json.dumps(
        {p: {e.episode_id: played[p][e.episode_id] for e in episodes} for p in policies},
        indent=1) + '\n', encoding='utf-8')
    write_metrics(out, metrics)
    plot_coop(metrics, out / 'coop_acc5.png', ceiling=ceiling)
    return metrics


def _ms(values: list[float], pct: float) -> float | None:
    return round(float(np.percentile(values, pct)) * 1000, 3) if values else None


def _answer_fit(chooser: QuestionChooser, scene, node: int, column: int,
                fit: dict[str, list[tuple[float, float]]]) -> None:
    """
    Log-probability the answer model gives the observer's true answers at the true waypoint.

    Beside it, the uniform answer model's (the share of the answer space that is true), so
    the gain in nats says how much better than chance the model predicts answers.
    """
    assert chooser.answer_model is not None
    for q, first in zip(chooser.questions, chooser.starts):
        space = q.answers()
        true = {repr(f) for f in true_answers(scene, node, q.kind, q.subject)}
        rows = [first + i for i, a in enumerate(space) if repr(a) in true]
        if not rows:
            continue
        p = float(chooser.answer_model[rows, column].sum())
        fit.setdefault(q.kind, []).append((math.log(max(p, 1e-12)),
                                           math.log(len(rows) / len(space))))


def _fit_summary(fit: dict[str, list[tuple[float, float]]]) -> dict[str, Any]:
    out = {}
    for kind, pairs in sorted(fit.items()):
        model, uniform = np.array(pairs).T
        out[kind] = {'log_p_true_answer': round(float(model.mean()), 4),
                     'log_p_uniform': round(float(uniform.mean()), 4),
                     'nats_over_uniform': round(float((model - uniform).mean()), 4),
                     'count': len(pairs)}
    return out


def coop_metrics(errors: dict[str, np.ndarray], entropy: dict[str, np.ndarray],
                 turns: int) -> dict[str, Any]:
    """Per-turn metrics per policy, turns to 5 m, and paired intervals of chosen vs the rest."""
    metrics: dict[str, Any] = {'policies': {}}
    reach = {p: turns_to_reach(e) for p, e in errors.items()}
    for policy, e in errors.items():
        by_turn = []
        for t in range(turns):
            row = summarize_errors(e[:, t])
            row['turn'] = t + 1
            row['belief_entropy_nats'] = round(float(entropy[policy][:, t].mean()), 4)
            by_turn.append(row)
        metrics['policies'][policy] = {
            'by_turn': by_turn,
            'turns_to_5m': {'mean': round(float(reach[policy].mean()), 4),
                            'reached_pct': round(100.0 * float((reach[policy] <= turns).mean()),
                                                 4),
                            'note': f'episodes never within 5 m count as {turns + 1}'}}
    paired = {}
    if 'chosen' in errors:
        at = min(3, turns) - 1
        for other in (p for p in errors if p != 'chosen'):
            a, b = errors[other], errors['chosen']
            steps = paired_difference(reach[other], reach['chosen'])
            paired[f'chosen_minus_{other}'] = {
                f'after_turn_{at + 1}': paired_difference(a[:, at], b[:, at]),
                'after_last_turn': paired_difference(a[:, -1], b[:, -1]),
                'turns_to_5m': {'count': steps['count'], **steps['le_m']}}
    metrics['paired'] = paired
    return metrics


def plot_coop(metrics: dict[str, Any], path: Path, ceiling: Sequence[float] | None = None
              ) -> None:
    """
    Plot Acc@5 per turn for each policy; ``ceiling`` (Acc@5 in percent per turn) is drawn too.

    The ceiling is the hook for the benchmark's own ceiling (issue 18's ``dialoc baseline
    oracle``); without it only the policies are drawn.
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.6))
    for policy, entry in metrics['policies'].items():
        rows = entry['by_turn']
        ax.plot([r['turn'] for r in rows], [r['acc_pct']['5'] for r in rows], marker='o',
                label=f'{policy} ({entry["turns_to_5m"]["mean"]:.2f} turns to 5 m)')
    if ceiling is not None:
        ax.plot(range(1, len(ceiling) + 1), list(ceiling), color='k', linestyle='--',
                label='ceiling')
    ax.set_xticks(range(1, int(metrics.get('turns', 1)) + 1))
    ax.set(xlabel='turn', ylabel='Acc@5 (%)', ylim=(0, 100),
           title=f'cooperative localization, {metrics.get("split", "")} '
           f'(n={metrics.get("num_episodes", "")})')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def read_temperatures(path: Path | str) -> dict[str, float]:
    """Read the temperatures per question kind that ``fit_answer_model`` wrote."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f'--temperature {path}: neither a number nor a JSON file')
    values = json.loads(path.read_text(encoding='utf-8')).get('temperature')
    if not isinstance(values, dict) or 'default' not in values:
        raise ValueError(f'{path}: no "temperature" object with a "default" entry')
    return {str(k): float(v) for k, v in values.items()}


def read_ceiling(path: Path | str, turns: int) -> list[float]:
    """Read Acc@5 per turn from a metrics.json (``per_turn.by_turn``, as dialoc eval writes)."""
    metrics = json.loads(Path(path).read_text(encoding='utf-8'))
    rows = metrics.get('per_turn', {}).get('by_turn', [])
    if not rows:
        raise ValueError(f'{path}: no per_turn.by_turn Acc@5 to draw as the ceiling')
    return [float(r['acc_pct']['5']) for r in rows[:turns]]


def format_coop(metrics: dict[str, Any]) -> str:
    """Format the coop metrics as a table: Acc@5 and LE per turn per policy, paired gains."""
    turns = metrics['turns']
    head = ''.join(f'{"turn " + str(t + 1):>16}' for t in range(turns))
    lines = [f'cooperative localization on {metrics["split"]}, {metrics["num_episodes"]} '
             f'episodes, {turns} turns ({metrics["criterion"]} chooser, {metrics["decode"]} '
             'decode)', f'{"Acc@5 % / LE m":<16}{head}{"turns to 5 m":>14}']
    for policy, entry in metrics['policies'].items():
        cells = ''.join(f'{r["acc_pct"]["5"]:>8.1f} /{r["le_m"]:>6.2f}' for r in entry['by_turn'])
        lines.append(f'{policy:<16}{cells}{entry["turns_to_5m"]["mean"]:>14.2f}')
    for name, p in metrics['paired'].items():
        at = next(k for k in p if k.startswith('after_turn_'))
        acc = p[at]['acc_pct']['5']
        steps = p['turns_to_5m']
        lines.append(f'{name}: Acc@5 {at.replace("_", " ")} {acc["mean"]:+.1f} points '
                     f'[{acc["low"]:+.1f}, {acc["high"]:+.1f}], turns to 5 m '
                     f'{steps["mean"]:+.2f} [{steps["low"]:+.2f}, {steps["high"]:+.2f}]')
    c = metrics['cost']
    # Only the chosen policy asks the chooser for a suggestion; without it there is no timing.
    timed = '' if c['suggest_ms_median'] is None else \
        f'{c["suggest_ms_median"]} ms median per turn (p95 {c["suggest_ms_p95"]}), '
    lines.append(f'chooser: {c["questions"]} questions, {c["answers"]} answers; {timed}'
                 f'{c["prepare_s_median"]} s per map, {c["torch_threads"]} torch threads, '
                 f'load average {c["load_average_1min"]}')
    return '\n'.join(lines)


def fit_answer_model(data: Path | str, split: str, checkpoint: str = 'default',
                     temperatures: Sequence[float] = (0.0, 0.25, 0.5, 1.0),
                     device: str = 'cpu', progress: bool = True) -> dict[str, Any]:
    """
    How well the chooser's answer model predicts the observer's answers, per question kind.

    On every floor of the split's buildings and at every room waypoint, the log-probability
    of the true answers is averaged per kind, for each evidence ``temperatures`` (0 is the
    frequencies alone: no location information), beside a uniform answer model. Returns the
    table and the best temperature per kind (``QuestionChooser(temperature=...)`` takes it).
    Fit it on a selection seed, never on the seed that is scored.
    """
    from tqdm import tqdm

    from dialoc_ros.localizer.choose import answer_model, frequencies

    dataset = WayDataset(data)
    scans = sorted({e.scan for e in dataset.episodes(split)})
    scenes = load_scenes(data, scans)
    session = LocalizerSession(checkpoint, device)
    chooser = QuestionChooser(session, choosable())       # every kind, proposed or not
    priors = frequencies(tuple((q.kind, q.subject) for q in chooser.questions))
    sums: dict[str, dict[str, list[float]]] = {}
    maps = [(scan, floor) for scan in scans for floor in dataset.floors(scan)]
    for scan, floor in tqdm(maps, desc='answer fit', unit='map', disable=not progress):
        scene, nodes = scenes[scan], dataset.scan_nodes(scan)
        grid = from_image(dataset.load_map(scan, floor), 1.0 / dataset.px_per_m(scan, floor))
        session.set_map(grid)
        on = nodes.on_floor(floor)
        session.set_waypoints(grid.pixels_to_metres(nodes.pixels_xy[on, 0],
                                                    nodes.pixels_xy[on, 1]))
        chooser.prepare()
        assert chooser.evidence_maps is not None
        graph = {n.viewpoint: i for i, n in enumerate(scene.graph.nodes)}
        columns = [(j, graph[nodes.viewpoints[i]]) for j, i in enumerate(on)
                   if scene.graph.nodes[graph[nodes.viewpoints[i]]].door < 0]
        for q, (s, t), prior in zip(chooser.questions, chooser.spans(), priors):
            space = {repr(f): i for i, f in enumerate(q.answers())}
            truth = np.zeros((t - s, len(on)))
            for j, node in columns:
                for f in true_answers(scene, node, q.kind, q.subject):
                    truth[space[repr(f)], j] = 1.0
            cols = [j for j, _ in columns]
            row = sums.setdefault(q.kind, {})
            uniform = np.log(truth[:, cols].sum(0) / (t - s))
            row.setdefault('uniform', []).extend(uniform.tolist())
            for tau in temperatures:
                p = answer_model(chooser.evidence_maps[s:t], prior, tau)
                lp = np.log(np.clip((p * truth).sum(0)[cols], 1e-12, None))
                row.setdefault(f'{tau:g}', []).extend(lp.tolist())
    table = {kind: {name: round(float(np.mean(v)), 4) for name, v in row.items()}
             for kind, row in sorted(sums.items())}
    best = {kind: float(max((float(k) for k in row if k != 'uniform'),
                            key=lambda tau: row[f'{tau:g}'])) for kind, row in table.items()}
    overall = {f'{tau:g}': round(float(np.mean([table[k][f'{tau:g}'] for k in table])), 4)
               for tau in temperatures}
    best['default'] = float(max(temperatures, key=lambda tau: overall[f'{tau:g}']))
    return {'split': split, 'checkpoint': session.checkpoint, 'waypoints': 'room waypoints',
            'mean_log_p_true_answer': table, 'mean_over_kinds': overall, 'temperature': best}
