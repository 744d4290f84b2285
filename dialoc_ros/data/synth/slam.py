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
The ``slam`` map style: an occupancy map made as a robot's 2-D lidar SLAM makes it.

A robot walks the floor's waypoints (a greedy tour over the nav graph that skips some rooms, so
they stay unknown) and scans every ``pose_step_m`` with a 360-beam lidar at ``SCAN_HEIGHT_M``.
The beams run over a scan-height obstacle raster on a map_server grid (``cell_m``, 5 cm): walls
of jittered thickness and offset; furniture as a beam at that height meets it (table, chair,
desk and bench legs as dots, beds, sofas, cabinets and the like as solid boxes whose near edges
are what a beam hits, a pot for a plant, a pedestal for a toilet or sink; nothing for rugs,
mats, low tables, showers or wall-mounted things); windows are glass (open) or keep their
mullions. A cell a beam passed is free, one where beams end occupied, any other unknown (a beam
with no return within range frees ``missing_ray_m``, as cartographer does). Noise: range noise,
dropped returns, speckle, and an optional slight rotation. The grid is then drawn at the map's
1200 x 700 pixels (nearest cell), so waypoint pixels line up with every other style. Numpy and
scipy only; deterministic per seed.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from dialoc_ros.data.geometry import OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN
from dialoc_ros.data.synth.buildings import Building, Floor, Item, Rect, WALL_M
from dialoc_ros.data.synth.graph import NavGraph
from dialoc_ros.data.synth.render import _local, _wall_segments
from dialoc_ros.data.way import MAP_HEIGHT_PX, MAP_WIDTH_PX
import numpy as np
from PIL import Image, ImageDraw
from scipy import ndimage

SCAN_HEIGHT_M = 0.25
# What a beam at scan height meets, per furniture kind (kinds not named: nothing).
LEGGED = {'dining table', 'kitchen table', 'desk', 'bench', 'weight bench'}
SOLID = {'bed', 'sofa', 'armchair', 'cabinet', 'wardrobe', 'bookshelf', 'shelves', 'counter',
         'fridge', 'stove', 'washing machine', 'dryer', 'bathtub', 'fireplace', 'treadmill',
         'nightstand', 'stairs', 'piano'}


@dataclass(frozen=True)
class SlamConfig:
    """How the simulated robot maps a floor."""

    cell_m: float = 0.05             # map_server's usual resolution
    beams: int = 360
    max_range_m: float = 12.0
    missing_ray_m: float = 5.0       # free space along a beam with no return
    pose_step_m: float = 1.0         # scans along the walk
    skip_room_p: float = 0.15        # chance a room (not the hallway) is never entered
    range_noise_m: float = 0.02
    dropout_p: float = 0.03          # returns lost
    wall_scale: tuple[float, float] = (0.8, 1.6)   # wall thickness jitter
    wall_offset_m: float = 0.02
    glass_p: float = 0.6             # windows the beams pass; the others keep their mullions
    speckle_p: float = 3e-4          # free cells turned occupied
    robot_radius_m: float = 0.2      # the robot's footprint is free
    rotation_deg: float = 0.0        # a slight global rotation (0: the map lines up exactly)


def exploration_walk(rng: np.random.Generator, floor: Floor, graph: NavGraph,
                     skip_room_p: float) -> tuple[list[int], set[int]]:
    """
    Return a walk over the floor's waypoints (node indices in order) and the rooms skipped.

    The walk starts in the hallway and goes to the nearest waypoint not yet visited by the
    shortest path, until every waypoint outside the skipped rooms was passed.
    """
    on_floor = [i for i, n in enumerate(graph.nodes) if n.floor == floor.level]
    halls = {r.index for r in floor.rooms if r.room_type == 'hallway'} or {0}
    skipped = {r.index for r in floor.rooms
               if r.index not in halls and rng.random() < skip_room_p}
    todo = [i for i in on_floor if graph.nodes[i].room not in skipped]
    start = [i for i in todo if graph.nodes[i].room in halls] or todo
    walk = [start[int(rng.integers(len(start)))]]
    left = set(todo) - {walk[0]}
    geo = graph.geodesic_m
    while left:
        rest = sorted(left)
        j = rest[int(np.argmin(geo[walk[-1], rest]))]
        if not np.isfinite(geo[walk[-1], j]):
            walk.append(j)                  # another component: the robot is carried there
            left.discard(j)
            continue
        for k in graph.path(walk[-1], j)[1:]:
            if graph.nodes[k].floor == floor.level:
                walk.append(k)
                left.discard(k)
                skipped.discard(graph.nodes[k].room)
    return walk, skipped


def walk_poses_m(graph: NavGraph, walk: list[int], step_m: float) -> np.ndarray:
    """Scan poses [N, 2] (x, y metres, y down) every ``step_m`` along the walk's edges."""
    xy = np.array([graph.nodes[i].xy for i in walk], dtype=np.float64)
    out = [xy[:1]]
    for a, b in zip(xy[:-1], xy[1:]):
        n = max(1, int(math.ceil(np.hypot(*(b - a)) / step_m)))
        t = np.arange(1, n + 1)[:, None] / n
        out.append(a + (b - a) * t)
    return np.concatenate(out)


def _disc(pen: ImageDraw.ImageDraw, s: float, x: float, y: float, r_m: float) -> None:
    pen.ellipse([(x - r_m) * s, (y - r_m) * s, (x + r_m) * s, (y + r_m) * s], fill=1)


def _legs(pen: ImageDraw.ImageDraw, s: float, r: Rect, inset_m: float = 0.05) -> None:
    for x in (r.x0 + inset_m, r.x1 - inset_m):
        for y in (r.y0 + inset_m, r.y1 - inset_m):
            _disc(pen, s, x, y, 0.03)


def _furniture(pen: ImageDraw.ImageDraw, s: float, item: Item) -> None:
    """Draw what a beam at scan height meets of ``item``."""
    k, r = item.kind, item.rect
    if k in SOLID:
        pen.rectangle([r.x0 * s, r.y0 * s, r.x1 * s, r.y1 * s], fill=1)
    elif k in LEGGED:
        _legs(pen, s, r)
        if k in ('dining table', 'kitchen table'):      # the chairs the floor plan draws
            for fx in (0.25, 0.75):
                for top in (True, False):
                    cx, cy = r.x0 + fx * r.w, r.y0 - 0.28 if top else r.y1 + 0.28
                    _legs(pen, s, Rect(cx - 0.2, cy - 0.18, cx + 0.2, cy + 0.18), 0.03)
        elif k == 'desk':                                # the office chair's column
            c = _local(item, 0.55, 0.75, 0.85, 1.1).center
            _disc(pen, s, c[0], c[1], 0.05)
    elif k == 'plant':
        c = r.center
        _disc(pen, s, c[0], c[1], 0.3 * min(r.w, r.h))
    elif k == 'toilet':
        t = _local(item, 0.3, 0.15, 0.7, 0.8)
        pen.rectangle([t.x0 * s, t.y0 * s, t.x1 * s, t.y1 * s], fill=1)
    elif k == 'sink':
        c = r.center
        _disc(pen, s, c[0], c[1], 0.08)


def scan_raster(rng: np.random.Generator, building: Building, floor: Floor,
                cfg: SlamConfig) -> np.ndarray:
    """Return the scan-height obstacles of ``floor`` on the grid: bool [rows, cols]."""
    s = 1.0 / cfg.cell_m
    w = int(math.ceil(MAP_WIDTH_PX / building.px_per_m * s))
    h = int(math.ceil(MAP_HEIGHT_PX / building.px_per_m * s))
    image = Image.new('L', (w, h), 0)
    pen = ImageDraw.Draw(image)
    for (x0, y0), (x1, y1), t in _wall_segments(floor):
        t_m = t * float(rng.uniform(*cfg.wall_scale))
        d = float(rng.normal(0.0, cfg.wall_offset_m))
        dx, dy = (0.0, d) if y0 == y1 else (d, 0.0)
        pen.line([(x0 + dx) * s, (y0 + dy) * s, (x1 + dx) * s, (y1 + dy) * s], fill=1,
                 width=max(1, round(t_m * s)))
    half = WALL_M * 0.85
    for room in floor.rooms:
        r = room.rect
        for x, y in ((r.x0, r.y0), (r.x1, r.y0), (r.x0, r.y1), (r.x1, r.y1)):
            pen.rectangle([(x - half) * s, (y - half) * s, (x + half) * s, (y + half) * s],
                          fill=1)
    for win in floor.windows:
        (x0, y0), (x1, y1) = win.p0, win.p1
        pen.line([x0 * s, y0 * s, x1 * s, y1 * s], fill=0,
                 width=round(WALL_M * 1.7 * cfg.wall_scale[1] * s) + 2)
        if rng.random() >= cfg.glass_p:                 # a frame with mullions
            n = max(2, int(round(np.hypot(x1 - x0, y1 - y0) / 0.6)) + 1)
            for t in np.linspace(0.0, 1.0, n):
                _disc(pen, s, x0 + (x1 - x0) * t, y0 + (y1 - y0) * t, 0.04)
    for room in floor.rooms:
        for item in room.items:
            _furniture(pen, s, item)
    return np.asarray(image, dtype=bool)


def cast(rng: np.random.Generator, raster: np.ndarray, poses: np.ndarray, cfg: SlamConfig
         ) -> tuple[np.ndarray, np.ndarray]:
    """
    Cast the lidar from ``poses`` [N, 2] (grid cells, x=col, y=row) over ``raster``.

    Return (passes, hits): per cell, how many beams crossed it and how many ended in it.
    """
    h, w = raster.shape
    flat = np.append(raster.ravel(), False)          # the last cell: outside the grid
    reach = cfg.max_range_m / cfg.cell_m
    t = np.arange(0.5, reach, 1.0, dtype=np.float32)
    angles = (np.arange(cfg.beams) + rng.random()) * (2 * np.pi / cfg.beams)
    cos, sin = np.cos(angles).astype(np.float32), np.sin(angles).astype(np.float32)
    dx, dy = cos[:, None] * t, sin[:, None] * t        # [beams, samples]
    passes = np.zeros(h * w + 1, np.int64)
    hits = np.zeros(h * w + 1, np.int64)
    missing = cfg.missing_ray_m / cfg.cell_m
    for chunk in np.array_split(poses, max(1, len(poses) // 16)):
        cols = (chunk[:, 0, None, None].astype(np.float32) + dx).astype(np.int32)
        rows = (chunk[:, 1, None, None].astype(np.float32) + dy).astype(np.int32)
        index = np.where((cols >= 0) & (cols < w) & (rows >= 0) & (rows < h),
                         rows * w + cols, h * w)
        blocked = flat[index]
        first = np.argmax(blocked, axis=2)
        returned = np.take_along_axis(blocked, first[..., None], 2)[..., 0]
        kept = rng.random(returned.shape) >= cfg.dropout_p
        r = np.where(returned, t[first] + rng.normal(0.0, cfg.range_noise_m / cfg.cell_m,
                                                     returned.shape), missing)
        free = (t < (r - 0.5)[..., None]) & kept[..., None]
        passes += np.bincount(index[free], minlength=h * w + 1)
        hx = np.floor(chunk[:, 0, None] + cos * r).astype(np.int64)
        hy = np.floor(chunk[:, 1, None] + sin * r).astype(np.int64)
        end = returned & kept & (hx >= 0) & (hx < w) & (hy >= 0) & (hy < h)
        hits += np.bincount((hy * w + hx)[end], minlength=h * w + 1)
    passes, hits = passes[:-1], hits[:-1]
    return passes.reshape(h, w), hits.reshape(h, w)


def render_slam(building: Building, floor: Floor, graph: NavGraph, seed: int = 0,
                cfg: SlamConfig | None = None) -> np.ndarray:
    """Render the ``slam`` map of ``floor``: [row, col] uint8 at 700 x 1200, map_server codes."""
    cfg = cfg or SlamConfig()
    rng = np.random.default_rng([seed, floor.level, 0x51A])
    raster = scan_raster(rng, building, floor, cfg)
    walk, _ = exploration_walk(rng, floor, graph, cfg.skip_room_p)
    s = 1.0 / cfg.cell_m
    poses = walk_poses_m(graph, walk, cfg.pose_step_m) * s
    passes, hits = cast(rng, raster, poses, cfg)
    occupied = (hits > 0) & (hits >= 0.2 * passes)
    grid = np.full(raster.shape, OCC_UNKNOWN, np.uint8)
    grid[passes > 0] = OCC_FREE
    speckle = (grid == OCC_FREE) & (rng.random(grid.shape) < cfg.speckle_p)
    grid[occupied | speckle] = OCC_OCCUPIED
    # Where the robot drove is free, and so is where a person stands (the waypoints).
    stood = np.zeros(raster.shape, bool)
    nodes = np.array([n.xy for n in graph.nodes if n.floor == floor.level]) * s
    for where, radius_m in ((poses, cfg.robot_radius_m), (nodes, 0.1)):
        mark = np.zeros(raster.shape, bool)
        c = np.clip(np.floor(where).astype(np.int64), 0, [raster.shape[1] - 1,
                                                          raster.shape[0] - 1])
        mark[c[:, 1], c[:, 0]] = True
        r = max(1, int(round(radius_m * s)))
        yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
        stood |= ndimage.binary_dilation(mark, xx ** 2 + yy ** 2 <= r * r)
    grid[stood & (grid == OCC_OCCUPIED)] = OCC_FREE
    grid[stood & (passes > 0)] = OCC_FREE
    if cfg.rotation_deg:
        grid = ndimage.rotate(grid, cfg.rotation_deg, reshape=False, order=0,
                              cval=OCC_UNKNOWN)
    rows = np.minimum(((np.arange(MAP_HEIGHT_PX) + 0.5) / building.px_per_m * s).astype(int),
                      grid.shape[0] - 1)
    cols = np.minimum(((np.arange(MAP_WIDTH_PX) + 0.5) / building.px_per_m * s).astype(int),
                      grid.shape[1] - 1)
    return np.ascontiguousarray(grid[np.ix_(rows, cols)])
