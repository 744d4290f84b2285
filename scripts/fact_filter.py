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
Train the fact filter's turn reader, and score a checkpoint with the filter and without it.

  .venv/bin/python scripts/fact_filter.py train --data data/train147 --out runs/turn_reader.pt
  .venv/bin/python scripts/fact_filter.py score --reader runs/turn_reader.pt \
      --data data/held162 --map-style floorplan [--checkpoint default] [--weight 1] \
      [--out runs/ff.json]

``train`` reads the first ``--dialogs`` training dialogs of a synthetic root (its generator
facts are the labels). ``score`` prints valUnseen Acc@5 after the last turn (acc5 decode over
the waypoints, floor given) of the model alone and with the filter, the paired difference with
its 95 % bootstrap interval, and writes each episode's errors to ``--out`` when named.
See :mod:`dialoc_ros.model.fact_filter`.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dialoc_ros.data.facts import BenchmarkFacts
from dialoc_ros.data.scoring import BeliefDecoder, Prediction, score_episodes
from dialoc_ros.data.way import WayDataset
from dialoc_ros.model import checkpoint
from dialoc_ros.model import fact_filter as ff
from dialoc_ros.model.data import collate, normalise
from dialoc_ros.model.evaluate import build_eval_data
from dialoc_ros.model.text import text_cache_dir, TextCache, TextEncoder
import numpy as np
import torch


def train(args: argparse.Namespace) -> None:
    dataset, facts = WayDataset(args.data), BenchmarkFacts(args.data, 'train')
    encoder = TextEncoder()
    cache = TextCache(encoder, text_cache_dir(None) / f'text_{encoder.fingerprint}.pt')
    episodes = list(dataset.episodes('train'))[:args.dialogs or None]
    cache.fill([t for e in episodes for t in e.turn_texts(False)], 100, progress=False)
    features, slots, moves = [], [], []
    for e in episodes:
        said = facts.turns[e.episode_id]
        turns = e.turn_texts(False)
        if len(said) != len(turns):
            raise SystemExit(f'{args.data}: episode {e.episode_id}: {len(turns)} turns, '
                             f'{len(said)} in its facts')
        for text, t in zip(turns, said):
            features.append(cache.get(text, 100))
            slots.append(ff.slot_labels(t.facts))
            moves.append(ff.MOVES.index(t.moved))
    reader = ff.train_reader(features, np.stack(slots), moves, args.epochs, args.seed)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    ff.save_reader(reader, args.out)
    print(f'turn reader: {len(features)} turns of {len(episodes)} dialogs, {args.epochs} '
          f'epochs -> {args.out}')


def _interval(d: np.ndarray, seed: int = 0) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    means = [d[rng.integers(0, len(d), len(d))].mean() for _ in range(2000)]
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def score(args: argparse.Namespace) -> None:
    torch.set_num_threads(args.threads)
    reader = ff.load_reader(args.reader)
    model, config, _ = checkpoint.load(args.checkpoint)
    model.eval()
    encoder = TextEncoder(config.model.text_encoder, torch.device('cpu'),
                          config.model.text_layers)
    dataset = WayDataset(args.data)
    cache = text_cache_dir(None) / f'text_{encoder.fingerprint}_valUnseen.pt'
    data = build_eval_data(dataset, 'valUnseen', config, encoder, args.map_style, True, 0,
                           cache, progress=False, model=model)
    loader = torch.utils.data.DataLoader(data, batch_size=16, shuffle=False,
                                         collate_fn=collate)
    decoder, maps = BeliefDecoder('acc5'), {}
    picks: dict[str, dict[str, Prediction]] = {'model': {}, 'filter': {}}
    with torch.no_grad():
        for batch in loader:
            logits = model(normalise(batch.maps), batch.texts, batch.text_masks,
                           rooms=batch.rooms)
            probs = torch.softmax(logits.float().flatten(-2), -1).view_as(logits).numpy()
            for j, i in enumerate(batch.index):
                e, floors = data.episodes[int(i)], data[int(i)].floors
                floor, nodes = floors[-1], dataset.scan_nodes(e.scan)
                candidates, mass = decoder.node_belief(nodes, floor, probs[j, len(floors) - 1])
                key = (e.scan, floor)
                if key not in maps:
                    maps[key] = ff.read_map(model, dataset, e.scan, floor, args.map_style)
                rooms, reading, px_per_m = maps[key]
                xy = nodes.pixels_xy[candidates]
                filt = ff.FactFilter(ff.slot_probabilities(rooms, reading, xy[:, 1], xy[:, 0],
                                                           px_per_m))
                texts = batch.texts[j, :len(floors)]
                masks = batch.text_masks[j, :len(floors)]
                for said, to_room, within in reader.read(texts, masks):
                    filt.update(said, to_room, within)
                geo = nodes.geodesic_m[np.ix_(candidates, candidates)] <= 5.0
                for name, p in (('model', mass),
                                ('filter', ff.combine(mass, filt.log_evidence, args.weight))):
                    best = candidates[int(np.argmax(geo @ p))]
                    picks[name][e.episode_id] = Prediction(nodes.viewpoints[best], None)
    episodes = list(data.episodes)
    errors = {name: [s.error_m for s in score_episodes(dataset, episodes, p)]
              for name, p in picks.items()}
    hit = {name: (np.asarray(v) <= 5.0).astype(float) for name, v in errors.items()}
    d = hit['filter'] - hit['model']
    lo, hi = _interval(d)
    print(f'{args.data} {args.map_style}: {len(episodes)} episodes, Acc@5 model '
          f'{100 * hit["model"].mean():.1f} %, with the fact filter (weight {args.weight}) '
          f'{100 * hit["filter"].mean():.1f} %: {100 * d.mean():+.1f} [{100 * lo:+.1f}, '
          f'{100 * hi:+.1f}]')
    if args.out:
        out = Path(args.out)
        saved = json.loads(out.read_text()) if out.is_file() else {}
        saved[f'{args.data}:{args.map_style}'] = errors
        out.write_text(json.dumps(saved))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    sub = parser.add_subparsers(dest='command', required=True)
    t = sub.add_parser('train', help='train the turn reader on a synthetic root')
    t.add_argument('--data', required=True)
    t.add_argument('--out', required=True)
    t.add_argument('--dialogs', type=int, default=4000)
    t.add_argument('--epochs', type=int, default=120)
    t.add_argument('--seed', type=int, default=0)
    s = sub.add_parser('score', help='score a checkpoint with the filter and without it')
    s.add_argument('--reader', required=True)
    s.add_argument('--data', required=True)
    s.add_argument('--map-style', default='floorplan')
    s.add_argument('--checkpoint', default='default')
    s.add_argument('--weight', type=float, default=1.0)
    s.add_argument('--threads', type=int, default=2)
    s.add_argument('--out')
    args = parser.parse_args()
    train(args) if args.command == 'train' else score(args)


if __name__ == '__main__':
    main()
