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
``dialoc localize``: the localizer session for a person at a terminal, without ROS.

The map is a map_server YAML (with its PGM or PNG), a WAY floor plan
(``ROOT/floorplans/floor_F/SCAN_F.png``, whose scale and waypoints come from the dataset), or
any image with ``--resolution``. Turns are read from standard input, one per line; after each
the pose, the top hypotheses, the latency and the bank question that should narrow the belief
most are printed, and the overlay is written as a PNG.
"""

from __future__ import annotations

import json
from pathlib import Path
import re
import sys
from typing import TextIO

from dialoc_ros.data.geometry import pixels_to_map_m
from dialoc_ros.data.way import MAP_STYLE_TABLE
from dialoc_ros.localizer.maps import GridMap, load_map_file, MapError, overlay_rgb
import numpy as np

_WAY_FLOORPLAN = re.compile(r'^(?P<scan>.+)_(?P<floor>-?\d+)\.png$')


def load_any_map(path: Path, resolution_m: float | None) -> tuple[GridMap, np.ndarray | None]:
    """Load a map and, for a WAY floor plan, its waypoints ([N, 2] metres) from the dataset."""
    match = _WAY_FLOORPLAN.match(path.name)
    is_way = match and path.parent.name == f'floor_{match["floor"]}' and \
        path.parent.parent.name in {s.folder for s in MAP_STYLE_TABLE.values()} and \
        resolution_m is None
    if not is_way:
        return load_map_file(path, resolution_m), None
    from dialoc_ros.data.way import WayDataset

    dataset = WayDataset(path.parents[2])
    scan, floor = match['scan'], int(match['floor'])
    px_per_m = dataset.px_per_m(scan, floor)
    grid = load_map_file(path, 1.0 / px_per_m)
    nodes = dataset.scan_nodes(scan)
    on_floor = nodes.on_floor(floor)
    xy = pixels_to_map_m(nodes.pixels_xy[on_floor], grid.rows, px_per_m)
    return grid, xy


def read_waypoints(path: Path) -> np.ndarray:
    """Read waypoints: a JSON list of [x, y] (metres, map frame) or lines of ``x,y``."""
    if not path.is_file():
        raise MapError(f'{path}: waypoints file not found')
    text = path.read_text(encoding='utf-8')
    try:
        points = json.loads(text) if text.lstrip().startswith('[') else \
            [[float(v) for v in line.replace(',', ' ').split()[:2]]
             for line in text.splitlines() if line.strip() and not line.startswith('#')]
        xy = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    except (ValueError, json.JSONDecodeError) as e:
        raise MapError(f'{path}: expected a JSON list of [x, y] or lines "x,y" ({e})') from None
    return xy


def localize(map_path: Path, turns: TextIO, out: Path, checkpoint: str = 'default',
             resolution_m: float | None = None, waypoints: Path | None = None,
             top_k: int = 3, device: str = 'cpu', echo: TextIO = sys.stdout,
             decode: str | None = None, text_precision: str | None = None,
             runtime: str | None = None) -> int:
    """Run the session over the turns read from ``turns``; return the number applied."""
    from PIL import Image

    from dialoc_ros.localizer import DEFAULT_DECODE, DEFAULT_TEXT_PRECISION, \
        DEFAULT_RUNTIME
    from dialoc_ros.localizer.asked import DialogQuestions, next_question
    from dialoc_ros.localizer.choose import GAIN_UNITS, QuestionChooser
    from dialoc_ros.localizer.session import HYPOTHESIS_VALUES, LocalizerSession, TurnError

    grid, way_waypoints = load_any_map(map_path, resolution_m)
    session = LocalizerSession(checkpoint, device, top_k=top_k,
                               decode=decode or DEFAULT_DECODE,
                               text_precision=text_precision or DEFAULT_TEXT_PRECISION,
                               runtime=runtime or DEFAULT_RUNTIME)
    session.set_map(grid)
    points = read_waypoints(waypoints) if waypoints else way_waypoints
    dropped = session.set_waypoints(points)
    chooser = QuestionChooser(session)
    chooser.prepare()
    out.mkdir(parents=True, exist_ok=True)
    print(f'map {grid.cols} x {grid.rows} cells at {grid.resolution_m:.4f} m/cell, '
          f'{len(session.waypoints_xy)} waypoints' + (f' ({dropped} off the map ignored)'
                                                      if dropped else '')
          + f'; encoded in {session.map_encode_s * 1000:.0f} ms. One turn per line:',
          file=echo, flush=True)
    applied = 0
    questions, suggested = DialogQuestions(), None    # asked or answered; the last suggested
    for line in turns:
        try:
            belief = session.add_turn(line.replace('\\n', '\n'))
        except TurnError as e:
            print(f'  skipped: {e}', file=echo, flush=True)
            continue
        applied += 1
        for note in belief.warnings:
            print(f'  warning: {note}', file=echo)
        if belief.heard:
            print(f'  heard: {"; ".join(belief.heard)}', file=echo)
        x, y = belief.pose_xy
        sd = np.sqrt(np.diag(belief.covariance_xy))
        print(f'turn {belief.turn}: pose x={x:.2f} y={y:.2f} m (sd {sd[0]:.1f}, {sd[1]:.1f} m)'
              f', {belief.latency_s * 1000:.0f} ms', file=echo)
        print(f'  hypotheses, ranked by {HYPOTHESIS_VALUES[session.decode]} '
              f'({session.decode} decode):', file=echo)
        for rank, (hx, hy, score) in enumerate(belief.hypotheses, 1):
            print(f'  {rank}. x={hx:.2f} y={hy:.2f}  {score:.2f}', file=echo)
        path = out / f'turn_{belief.turn:02d}.png'
        Image.fromarray(overlay_rgb(grid.rgb, belief.heatmap)).save(path)
        print(f'  overlay: {path}', file=echo, flush=True)
        questions.observe(line.replace('\\n', '\n'), suggested)
        s, why = next_question(chooser, belief.probabilities, questions.done)
        suggested = None if s is None else s.question.qid
        if s is None:
            print(f'  next question: none ({why})', file=echo, flush=True)
            continue
        print(f'  next question: {s.wording} (expected gain {s.gain:.3f} '
              f'{GAIN_UNITS[chooser.criterion]}, '
              f'{s.seconds * 1000:.0f} ms)', file=echo, flush=True)
    return applied
