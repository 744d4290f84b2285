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
Evaluation with the floor unknown: the dialog read on every floor's map, one belief over all.

``predict_all_floors`` runs the model over each floor of an episode's building, weighs the
floors by their log mass (:mod:`dialoc_ros.data.floors`: each turn's marginal likelihood and the
turn's floor words), picks the most probable floor after each turn and decodes that floor's
belief there (``pick='likeliest'``), or picks the floor and waypoint together (``'joint'``: the
floor whose share times its acc5 score, the belief within 5 m of its best waypoint, is highest,
which maximises the expected Acc@5 over the building). Scoring is then the usual geodesic one,
which crosses floors by the stairs (as Graph_LED's all-floors setting). ``floor_report`` says
how often the picked floor was right.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from dialoc_ros.data.floors import FloorMass, pick_floor, weigh_shares
from dialoc_ros.data.scoring import BeliefDecoder, EpisodeBelief, probability_at_pixel
from dialoc_ros.model import fact_filter
from dialoc_ros.model.base import bf16_autocast, TurnByTurn
from dialoc_ros.model.data import collate, EpisodeDataset, normalise, turn_texts
import numpy as np
import torch


@dataclass
class FloorOutcome:
    """Which floor an episode's belief picked after each turn, against the observer's."""

    levels: list[int]                  # the building's floors
    picked: list[int]                  # per turn
    true_floors: list[int]             # per turn: the observer's
    probabilities: np.ndarray          # [T, floors] each floor's share after each turn
    named: bool                        # some turn's words named the floor


def turn_log_evidence(logits: torch.Tensor, evidence: torch.Tensor | None) -> torch.Tensor:
    """
    Each turn's log marginal likelihood of the map, [B, T], from heatmap logits [B, T, h, w].

    With a Bayes filter's evidence E_t: ``logsumexp(B_t) - logsumexp(B_t - E_t)``. Without one
    (a model that reads the whole state anew each turn) the heatmap's own level stands for the
    floor's log mass, given here as its change from the turn before.
    """
    flat = logits.float().flatten(-2)
    level = flat.logsumexp(-1)
    if evidence is not None:
        return level - (flat - evidence.float().flatten(-2)).logsumexp(-1)
    return torch.cat([level[:, :1], level[:, 1:] - level[:, :-1]], dim=1)


@torch.no_grad()
def predict_all_floors(model: TurnByTurn, data: EpisodeDataset, device: torch.device,
                       decode: str = 'argmax', batch_size: int = 16, progress: bool = True,
                       bf16: bool = False, pick: str = 'likeliest'
                       ) -> tuple[list, list[FloorOutcome]]:
    """
    :func:`dialoc_ros.model.evaluate.predict` with the floor unknown; ``pick`` as above.

    Each belief's ``floors`` are the floors picked, its ``probabilities`` that floor's belief;
    the outcomes (one per belief) say which floors were picked and why, for
    :func:`floor_report`.
    """
    from tqdm import tqdm

    if data.text_form != 'turns':
        raise ValueError('--floors all needs a multi-shot model read turn by turn')
    if pick == 'joint' and decode != 'acc5':
        raise ValueError(f'the joint floor pick weighs acc5 scores; decode {decode!r} has none')
    model.eval()
    loader = torch.utils.data.DataLoader(data, batch_size=batch_size, shuffle=False,
                                         collate_fn=collate)
    autocast = bf16_autocast(bf16, device)
    decoder = BeliefDecoder(decode)
    room_facts = data.config.model.room_facts
    out, outcomes, fact_maps = [], [], {}
    for batch in tqdm(loader, desc='evaluating all floors', unit='batch',
                      disable=not progress, leave=False):
        batch = batch.to(device)
        episodes = [data.episodes[int(i)] for i in batch.index]
        levels = [data.dataset.floors(e.scan) for e in episodes]
        per_floor_probs, per_floor_evidence, per_floor_worth = [], [], []
        for k in range(max(len(v) for v in levels)):
            at = [v[min(k, len(v) - 1)] for v in levels]
            maps = torch.stack([data.maps.get(e.scan, f, data.style)
                                for e, f in zip(episodes, at)]).to(device)
            rooms = torch.stack([data.maps.rooms(e.scan, f, data.style,
                                                 data.config.model.cell_hw)
                                 for e, f in zip(episodes, at)]).to(device) if room_facts \
                else None
            with autocast:
                logits, evidence = model(normalise(maps), batch.texts, batch.text_masks,
                                         with_evidence=True, rooms=rooms)
            per_floor_evidence.append(turn_log_evidence(logits, evidence).cpu().numpy())
            facts = fact_filter.batch_evidence(model, data, batch, at,
                                               tuple(logits.shape[-2:]), fact_maps)
            if facts is not None:         # within the floor; its mass the model's, or joint
                facts = facts.to(logits.device)
                if model.config.fact_floors:
                    per_floor_worth.append(fact_filter.log_worth(logits, facts).cpu().numpy())
                logits = logits.float() + facts
            per_floor_probs.append(torch.softmax(logits.float().flatten(-2), -1)
                                   .view_as(logits).cpu().numpy())
        for i, e in enumerate(episodes):
            texts = turn_texts(e, False, data.config.train.max_turns)
            n, first = len(texts), e.num_turns - len(texts)
            mass = FloorMass(list(levels[i]))
            picked, shares, probs, conf, truth = [], [], [], [], []
            nodes = data.dataset.scan_nodes(e.scan)
            for t in range(n):
                p = mass.add_turn([per_floor_evidence[k][i, t]
                                   for k in range(len(levels[i]))], texts[t])
                if per_floor_worth:
                    p = weigh_shares(p, [per_floor_worth[k][i, t] for k in range(len(levels[i]))])
                likeliest = pick == 'likeliest' or len(levels[i]) < 2
                k = int(np.argmax(p)) if likeliest else pick_floor(
                    p, [float(decoder.scores(nodes, f, per_floor_probs[j][i, t])[1].max())
                        for j, f in enumerate(levels[i])], pick)
                loc = e.turn_location(first + t)
                picked.append(levels[i][k])
                shares.append(p)
                probs.append(per_floor_probs[k][i, t])
                truth.append(loc.floor)
                true_k = levels[i].index(loc.floor) if loc.floor in levels[i] else k
                conf.append(float(p[true_k]) * probability_at_pixel(
                    per_floor_probs[true_k][i, t], loc.pixel_xy))
            viewpoints = [decoder(nodes, f, b) for f, b in zip(picked, probs)]
            out.append(EpisodeBelief(e, np.stack(probs), viewpoints, conf, picked))
            outcomes.append(FloorOutcome(list(levels[i]), picked, truth, np.stack(shares),
                                         mass.named))
    return out, outcomes


def floor_report(outcomes: list[FloorOutcome]) -> dict[str, Any]:
    """How often the floor picked after the last turn is the observer's, overall and named."""
    def rate(chosen: list[FloorOutcome], turn: int = -1) -> dict[str, Any]:
        right = [o.picked[turn] == o.true_floors[turn] for o in chosen]
        return {'episodes': len(right),
                'picked_floor_pct': round(100.0 * float(np.mean(right)), 2) if right else None}

    several = [o for o in outcomes if len(o.levels) > 1]
    return {'selection': 'all', 'multi_floor': rate(several),
            'named': rate([o for o in several if o.named]),
            'not_named': rate([o for o in several if not o.named]),
            'multi_floor_after_first_turn': rate(several, 0)}


def format_floor_report(report: dict[str, Any]) -> str:
    """One line per group of :func:`floor_report`: episodes and the picked-floor rate."""
    lines = ["floor unknown: floor picked after the last turn is the observer's"]
    for key, name in (('multi_floor', 'multi-floor buildings'), ('named', 'dialog names it'),
                      ('not_named', 'dialog does not'),
                      ('multi_floor_after_first_turn', 'after the first turn')):
        r = report[key]
        pct = '-' if r['picked_floor_pct'] is None else f'{r["picked_floor_pct"]:.2f} %'
        lines.append(f'  {name:<24} {r["episodes"]:>5} episodes  {pct}')
    return '\n'.join(lines)
