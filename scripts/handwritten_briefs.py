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
Write the briefs that hand-written dialog authors work from, and merge what they wrote.

``briefs ROOT OUT --authors 3 --per-author 32`` picks valUnseen episodes of a synthetic root
whose observer never moves, deals them out to the authors (every author gets spots in every
building), and writes per author one folder: a picture of each spot (the floor plan around it,
the spot as a red dot, north up) and ``spots.json`` with what is true there (the room, its
furniture with colours and where each piece is seen from the spot, its doors and what lies
behind them, its windows, the floor). No generated dialog is shown, so the wording is the
author's own. ``merge ROOT DIALOGS OUT`` turns an author's ``{episodeId: [messages...]}`` file
into a WAY split file with the episode's own ground truth (the same ids as the generated
episodes, so a template run and a hand-written run compare episode by episode);
``--train-buildings A,B`` writes two files, the part training may use and the test part.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from dialoc_ros.data.synth.observer import load_scenes, node_of
from dialoc_ros.data.way import WayDataset
import numpy as np
from PIL import Image, ImageDraw

CROP_M = 16.0          # the picture's side around the spot
COMPASS = ('east', 'south-east', 'south', 'south-west', 'west', 'north-west', 'north',
           'north-east')


def _bearing(dx_m: float, dy_m: float) -> str:
    """Compass word of a vector in metres with y pointing down the map (south)."""
    a = math.degrees(math.atan2(dy_m, dx_m)) % 360.0
    return COMPASS[int(((a + 22.5) % 360.0) // 45.0)]


def _where(spot: tuple[float, float], xy: tuple[float, float]) -> dict:
    dx, dy = xy[0] - spot[0], xy[1] - spot[1]
    return {'distance_m': round(math.hypot(dx, dy), 1), 'direction': _bearing(dx, dy)}


def _nearest_on_segment(p: tuple[float, float], a: tuple[float, float],
                        b: tuple[float, float]) -> tuple[float, float]:
    ab = (b[0] - a[0], b[1] - a[1])
    t = ((p[0] - a[0]) * ab[0] + (p[1] - a[1]) * ab[1]) / max(ab[0] ** 2 + ab[1] ** 2, 1e-9)
    t = min(1.0, max(0.0, t))
    return a[0] + t * ab[0], a[1] + t * ab[1]


def static_episodes(dataset: WayDataset, split: str) -> list:
    """Episodes whose observer stays on one waypoint for the whole dialog."""
    out = []
    for e in dataset.episodes(split):
        spots = {loc.viewpoint for turn in e.detailed_nav_path for loc in turn}
        if e.final is not None and len(spots) == 1 and e.num_turns >= 1:
            out.append(e)
    return out


def spot_facts(scene, viewpoint: str) -> dict:
    """What is true at ``viewpoint``: its room, furniture, doors, windows and floor."""
    node = node_of(scene, viewpoint)
    n = scene.graph.nodes[node]
    key = scene.room_of(node)
    floor = scene.building.floors[key[0]]
    room = floor.rooms[key[1]]
    spot = n.xy
    items = [{'kind': i.kind, 'colour': i.colour, **_where(spot, i.rect.center)}
             for i in room.items]
    doors = []
    for d in floor.doors_of(room.index):
        other = d.b if d.a == room.index else d.a
        doors.append({'leads_to': floor.rooms[other].room_type, **_where(spot, d.xy)})
    doors.sort(key=lambda d: d['distance_m'])
    windows = [_where(spot, _nearest_on_segment(spot, w.p0, w.p1))
               for w in floor.windows if w.room == room.index]
    return {
        'floor': 'ground floor' if key[0] == 0 else 'upper floor',
        'floors_in_building': len(scene.building.floors),
        'room': room.room_type,
        'room_size_m': [round(room.rect.w, 1), round(room.rect.h, 1)],
        'furniture': items, 'doors': doors, 'windows': windows,
        'note': 'directions are compass words on the picture: north is up',
    }


def spot_picture(dataset: WayDataset, scan: str, floor: int, xy_px: tuple[int, int],
                 px_per_m: float, path: Path) -> None:
    """Save the floor plan around the spot, the spot as a red dot, 2x enlarged."""
    rgba = dataset.load_map(scan, floor)
    h, w = rgba.shape[:2]
    half = int(CROP_M * px_per_m / 2)
    xy_px = (int(round(xy_px[0])), int(round(xy_px[1])))
    x0, y0 = max(0, xy_px[0] - half), max(0, xy_px[1] - half)
    x1, y1 = min(w, xy_px[0] + half), min(h, xy_px[1] + half)
    crop = Image.fromarray(rgba[y0:y1, x0:x1]).convert('RGBA')
    canvas = Image.new('RGBA', crop.size, (255, 255, 255, 255))
    canvas.alpha_composite(crop)
    canvas = canvas.convert('RGB').resize((crop.width * 2, crop.height * 2), Image.NEAREST)
    draw = ImageDraw.Draw(canvas)
    cx, cy = 2 * (xy_px[0] - x0), 2 * (xy_px[1] - y0)
    draw.ellipse([cx - 7, cy - 7, cx + 7, cy + 7], fill=(230, 20, 20), outline=(0, 0, 0))
    draw.text((6, 4), 'N ^', fill=(0, 0, 0))
    canvas.save(path)


def briefs(root: Path, out: Path, authors: int, per_author: int, split: str, seed: int) -> None:
    dataset = WayDataset(root)
    episodes = static_episodes(dataset, split)
    rng = np.random.default_rng(seed)
    by_scan: dict[str, list] = {}
    for e in episodes:
        by_scan.setdefault(e.scan, []).append(e)
    for pool in by_scan.values():
        rng.shuffle(pool)
    dealt: list[list] = [[] for _ in range(authors)]
    scans = sorted(by_scan)
    for r in range(max((len(v) for v in by_scan.values()), default=0)):
        for i, scan in enumerate(scans):     # the offset turns every author round the buildings
            mine = dealt[(i + r) % authors]
            if by_scan[scan] and len(mine) < per_author:
                mine.append(by_scan[scan].pop())
    scenes = load_scenes(root, sorted({e.scan for d in dealt for e in d}))
    for a, mine in enumerate(dealt, start=1):
        folder = out / f'author{a}'
        folder.mkdir(parents=True, exist_ok=True)
        spots = []
        for e in sorted(mine, key=lambda e: (e.scan, int(e.episode_id))):
            loc = e.final
            px_per_m = dataset.px_per_m(e.scan, loc.floor)
            picture = folder / f'spot_{e.episode_id}.png'
            spot_picture(dataset, e.scan, loc.floor, loc.pixel_xy, px_per_m, picture)
            spots.append({'episodeId': e.episode_id, 'scanName': e.scan,
                          'turns': e.num_turns, 'picture': picture.name,
                          **spot_facts(scenes[e.scan], loc.viewpoint)})
        (folder / 'spots.json').write_text(json.dumps(spots, indent=1), encoding='utf-8')
        print(f'{folder}: {len(spots)} spots')


def merge(root: Path, dialogs_path: Path, out: Path, split: str,
          train_buildings: frozenset[str] = frozenset()) -> None:
    dataset = WayDataset(root)
    written = json.loads(dialogs_path.read_text(encoding='utf-8'))
    records = {r['episodeId']: r for r in json.loads(
        (root / 'way_splits' / f'{split}_data.json').read_text(encoding='utf-8'))}
    merged = []
    for episode_id, messages in written.items():
        if episode_id not in records:
            raise SystemExit(f'{dialogs_path}: episode {episode_id} is not in {split} of {root}')
        if not messages or len(messages) < 2 or not all(isinstance(m, str) and m.strip()
                                                        for m in messages):
            raise SystemExit(f'{dialogs_path}: episode {episode_id}: expected a list of at '
                             'least two non-empty messages, Locator first')
        record = dict(records[episode_id])
        spot = record['detailedNavPath'][0][0]
        record['dialogArray'] = list(messages)
        record['detailedNavPath'] = [[spot] for _ in range(len(messages) // 2)]
        merged.append(record)
    dataset.episodes(split)     # the root reads, so the ids above were checked against it
    out.parent.mkdir(parents=True, exist_ok=True)
    parts = {out: merged}
    if train_buildings:         # the part training may use, and the test part it never sees
        stem = out.name[:-len('.json')] if out.name.endswith('.json') else out.name
        parts = {out.with_name(f'{stem}_train.json'):
                 [r for r in merged if r['scanName'] in train_buildings],
                 out.with_name(f'{stem}_test.json'):
                 [r for r in merged if r['scanName'] not in train_buildings]}
    for path, records in parts.items():
        path.write_text(json.dumps(records, indent=1) + '\n', encoding='utf-8')
        print(f'{path}: {len(records)} episodes')


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    sub = p.add_subparsers(dest='cmd', required=True)
    b = sub.add_parser('briefs')
    b.add_argument('root', type=Path)
    b.add_argument('out', type=Path)
    b.add_argument('--authors', type=int, default=3)
    b.add_argument('--per-author', type=int, default=32)
    b.add_argument('--split', default='valUnseen')
    b.add_argument('--seed', type=int, default=0)
    m = sub.add_parser('merge')
    m.add_argument('root', type=Path)
    m.add_argument('dialogs', type=Path)
    m.add_argument('out', type=Path)
    m.add_argument('--split', default='valUnseen')
    m.add_argument('--train-buildings', default='', metavar='SCAN,SCAN',
                   help='write OUT_train.json (these buildings) and OUT_test.json (the rest)')
    args = p.parse_args()
    if args.cmd == 'briefs':
        briefs(args.root, args.out, args.authors, args.per_author, args.split, args.seed)
    else:
        merge(args.root, args.dialogs, args.out, args.split,
              frozenset(b for b in args.train_buildings.split(',') if b))


if __name__ == '__main__':
    main()
