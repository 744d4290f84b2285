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
What a Bayes-filter checkpoint's per-turn evidence grounds, by the kind of fact the turn says.

For every turn of a synthetic split, the model's own evidence E_t of that turn (its head on
S_t, before it is added to the belief) is read as a distribution over the floor's waypoints,
and the script reports how much of it falls where the turn's facts alone hold (the ``alone``
sets of ``facts/``), against that set's share of the waypoints: a lift of 1 is a turn the
evidence ignores, 1 / share the most it can be. The accumulated belief B_t is read the same way
against the consistent set after the turn. Turns are grouped by the kinds of their facts.
A diagnostic checkpoint handed the generator's facts (``train.oracle_map_facts``,
``train.oracle_turn_facts``) is read with them, as ``scripts/oracle_map_facts.py`` scores it.

    python scripts/evidence_grounding.py --checkpoint CK --data ROOT --split valUnseen \
        [--facts ROOT_WITH_ALONE] [--limit N] [--out FILE.json]

``--facts`` names a root written with ``alone`` sets when ``--data`` was written before them
(the same seed and options give the same episodes).
"""

from __future__ import annotations

import argparse
from collections import defaultdict
import json
from pathlib import Path

from dialoc_ros.data.facts import BenchmarkFacts, FACT_GROUPS
from dialoc_ros.data.scoring import BeliefDecoder
from dialoc_ros.data.way import WayDataset
from dialoc_ros.model import checkpoint
from dialoc_ros.model.data import collate, MapStore, normalise
from dialoc_ros.model.evaluate import build_eval_data, handed
from dialoc_ros.model.text import TextEncoder
from dialoc_ros.model.train import oracle_inputs
import numpy as np
import torch


def _share(mass: np.ndarray, candidates: np.ndarray, index: dict[str, int],
           vps: list[str]) -> tuple[float, float]:
    """Return the mass on ``vps`` and their share of the floor's waypoints."""
    where = np.isin(candidates, [index[v] for v in vps])
    return float(mass[where].sum()), float(where.mean())


def grounding(model, config, dataset: WayDataset, facts: BenchmarkFacts, split: str,
              limit: int = 0, meta: dict | None = None) -> dict[str, dict[str, float]]:
    """
    Return, per group of fact kinds, the evidence's and the belief's mass on their sets.

    ``meta`` is an oracle checkpoint's payload: its writers then hand it what it was trained
    with.
    """
    model.eval()
    maps = MapStore(dataset, model.input_hw).use_model(model)
    data = build_eval_data(dataset, split, config, TextEncoder(
        config.model.text_encoder, torch.device('cpu'), config.model.text_layers),
        'floorplan', multi=True, limit=limit, progress=False, maps=maps)
    map_extra = text_extra = None
    if meta is not None:
        map_extra, text_extra_for = oracle_inputs(model, config, meta, dataset.root, split,
                                                  maps)
        text_extra = text_extra_for(data.episodes) if text_extra_for else None
    decoder = BeliefDecoder('acc5')
    rows: dict[str, list[tuple[float, float, float, float]]] = defaultdict(list)
    loader = torch.utils.data.DataLoader(data, batch_size=16, collate_fn=collate)
    with torch.no_grad():
        for batch in loader:
            tokens, texts = handed(model.encode(normalise(batch.maps), batch.rooms), batch,
                                   map_extra, text_extra)
            beliefs, evidence = model.run(tokens, texts, batch.text_masks, with_evidence=True)
            beliefs = torch.softmax(beliefs.flatten(-2), -1).view_as(beliefs).numpy()
            evidence = torch.softmax(evidence.flatten(-2), -1).view_as(evidence).numpy()
            for i, k in enumerate(batch.index.tolist()):
                e, sample = data.episodes[k], data[k]
                nodes = dataset.scan_nodes(e.scan)
                index = {vp: j for j, vp in enumerate(nodes.viewpoints)}
                first = e.num_turns - len(sample.floors)
                for t, floor in enumerate(sample.floors):
                    turn = facts.turns[e.episode_id][first + t]
                    group = '+'.join(sorted({FACT_GROUPS.get(f[0], f[0]) for f in turn.facts}))
                    cands, mass_e = decoder.node_belief(nodes, floor, evidence[i, t])
                    _, mass_b = decoder.node_belief(nodes, floor, beliefs[i, t])
                    on_e, share_e = _share(mass_e, cands, index, facts.alone_on_floor(
                        e.episode_id, first + t, floor))
                    on_b, share_b = _share(mass_b, cands, index, facts.consistent_on_floor(
                        e.episode_id, first + t, floor))
                    for key in (group, 'later turns' if first + t else 'first turns'):
                        rows[key].append((on_e, share_e, on_b, share_b))
    report = {}
    for group, values in sorted(rows.items(), key=lambda kv: -len(kv[1])):
        a = np.array(values)
        report[group] = {'turns': len(a), 'evidence_on_alone': round(a[:, 0].mean(), 3),
                         'alone_share': round(a[:, 1].mean(), 3),
                         'evidence_lift': round(float(a[:, 0].mean() / a[:, 1].mean()), 2),
                         'belief_on_consistent': round(a[:, 2].mean(), 3),
                         'consistent_share': round(a[:, 3].mean(), 3)}
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.strip().splitlines()[0])
    parser.add_argument('--checkpoint', required=True)
    parser.add_argument('--data', required=True, type=Path)
    parser.add_argument('--facts', type=Path, help='root with the alone sets (default: --data)')
    parser.add_argument('--split', default='valUnseen')
    parser.add_argument('--limit', type=int, default=0)
    parser.add_argument('--out', type=Path)
    args = parser.parse_args()
    model, config, meta = checkpoint.load(checkpoint.resolve(args.checkpoint), oracle=True)
    if config.model.accumulate != 'bayes':
        raise SystemExit(f'{args.checkpoint}: not a Bayes-filter checkpoint (no per-turn '
                         'evidence)')
    report = grounding(model, config, WayDataset(args.data),
                       BenchmarkFacts(args.facts or args.data, args.split), args.split,
                       args.limit, meta if config.train.oracle_facts else None)
    print(f'{"turn says":38s} {"turns":>6s} {"E on alone":>10s} {"share":>6s} {"lift":>5s} '
          f'{"B on cons.":>10s} {"share":>6s}')
    for group, r in report.items():
        if r['turns'] >= 20:
            print(f'{group:38s} {r["turns"]:6d} {r["evidence_on_alone"]:10.3f} '
                  f'{r["alone_share"]:6.3f} {r["evidence_lift"]:5.2f} '
                  f'{r["belief_on_consistent"]:10.3f} {r["consistent_share"]:6.3f}')
    if args.out:
        args.out.write_text(json.dumps(report, indent=1) + '\n')


if __name__ == '__main__':
    main()
