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
Evaluation: heatmaps per turn, snapped to waypoints, scored as in the paper.

``predict`` runs a model over a split and keeps, per episode, the belief after each turn (the
softmax at the model's heatmap resolution), the snapped viewpoint and the probability at the
ground-truth cell. ``evaluate`` writes ``predictions.json`` (submission format with per-turn
viewpoints), ``metrics.json`` (as ``dialoc score``, plus per-turn confidence) and the figures.
"""

from __future__ import annotations

from dataclasses import replace
import json
from pathlib import Path
import time
from typing import Any, Callable, Sequence
import warnings

from dialoc_ros.data.baselines import baseline_predictions
from dialoc_ros.data.ceiling import ceiling_report, format_ceiling, per_turn_acc5
from dialoc_ros.data.facts import BenchmarkFacts, has_facts
from dialoc_ros.data.floors import DEFAULT_FLOOR_PICK
from dialoc_ros.data.scoring import (
    BeliefDecoder, EpisodeBelief, format_metrics, Prediction, probability_at_pixel,
    score_episodes, score_predictions, snap_to_node, write_metrics, write_predictions)
from dialoc_ros.data.way import Episode, MAP_HEIGHT_PX, MAP_WIDTH_PX, WayDataset, WayWarning
from dialoc_ros.model import fact_filter
from dialoc_ros.model.base import bf16_autocast, TurnByTurn
from dialoc_ros.model.config import Config
from dialoc_ros.model.data import (
    Batch, collate, EpisodeDataset, MapStore, normalise, text_form_for)
from dialoc_ros.model.text import TextCache, TextEncoder
import torch
import torch.nn.functional as F


def redecode(beliefs: list[EpisodeBelief], dataset: WayDataset, decode: str
             ) -> list[EpisodeBelief]:
    """Decode the same beliefs again by another rule (``scoring.DECODERS``)."""
    decoder = BeliefDecoder(decode)
    out = []
    for b in beliefs:
        nodes = dataset.scan_nodes(b.episode.scan)
        viewpoints = [decoder(nodes, floor, p) for floor, p in zip(b.floors, b.probabilities)]
        out.append(replace(b, viewpoints=viewpoints))
    return out


def snap_batch(probs: torch.Tensor, episodes: list[Episode], floors: list[list[int]],
               dataset: WayDataset, decoder: BeliefDecoder | None = None) -> list[list[str]]:
    """
    Turn [B, T, h, w] beliefs into viewpoints, per floor given.

    The paper's rule (no ``decoder``, or an argmax one): upsample to 700 x 1200, take the
    argmax, snap it to the nearest node. Another ``decoder`` rule decides from each belief.
    """
    if decoder is not None and decoder.rule != 'argmax':
        beliefs = probs.float().cpu().numpy()
        return [[decoder(dataset.scan_nodes(e.scan), floor, beliefs[i, k])
                 for k, floor in enumerate(floors[i])] for i, e in enumerate(episodes)]
    b, t, h, w = probs.shape
    up = F.interpolate(probs.reshape(b * t, 1, h, w).float(),
                       size=(MAP_HEIGHT_PX, MAP_WIDTH_PX), mode='bilinear',
                       align_corners=False).reshape(b, t, -1)
    flat = up.argmax(-1).cpu().numpy()
    out = []
    for i, e in enumerate(episodes):
        nodes = dataset.scan_nodes(e.scan)
        row = []
        for k, floor in enumerate(floors[i]):
            r, c = divmod(int(flat[i, k]), MAP_WIDTH_PX)
            row.append(snap_to_node(nodes, floor, (c, r)))
        out.append(row)
    return out


def handed(tokens: torch.Tensor, batch: Batch,
           map_extra: Callable[[Batch], torch.Tensor] | None = None,
           text_extra: Callable[[Batch], torch.Tensor] | None = None
           ) -> tuple[torch.Tensor, torch.Tensor]:
    """Return the map tokens and the batch's text features with the oracle's additions."""
    if map_extra is not None:
        tokens = tokens + map_extra(batch)
    texts = batch.texts if text_extra is None else batch.texts + text_extra(batch)
    return tokens, texts


@torch.no_grad()
def predict(model: TurnByTurn, data: EpisodeDataset, device: torch.device,
            batch_size: int = 16, progress: bool = True, bf16: bool = False,
            decode: str = 'argmax', map_extra: Callable[[Batch], torch.Tensor] | None = None,
            text_extra: Callable[[Batch], torch.Tensor] | None = None) -> list[EpisodeBelief]:
    """
    Run ``model`` over ``data`` and decode each turn's belief to a waypoint (``decode``).

    ``map_extra`` (the ``train.oracle_map_facts`` diagnostic only) adds its output for a batch
    to the map tokens before the dialog is read; ``text_extra`` (``train.oracle_turn_facts``)
    adds its output to the turns' text features.
    """
    from tqdm import tqdm

    model.eval()
    loader = torch.utils.data.DataLoader(data, batch_size=batch_size, shuffle=False,
                                         collate_fn=collate)
    autocast = bf16_autocast(bf16, device)
    decoder = BeliefDecoder(decode)
    beliefs, fact_maps = [], {}
    for batch in tqdm(loader, desc='evaluating', unit='batch', disable=not progress,
                      leave=False):
        batch = batch.to(device)
        with autocast:
            maps = normalise(batch.maps)
            if data.text_form == 'prefixes':   # single-shot per turn: recompute every prefix
                logits = torch.cat([model(maps, batch.texts[:, t:t + 1],
                                          batch.text_masks[:, t:t + 1], rooms=batch.rooms)
                                    for t in range(batch.texts.shape[1])], dim=1)
            elif map_extra is not None or text_extra is not None:
                tokens, texts = handed(model.encode(maps, batch.rooms), batch, map_extra,
                                       text_extra)
                logits = model.run(tokens, texts, batch.text_masks)
            else:
                logits = model(maps, batch.texts, batch.text_masks, rooms=batch.rooms)
        samples = [data[int(i)] for i in batch.index]
        episodes = [data.episodes[int(i)] for i in batch.index]
        facts = fact_filter.batch_evidence(model, data, batch,
                                           [e.final.floor for e in episodes],
                                           tuple(logits.shape[-2:]), fact_maps)
        if facts is not None:
            logits = logits.float() + facts.to(logits.device)
        probs = torch.softmax(logits.float().flatten(-2), -1).view_as(logits)
        floors = [s.floors for s in samples]
        snapped = snap_batch(probs, episodes, floors, data.dataset, decoder)
        probs_np = probs.cpu().numpy()
        for i, (e, s) in enumerate(zip(episodes, samples)):
            n = len(s.floors)
            locations = [e.final] if data.text_form == 'dialog' else \
                [e.turn_location(t) for t in range(e.num_turns - n, e.num_turns)]
            conf = [probability_at_pixel(probs_np[i, k], loc.pixel_xy)
                    for k, loc in enumerate(locations)]
            beliefs.append(EpisodeBelief(e, probs_np[i, :n], snapped[i][:n], conf,
                                         s.floors[:n]))
    return beliefs


def to_predictions(beliefs: list[EpisodeBelief], per_turn: bool) -> dict[str, Prediction]:
    """Turn beliefs into submission entries (with per-turn viewpoints when ``per_turn``)."""
    out = {}
    for b in beliefs:
        turns = None
        if per_turn:
            # Dialogs longer than max_turns were cut to their last turns: the earlier turns
            # repeat the first prediction so that every turn has one.
            pad = b.episode.num_turns - len(b.viewpoints)
            turns = [b.viewpoints[0]] * pad + b.viewpoints
        out[b.episode.episode_id] = Prediction(b.viewpoints[-1], turns)
    return out


def score_beliefs(dataset: WayDataset, beliefs: list[EpisodeBelief], per_turn: bool
                  ) -> dict[str, Any]:
    """Score beliefs as ``dialoc score`` does, with per-turn confidence."""
    predictions = to_predictions(beliefs, per_turn)
    confidences = None
    if per_turn:
        confidences = {b.episode.episode_id:
                       [b.confidences[0]] * (b.episode.num_turns - len(b.confidences))
                       + b.confidences for b in beliefs}
    return score_predictions(dataset, [b.episode for b in beliefs], predictions,
                             where='evaluation', confidences=confidences)


def against_ceiling(dataset: WayDataset, split: str, beliefs: list[EpisodeBelief],
                    warn: bool = True, floors: str = 'given') -> dict[str, Any] | None:
    """
    Read beliefs against the ceiling (:mod:`dialoc_ros.data.ceiling`), with the centre per turn.

    ``floors`` 'all': beliefs made with the floor unknown, read against the ceiling that is not
    told it either.

    Only scoring reads the facts; the beliefs were made from the map and the dialog alone.
    None, with one warning line saying why, when the facts do not fit the dialogs: an episode
    without facts (dialogs written by hand, for instance) or with another number of turns
    (no line when not ``warn``: the same beliefs decoded by another rule).
    """
    episodes = [b.episode for b in beliefs]
    facts = BenchmarkFacts(dataset.root, split)
    reason = facts.mismatch(episodes)
    if reason is not None:
        if warn:
            warnings.warn(f'no ceiling report: {reason}', WayWarning)
        return None
    report = ceiling_report(dataset, episodes, to_predictions(beliefs, per_turn=True), facts,
                            floors)
    centre = score_episodes(dataset, episodes, baseline_predictions(dataset, episodes, 'center'),
                            'centre')
    report['per_turn']['centre_acc5_pct'] = per_turn_acc5(centre)
    return report


def build_eval_data(dataset: WayDataset, split: str, config: Config, encoder: TextEncoder,
                    style: str, multi: bool, limit: int = 0, cache_path: Path | None = None,
                    maps: MapStore | None = None, progress: bool = True,
                    episodes: list[Episode] | None = None,
                    episode_ids: Sequence[str] = (), model: TurnByTurn | None = None
                    ) -> EpisodeDataset:
    """
    Episodes of ``split`` (or ``episodes``) with their text features encoded (cached).

    ``episode_ids`` keeps only those episodes (before ``limit``). ``model`` reads the rooms of
    a new map store with its room reader (``model.room_types``).
    """
    episodes = dataset.episodes(split) if episodes is None else list(episodes)
    if episode_ids:
        episodes = [e for e in episodes if e.episode_id in set(episode_ids)]
    if limit:
        episodes = episodes[:limit]
    maps = maps or MapStore(dataset, config.model.input_hw).use_model(model)
    texts = TextCache(encoder, cache_path)
    data = EpisodeDataset(dataset, episodes, config, texts, maps, style,
                          text_form_for(config.model.mode, multi))
    keys = data.text_keys()
    texts.fill_keys(keys, progress=progress)
    return data


def evaluate(model: TurnByTurn, config: Config, data_root: Path | str, split: str,
             out: Path | str, mode: str = 'multi', style: str = 'floorplan',
             device: str = 'cpu', limit: int = 0, figures: bool = True,
             cache_dir: Path | None = None, progress: bool = True,
             decode: str | Sequence[str] = 'argmax', episodes: list[Episode] | None = None,
             episode_ids: Sequence[str] = (), maps: MapStore | None = None,
             map_extra: Callable[[Batch], torch.Tensor] | None = None,
             text_extra_for: Callable[[list[Episode]], Callable[[Batch], torch.Tensor]]
             | None = None, floors: str = 'given', text_precision: str = 'fp32',
             floor_pick: str = DEFAULT_FLOOR_PICK, text_runtime: str = 'auto'
             ) -> dict[str, Any]:
    """
    Evaluate ``model`` on ``split`` and write predictions, metrics and figures to ``out``.

    ``decode`` is the decision rule from belief to waypoint (``scoring.DECODERS``); the paper's
    is ``argmax``. Given several rules, the beliefs are computed once and each rule writes to
    ``out/<rule>/``; the result is then {rule: metrics}. ``episodes`` replaces the split's own
    (hand-written dialogs of its buildings, :mod:`dialoc_ros.data.handwritten`);
    ``episode_ids`` keeps only those episodes (before ``limit``). ``maps`` is the root's map
    store when the caller holds one; ``map_extra`` is :func:`predict`'s, and
    ``text_extra_for`` makes its ``text_extra`` from the episodes being scored. ``floors``
    'given' decodes on the observer's floor; 'all' reads every floor of the building and picks
    one (:mod:`dialoc_ros.model.floors`, by ``floor_pick``), and the metrics get a ``floors``
    report.
    ``text_precision`` 'int8' encodes the turns as the localizer session does with it
    (:class:`~dialoc_ros.model.text.TextEncoder`), one turn at a time, in ``text_runtime``.
    """
    dev = torch.device(device)
    dataset = WayDataset(data_root)
    encoder = TextEncoder(config.model.text_encoder, dev, config.model.text_layers,
                          text_precision, text_runtime)
    # Keyed by the encoder too: features of another encoder (or of more layers) do not fit.
    cache = cache_dir / f'text_{encoder.fingerprint}_{split}.pt' if cache_dir else None
    data = build_eval_data(dataset, split, config, encoder, style, mode == 'multi', limit,
                           cache, maps=maps, progress=progress, episodes=episodes,
                           episode_ids=episode_ids, model=model)
    decodes = [decode] if isinstance(decode, str) else list(decode)
    started = time.perf_counter()
    floor_extra: dict[str, Any] = {}
    if encoder.precision != 'fp32':                 # fp32 metrics stay as they were
        floor_extra['text_precision'] = encoder.precision
        floor_extra['text_runtime'] = encoder.runtime
    if floors == 'all':
        from dialoc_ros.model.floors import floor_report, predict_all_floors

        beliefs, outcomes = predict_all_floors(model.to(dev), data, dev, decode=decodes[0],
                                               progress=progress, pick=floor_pick)
        floor_extra['floors'] = {**floor_report(outcomes), 'pick': floor_pick}
    elif floors == 'given':
        beliefs = predict(model.to(dev), data, dev, progress=progress, decode=decodes[0],
                          map_extra=map_extra,
                          text_extra=text_extra_for(data.episodes) if text_extra_for else None)
    else:
        raise ValueError(f'floors {floors!r}: expected given or all')
    seconds = time.perf_counter() - started
    results = {}
    for rule in decodes:
        decoded = beliefs if rule == decodes[0] else redecode(beliefs, dataset, rule)
        where = Path(out) if len(decodes) == 1 else Path(out) / rule
        results[rule] = _write_evaluation(decoded, dataset, config, split, where, mode, style,
                                          rule, seconds, figures, progress, data_root,
                                          floor_extra, warn=rule == decodes[0], floors=floors)
    return results[decodes[0]] if len(decodes) == 1 else results


def _write_evaluation(beliefs: list[EpisodeBelief], dataset: WayDataset, config: Config,
                      split: str, out: Path, mode: str, style: str, decode: str,
                      seconds: float, figures: bool, progress: bool, data_root: Path | str,
                      extra: dict[str, Any] | None = None, warn: bool = True,
                      floors: str = 'given') -> dict[str, Any]:
    """Score decoded beliefs and write predictions, metrics and figures to ``out``."""
    per_turn = mode == 'multi'
    metrics = score_beliefs(dataset, beliefs, per_turn)
    report = against_ceiling(dataset, split, beliefs, warn, floors) if per_turn and \
        has_facts(data_root, split) else None
    if report is not None:
        metrics['ceiling'] = report
    metrics.update(split=split, mode=mode, map_style=style, decode=decode,
                   arch=config.model.arch,
                   model_mode=config.model.mode,
                   seconds_per_episode=round(seconds / max(len(beliefs), 1), 4))
    metrics.update(extra or {})
    out.mkdir(parents=True, exist_ok=True)
    write_predictions(out / 'predictions.json', to_predictions(beliefs, per_turn))
    write_metrics(out, metrics)
    if figures:
        from dialoc_ros.model.figures import write_figures

        write_figures(out, metrics, beliefs, dataset, style)
    (out / 'config.json').write_text(json.dumps(config.to_dict(), indent=1) + '\n')
    if progress:
        print(format_metrics(metrics, f'{config.model.arch}-{config.model.mode} on {split} '
                             f'({mode}-shot, {style} maps, {decode} decode)'))
        if 'ceiling' in metrics:
            print(format_ceiling(metrics['ceiling']))
        if 'floors' in metrics:
            from dialoc_ros.model.floors import format_floor_report

            print(format_floor_report(metrics['floors']))
    return metrics
