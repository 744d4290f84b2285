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
A small hand-made dataset in the real WAY layout, for the reader and scorer tests.

Everything here is written by hand to mirror the public WAY release (not by the project's
synthetic generator), so the tests read the same structure the real files have:

* scan ``SCAN_ONE`` has one floor (0), 60 px per 3 m (20 px/m). Its nodes A0..A4 lie on the
  row y = 350 at 0, 3, 6, 9 and 15 m from A0 (x = 100, 160, 220, 280, 400 px), and the graph
  is that line, so the geodesic distance between Ai and Aj is the difference of their metres.
  A5 (x = 500) is on the map but has no geodesic distances (it must never be snapped to).
* scan ``SCAN_TWO`` has two floors. Floor 0 (45 px per 3 m, 15 px/m): B0, B1, B2 on y = 300
  at 0, 10 and 20 m (x = 200, 350, 500). Floor 1 (90 px per 3 m, 30 px/m): B3 at x = 200
  (right above B0, same pixel) and B4 at x = 560 (12 m from B3). The stairs B0-B3 are 5 m, so
  e.g. B2-B4 = 20 + 5 + 12 = 37 m.

Episode ids are short digit strings as in WAY (``'3041'``); viewpoints are 32-hex ids.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from PIL import Image, ImageDraw

SCAN_ONE = 'Xu7mNf2qRpA'
SCAN_TWO = 'Zk3vWb9TcLe'
MAP_SIZE = (1200, 700)  # PIL size: (width, height)

# Short node name -> (scan, floor, [x, y] pixel, position in metres along the scan's graph).
_NODES = {
    'A0': (SCAN_ONE, 0, [100, 350], (0.0, 0.0)),
    'A1': (SCAN_ONE, 0, [160, 350], (3.0, 0.0)),
    'A2': (SCAN_ONE, 0, [220, 350], (6.0, 0.0)),
    'A3': (SCAN_ONE, 0, [280, 350], (9.0, 0.0)),
    'A4': (SCAN_ONE, 0, [400, 350], (15.0, 0.0)),
    'A5': (SCAN_ONE, 0, [500, 350], (20.0, 0.0)),
    'B0': (SCAN_TWO, 0, [200, 300], (0.0, 0.0)),
    'B1': (SCAN_TWO, 0, [350, 300], (10.0, 0.0)),
    'B2': (SCAN_TWO, 0, [500, 300], (20.0, 0.0)),
    'B3': (SCAN_TWO, 1, [200, 300], (0.0, 0.0)),
    'B4': (SCAN_TWO, 1, [560, 300], (12.0, 0.0)),
}
UNSCORED_NODE = 'A5'
THREE_METER_RADIUS = {SCAN_ONE: {0: 60.0}, SCAN_TWO: {0: 45.0, 1: 90.0}}

# Geodesic distances in metres, by hand (symmetric; the diagonal is 0).
_GEODESIC_ONE = {'A0': 0.0, 'A1': 3.0, 'A2': 6.0, 'A3': 9.0, 'A4': 15.0}
_GEODESIC_TWO = {
    ('B0', 'B1'): 10.0, ('B0', 'B2'): 20.0, ('B1', 'B2'): 10.0,
    ('B0', 'B3'): 5.0, ('B3', 'B4'): 12.0,
    ('B0', 'B4'): 17.0, ('B1', 'B3'): 15.0, ('B1', 'B4'): 27.0,
    ('B2', 'B3'): 25.0, ('B2', 'B4'): 37.0,
}


def viewpoint(name: str) -> str:
    """Return the 32-hex viewpoint id of the short node name ``name`` (e.g. ``'A0'``)."""
    scan = _NODES[name][0]
    return hashlib.md5(f'{scan}/{name}'.encode()).hexdigest()


def geodesic_m(a: str, b: str) -> float:
    """Return the hand-chosen geodesic distance between two short node names, in metres."""
    if a == b:
        return 0.0
    if a in _GEODESIC_ONE and b in _GEODESIC_ONE:
        return abs(_GEODESIC_ONE[a] - _GEODESIC_ONE[b])
    return _GEODESIC_TWO.get((a, b), _GEODESIC_TWO.get((b, a)))


def _socket(episode_id: str) -> str:
    return hashlib.sha1(f'socket-{episode_id}'.encode()).hexdigest()


def _step(name: str) -> list[Any]:
    _, floor, pixel, _ = _NODES[name]
    return [viewpoint(name), list(pixel), floor]


def _final(name: str) -> dict[str, Any]:
    _, floor, pixel, mesh = _NODES[name]
    return {'viewPoint': viewpoint(name), 'floor': floor, 'pixel_coord': list(pixel),
            'mesh_coord': [mesh[0] + 0.25, mesh[1] - 0.5]}


def _episode(episode_id: str, scan: str, dialog: list[str],
             turns: list[list[str]] | None, final: str | None) -> dict[str, Any]:
    """One record; ``turns`` and ``final`` are None for the test split (as in WAY)."""
    record: dict[str, Any] = {'episodeId': episode_id, 'scanName': scan, 'dialogArray': dialog}
    if final is not None:
        nav = []
        for turn in turns or []:
            for name in turn:
                if not nav or nav[-1] != viewpoint(name):
                    nav.append(viewpoint(name))
        record['finalLocation'] = _final(final)
        record['navPath'] = nav
        record['detailedNavPath'] = [[_step(n) for n in turn] for turn in turns or []]
    record['socketId'] = _socket(episode_id)
    return record


def _dialog(n: int, tag: str) -> list[str]:
    """``n`` messages alternating Locator / Observer, starting with the Locator."""
    return [f'{tag} {"locator" if i % 2 == 0 else "observer"} message {i}' for i in range(n)]


def _splits() -> dict[str, list[dict[str, Any]]]:
    train = [
        _episode('101', SCAN_ONE, _dialog(4, 'tr101'), [['A0', 'A1'], ['A1', 'A2', 'A3']], 'A3'),
        # Odd length: ends on a Locator message; 2 complete turns, the last one on floor 1.
        _episode('102', SCAN_TWO, _dialog(5, 'tr102'), [['B1', 'B0'], ['B0', 'B3', 'B4']],
                 'B4'),
        # 3 turns but 2 recorded paths: turn 3 falls back to the final location.
        _episode('103', SCAN_ONE, _dialog(6, 'tr103'), [['A4', 'A3'], ['A3', 'A2']], 'A2'),
    ]
    expanded = train + [
        _episode('104', SCAN_TWO, _dialog(2, 'tr104'), [['B2', 'B1']], 'B1'),
    ]
    val_seen = [
        _episode('201', SCAN_ONE, _dialog(4, 'vs201'), [['A0', 'A1'], ['A1', 'A2']], 'A2'),
        _episode('202', SCAN_TWO, _dialog(2, 'vs202'), [['B0', 'B1']], 'B1'),
        _episode('203', SCAN_TWO, _dialog(5, 'vs203'), [['B2', 'B1', 'B0'], ['B0', 'B3', 'B4']],
                 'B4'),
    ]
    val_unseen = [
        _episode('301', SCAN_TWO, _dialog(4, 'vu301'), [['B4', 'B3'], ['B3']], 'B3'),
    ]
    test = [
        _episode('401', SCAN_ONE, _dialog(4, 'te401'), None, None),
        _episode('402', SCAN_TWO, _dialog(3, 'te402'), None, None),
    ]
    return {'train_data.json': train, 'train_expanded_data.json': expanded,
            'valSeen_data.json': val_seen, 'valUnseen_data.json': val_unseen,
            'test_data.json': test}


def _write_json(path: Path, obj: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=1), encoding='utf-8')


def _write_map(path: Path, scan: str, floor: int) -> None:
    """Draw a tiny RGBA floor plan: a grey room and a dark dot per node."""
    image = Image.new('RGBA', MAP_SIZE, (255, 255, 255, 0))
    draw = ImageDraw.Draw(image)
    draw.rectangle([50, 250, 650, 450], fill=(200, 200, 200, 255), outline=(0, 0, 0, 255))
    for s, f, (x, y), _ in _NODES.values():
        if s == scan and f == floor:
            draw.ellipse([x - 4, y - 4, x + 4, y + 4], fill=(30, 30, 30, 255))
    path.parent.mkdir(parents=True, exist_ok=True)
    image.save(path, compress_level=1)


def _connectivity(scan: str) -> list[dict[str, Any]]:
    names = [n for n, node in _NODES.items() if node[0] == scan]
    graph = []
    for name in names:
        _, floor, _, (x_m, y_m) = _NODES[name]
        z_m = 3.0 * floor + 1.5
        scored = name != UNSCORED_NODE
        links = [other != name and scored and other != UNSCORED_NODE for other in names]
        graph.append({
            'image_id': viewpoint(name),
            'pose': [1.0, 0.0, 0.0, x_m, 0.0, 1.0, 0.0, y_m, 0.0, 0.0, 1.0, z_m,
                     0.0, 0.0, 0.0, 1.0],
            'included': scored,
            'visible': list(links),
            'unobstructed': list(links),
            'height': 1.5,
        })
    return graph


def write_way_fixture(root: Path) -> dict[str, Any]:
    """
    Write the dataset under ``root`` (created) and return facts about it for the tests.

    The returned dict has ``root``, the scans (``scan_one``: one floor, ``scan_two``: floors 0
    and 1), ``vp`` (short node name to viewpoint id) and ``name`` (the inverse), ``pixel`` and
    ``floor`` per short name, ``unscored`` (the node without geodesic distances), ``geodesic_m``
    (a function of two short names), ``three_meter_radius`` and ``episodes`` (split file name to
    its episode ids).
    """
    root = Path(root)
    splits = _splits()
    for name, records in splits.items():
        _write_json(root / 'way_splits' / name, records)

    pix2mesh = {scan: {str(f): {'threeMeterRadius': r} for f, r in floors.items()}
                for scan, floors in THREE_METER_RADIUS.items()}
    _write_json(root / 'floorplans' / 'pix2meshDistance.json', pix2mesh)

    node2pix: dict[str, dict[str, Any]] = {SCAN_ONE: {}, SCAN_TWO: {}}
    for name, (scan, floor, pixel, _) in _NODES.items():
        node2pix[scan][viewpoint(name)] = [list(pixel), 1.5, floor]
    _write_json(root / 'floorplans' / 'allScans_Node2pix.json', node2pix)

    geodistance: dict[str, dict[str, dict[str, float]]] = {SCAN_ONE: {}, SCAN_TWO: {}}
    for a, (scan, *_) in _NODES.items():
        if a == UNSCORED_NODE:
            continue
        geodistance[scan][viewpoint(a)] = {
            viewpoint(b): geodesic_m(a, b) for b, (other, *_) in _NODES.items()
            if other == scan and b != UNSCORED_NODE}
    _write_json(root / 'geodistance_nodes.json', geodistance)

    for scan in (SCAN_ONE, SCAN_TWO):
        _write_json(root / 'connectivity' / f'{scan}_connectivity.json', _connectivity(scan))
        for floor in THREE_METER_RADIUS[scan]:
            _write_map(root / 'floorplans' / f'floor_{floor}' / f'{scan}_{floor}.png',
                       scan, floor)

    vp = {name: viewpoint(name) for name in _NODES}
    return {
        'root': root,
        'scan_one': SCAN_ONE,
        'scan_two': SCAN_TWO,
        'scans': sorted((SCAN_ONE, SCAN_TWO)),
        'vp': vp,
        'name': {v: k for k, v in vp.items()},
        'pixel': {name: tuple(node[2]) for name, node in _NODES.items()},
        'floor': {name: node[1] for name, node in _NODES.items()},
        'unscored': UNSCORED_NODE,
        'geodesic_m': geodesic_m,
        'three_meter_radius': THREE_METER_RADIUS,
        'episodes': {name: [r['episodeId'] for r in records]
                     for name, records in splits.items()},
        'odd_episode': '102',
    }
