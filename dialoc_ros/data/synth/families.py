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
Building families: the registry of floor layouts the synthetic generator draws buildings from.

``hallway`` is :func:`dialoc_ros.data.synth.buildings.make_building`'s own layout (one hallway
across the plate), unchanged, so a benchmark of that family alone is byte-identical to one
written before families existed. The others (:data:`FAMILIES`) lay out their plates here:

- ``apartment``: rooms around a central living room, some reached only through another room;
- ``double``: two parallel corridors joined by a short one, rooms on three bands;
- ``lplate``: an L- or T-shaped plate, a corridor along its arm and another down its leg;
- ``office``: an open-plan office with cubicle desks, meeting rooms along one side, no corridor;
- ``school``: classrooms, a gym and a canteen along a corridor;
- ``ward``: many near-identical ward rooms on both sides of a corridor (a clinic or hotel);
- ``warehouse``: a storage hall of racks, a loading dock along one side, a few small rooms;
- ``branch``: a corridor tree cut at random, any number of corridors, rooms along each;
- ``ring`` (held out): a corridor loop round a core of rooms, rooms on all four outer sides;
- ``comb`` (held out): a spine corridor with two or three wing corridors down from it.

The two held out (:data:`HELD_OUT_FAMILIES`) are in no training mixture.

Every family keeps the generator's conventions: rooms are rectangles that tile the floor's part
of the plate, corridors have type :data:`~dialoc_ros.data.synth.buildings.CORRIDOR_TYPE`, every
room is reachable through doors, and a two-floor building has its stairs at the same place on
both floors, in the room ``Floor.stairs_room`` names. Room types that only these families have
(:data:`FAMILY_FURNITURE`) are not classes of the bundled model (``model.map_labels``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from dialoc_ros.data.synth.buildings import (
    _furnish, _split_band, Building, CORRIDOR_TYPE, Door, Floor, FLOOR_TONES, make_building,
    Rect, Room, ROOM_FURNITURE, ROOM_SIZE_RANK, STAIRS_M, WALL_M, Window)
from dialoc_ros.data.way import MAP_HEIGHT_PX, MAP_WIDTH_PX
import numpy as np

DEFAULT_FAMILY = 'hallway'
# Furniture of the room types only other families have: (kind, probability) as ROOM_FURNITURE.
FAMILY_FURNITURE = {
    'open office': [('desk', 1)] * 8 + [('plant', .6), ('cabinet', .5), ('bookshelf', .4),
                                        ('plant', .4)],
    'meeting room': [('dining table', 1), ('tv', .6), ('plant', .4), ('cabinet', .3)],
    'classroom': [('desk', 1)] * 5 + [('bookshelf', .6), ('cabinet', .5), ('plant', .3)],
    'canteen': [('dining table', 1), ('dining table', .8), ('counter', .9), ('fridge', .7),
                ('sink', .5), ('plant', .3)],
    'ward room': [('bed', 1), ('nightstand', .9), ('sink', .7), ('armchair', .4),
                  ('cabinet', .3)],
    'storage hall': [('shelves', 1)] * 8 + [('cabinet', .5), ('shelves', .6)],
    'loading dock': [('shelves', .6), ('bench', .5), ('cabinet', .4)],
}
ALL_FURNITURE = {**ROOM_FURNITURE, **FAMILY_FURNITURE}
SIZE_RANK = {**ROOM_SIZE_RANK, 'hallway': 0.3, 'open office': 1.0, 'meeting room': 0.5,
             'classroom': 0.8, 'canteen': 0.9, 'ward room': 0.4, 'storage hall': 1.0,
             'loading dock': 0.6}
_INSET_M = WALL_M / 2 + 0.05


class _Plan:
    """One floor being laid out: its rooms, doors and windows."""

    def __init__(self, plate: Rect):
        self.plate = plate
        self.rooms: list[Room] = []
        self.doors: list[Door] = []
        self.windows: list[Window] = []

    def room(self, rect: Rect, room_type: str = '') -> Room:
        """Add a room of ``rect`` (type drawn later when '')."""
        room = Room(len(self.rooms), rect, room_type)
        self.rooms.append(room)
        return room

    def connect(self, rng: np.random.Generator, a: Room, b: Room,
                avoid: tuple[Rect, ...] = ()) -> bool:
        """Put a door in the wall ``a`` and ``b`` share, away from ``avoid``; False if none."""
        p, q = a.rect, b.rect
        if abs(p.x1 - q.x0) < 1e-6 or abs(q.x1 - p.x0) < 1e-6:
            fixed, horizontal = (p.x1 if abs(p.x1 - q.x0) < 1e-6 else p.x0), False
            lo, hi = max(p.y0, q.y0) + 0.8, min(p.y1, q.y1) - 0.8
        elif abs(p.y1 - q.y0) < 1e-6 or abs(q.y1 - p.y0) < 1e-6:
            fixed, horizontal = (p.y1 if abs(p.y1 - q.y0) < 1e-6 else p.y0), True
            lo, hi = max(p.x0, q.x0) + 0.8, min(p.x1, q.x1) - 0.8
        else:
            return False
        if hi < lo:
            return False
        for _ in range(30):
            t = float(rng.uniform(lo, hi))
            xy = (t, fixed) if horizontal else (fixed, t)
            if not any(r.grow(1.0).contains(*xy) for r in avoid):
                self.doors.append(Door(a.index, b.index, xy, horizontal))
                return True
        return False

    def neighbours(self, a: Room) -> list[Room]:
        """Return the rooms sharing a wall with ``a`` long enough for a door."""
        out = []
        for b in self.rooms:
            p, q = a.rect, b.rect
            if b is a:
                continue
            if abs(p.x1 - q.x0) < 1e-6 or abs(q.x1 - p.x0) < 1e-6:
                overlap = min(p.y1, q.y1) - max(p.y0, q.y0)
            elif abs(p.y1 - q.y0) < 1e-6 or abs(q.y1 - p.y0) < 1e-6:
                overlap = min(p.x1, q.x1) - max(p.x0, q.x0)
            else:
                continue
            if overlap >= 1.6:
                out.append(b)
        return out

    def reached(self) -> set[int]:
        """Return the rooms reachable from room 0 through doors."""
        seen, todo = {0}, [0]
        while todo:
            r = todo.pop()
            for d in self.doors:
                if r in (d.a, d.b):
                    o = d.b if d.a == r else d.a
                    if o not in seen:
                        seen.add(o)
                        todo.append(o)
        return seen

    def ensure_connected(self, rng: np.random.Generator, avoid: tuple[Rect, ...]) -> None:
        """Give every room out of reach a door to a reached neighbour (a safety net)."""
        while True:
            seen = self.reached()
            lost = [r for r in self.rooms if r.index not in seen]
            if not lost or not any(self.connect(rng, r, n, avoid) for r in lost
                                   for n in self.neighbours(r) if n.index in seen):
                if lost:
                    raise RuntimeError(f'rooms {[r.index for r in lost]} cannot be reached')
                return

    def add_windows(self, rng: np.random.Generator, p: float = 0.6) -> None:
        """Give rooms on the plate's outline a window in it, with probability ``p`` each."""
        pl = self.plate
        for room in self.rooms:
            if room.room_type == CORRIDOR_TYPE or rng.random() >= p:
                continue
            r = room.rect
            edges = [e for e, on in (
                (((r.x0, r.y0), (r.x1, r.y0)), abs(r.y0 - pl.y0) < 1e-6),
                (((r.x0, r.y1), (r.x1, r.y1)), abs(r.y1 - pl.y1) < 1e-6),
                (((r.x0, r.y0), (r.x0, r.y1)), abs(r.x0 - pl.x0) < 1e-6),
                (((r.x1, r.y0), (r.x1, r.y1)), abs(r.x1 - pl.x1) < 1e-6)) if on]
            edges = [e for e in edges if np.hypot(e[1][0] - e[0][0], e[1][1] - e[0][1]) >= 2.2]
            if not edges:
                continue
            (ax, ay), (bx, by) = edges[int(rng.integers(len(edges)))]
            length = float(np.hypot(bx - ax, by - ay))
            half = float(rng.uniform(0.5, min(1.2, length / 2 - 0.4)))
            t = float(rng.uniform(half + 0.3, length - half - 0.3)) / length
            cx, cy = ax + (bx - ax) * t, ay + (by - ay) * t
            dx, dy = (half, 0.0) if ay == by else (0.0, half)
            self.windows.append(Window(room.index, (cx - dx, cy - dy), (cx + dx, cy + dy)))


@dataclass(frozen=True)
class Family:
    """A layout family: plate size ranges (metres), its layout and its room programme."""

    name: str
    width_m: tuple[float, float]
    height_m: tuple[float, float]
    # (rng, plate, floors) -> per floor: the plan and its stairs room; and the stairs' rect
    layout: Callable[[np.random.Generator, Rect, int],
                     tuple[list[tuple[_Plan, int]], Rect | None]]
    must: tuple[tuple[str, ...], tuple[str, ...]]     # room types the ground, upper floor have
    optional: tuple[tuple[str, float], ...]           # then drawn with these weights


def _cuts(rng: np.random.Generator, a: float, b: float, width_m: float | None = None
          ) -> list[float]:
    """Cut [a, b] into rooms: about 3 to 7 m wide (``_split_band``), or equal near ``width_m``."""
    if width_m is None:
        return _split_band(rng, a, b)
    n = max(1, int(round((b - a) / width_m)))
    return [a + (b - a) * i / n for i in range(n + 1)]


def _band(rng: np.random.Generator, plan: _Plan, x: tuple[float, float],
          y_far: float, y_near: float, corridor: Room | None, avoid: tuple[Rect, ...],
          width_m: float | None = None, split_p: float = 0.45) -> list[Room]:
    """
    Return rooms side by side between ``y_far`` and ``y_near`` over ``x``.

    Each has a door to ``corridor`` in the wall at ``y_near``; deep ones split into a front
    and a back room.
    """
    return _strip(rng, plan, x, y_far, y_near, corridor, avoid, width_m, split_p,
                  lambda a, b, lo, hi: Rect(a, lo, b, hi))


def _column(rng: np.random.Generator, plan: _Plan, x_far: float, x_near: float,
            y: tuple[float, float], corridor: Room | None, avoid: tuple[Rect, ...],
            split_p: float = 0.45) -> list[Room]:
    """Return rooms stacked between ``x_far`` and ``x_near`` over ``y``, doors at ``x_near``."""
    return _strip(rng, plan, y, x_far, x_near, corridor, avoid, None, split_p,
                  lambda a, b, lo, hi: Rect(lo, a, hi, b))


def _strip(rng: np.random.Generator, plan: _Plan, span: tuple[float, float], far: float,
           near: float, corridor: Room | None, avoid: tuple[Rect, ...],
           width_m: float | None, split_p: float,
           rect: Callable[[float, float, float, float], Rect]) -> list[Room]:
    """
    Return the rooms of a band (``_band``) or a column (``_column``).

    ``span`` is cut into rooms along the strip, ``far`` to ``near`` is their depth, and
    ``rect(a, b, lo, hi)`` makes the rectangle of the cut [a, b] between depths lo and hi.
    """
    cuts = _cuts(rng, span[0], span[1], width_m)
    lo, hi = sorted((far, near))
    fronts = []
    for a, b in zip(cuts[:-1], cuts[1:]):
        if hi - lo > 6.0 and rng.random() < split_p:
            split = (lo + hi) / 2 + float(rng.uniform(-0.1, 0.1)) * (hi - lo)
            back_rect, front_rect = (rect(a, b, lo, split), rect(a, b, split, hi)) \
                if far < near else (rect(a, b, split, hi), rect(a, b, lo, split))
            back, front = plan.room(back_rect), plan.room(front_rect)
            plan.connect(rng, back, front)
        else:
            front = plan.room(rect(a, b, lo, hi))
        if corridor is not None:
            plan.connect(rng, front, corridor, avoid)
        fronts.append(front)
    for first, second in zip(fronts[:-1], fronts[1:]):
        if rng.random() < 0.25:
            plan.connect(rng, first, second)
    return fronts


def _corridor_stairs(corridor: Rect, end: str) -> Rect:
    """Stairs filling a corridor's width at its ``end`` ('left', 'right', 'top', 'bottom')."""
    c = corridor.grow(-_INSET_M)
    if end == 'left':
        return Rect(c.x0, c.y0, c.x0 + STAIRS_M, c.y1)
    if end == 'right':
        return Rect(c.x1 - STAIRS_M, c.y0, c.x1, c.y1)
    if end == 'top':
        return Rect(c.x0, c.y0, c.x1, c.y0 + STAIRS_M)
    return Rect(c.x0, c.y1 - STAIRS_M, c.x1, c.y1)


def _corner_stairs(rng: np.random.Generator, room: Rect) -> Rect:
    """Stairs 1.2 m wide along a side wall in one corner of a room."""
    c = room.grow(-_INSET_M)
    left, top = rng.random() < 0.5, rng.random() < 0.5
    x = c.x0 if left else c.x1 - 1.2
    y = c.y0 if top else c.y1 - STAIRS_M
    return Rect(x, y, x + 1.2, y + STAIRS_M)


def _levels(num_floors: int, floor: Callable[[int], tuple[_Plan, int]]
            ) -> list[tuple[_Plan, int]]:
    return [floor(level) for level in range(num_floors)]


# -- the families' layouts ------------------------------------------------------------------

def _apartment(rng: np.random.Generator, plate: Rect, num_floors: int):
    """Lay out a living room down the middle of the plate, columns of rooms on both sides."""
    lx0 = plate.x0 + plate.w * float(rng.uniform(0.3, 0.38))
    lx1 = plate.x1 - plate.w * float(rng.uniform(0.3, 0.38))
    living = Rect(lx0, plate.y0, lx1, plate.y1)
    stairs = _corner_stairs(rng, living) if num_floors > 1 else None
    avoid = (stairs,) if stairs else ()

    def floor(level: int) -> tuple[_Plan, int]:
        plan = _Plan(plate)
        hub = plan.room(living, 'living room')
        # Deep columns split: the back room is reached only through the front one.
        _column(rng, plan, plate.x0, lx0, (plate.y0, plate.y1), hub, avoid, split_p=0.8)
        _column(rng, plan, plate.x1, lx1, (plate.y0, plate.y1), hub, avoid, split_p=0.8)
        return plan, hub.index
    return _levels(num_floors, floor), stairs


def _double(rng: np.random.Generator, plate: Rect, num_floors: int):
    """Two corridors across the plate, a short one joining them, rooms on three bands."""
    h1, h2 = float(rng.uniform(1.8, 2.4)), float(rng.uniform(1.8, 2.4))
    a0 = plate.y0 + plate.h * float(rng.uniform(0.26, 0.32))
    b0 = plate.y0 + plate.h * float(rng.uniform(0.62, 0.68))
    top_c, bottom_c = Rect(plate.x0, a0, plate.x1, a0 + h1), Rect(plate.x0, b0, plate.x1, b0 + h2)
    jx = plate.x0 + plate.w * float(rng.uniform(0.35, 0.65))
    joint = Rect(jx, a0 + h1, jx + float(rng.uniform(1.8, 2.2)), b0)
    end = 'left' if rng.random() < 0.5 else 'right'
    stairs = _corridor_stairs(top_c, end) if num_floors > 1 else None
    avoid = (stairs,) if stairs else ()

    def floor(level: int) -> tuple[_Plan, int]:
        plan = _Plan(plate)
        c1, c2 = plan.room(top_c, CORRIDOR_TYPE), plan.room(bottom_c, CORRIDOR_TYPE)
        cj = plan.room(joint, CORRIDOR_TYPE)
        plan.connect(rng, cj, c1)
        plan.connect(rng, cj, c2)
        _band(rng, plan, (plate.x0, plate.x1), plate.y0, a0, c1, avoid)
        _band(rng, plan, (plate.x0, plate.x1), plate.y1, b0 + h2, c2, avoid)
        for x in ((plate.x0, joint.x0), (joint.x1, plate.x1)):   # the middle band
            for room in _band(rng, plan, x, b0, a0 + h1, c1, avoid, split_p=0.0):
                if rng.random() < 0.4:
                    plan.connect(rng, room, c2)
        return plan, c1.index
    return _levels(num_floors, floor), stairs


def _lplate(rng: np.random.Generator, plate: Rect, num_floors: int):
    """Lay out an arm across the top with a corridor, a leg below with one down its middle."""
    ya = plate.y0 + plate.h * float(rng.uniform(0.5, 0.6))
    hh = float(rng.uniform(1.8, 2.4))
    hy0 = plate.y0 + (ya - plate.y0) * float(rng.uniform(0.45, 0.55))
    arm_c = Rect(plate.x0, hy0, plate.x1, hy0 + hh)
    leg_w = plate.w * float(rng.uniform(0.38, 0.46))
    where = ('left', 'right', 'middle')[int(rng.integers(3))]       # L, L or T
    lx0 = plate.x0 if where == 'left' else plate.x1 - leg_w if where == 'right' else \
        plate.x0 + (plate.w - leg_w) / 2
    lx1 = lx0 + leg_w
    vw = float(rng.uniform(1.8, 2.4))
    vx0 = lx0 + (leg_w - vw) / 2
    leg_c = Rect(vx0, hy0 + hh, vx0 + vw, plate.y1)
    end = 'right' if where == 'left' else 'left' if where == 'right' else \
        ('left' if rng.random() < 0.5 else 'right')
    stairs = _corridor_stairs(arm_c, end) if num_floors > 1 else None
    avoid = (stairs,) if stairs else ()

    def floor(level: int) -> tuple[_Plan, int]:
        plan = _Plan(plate)
        c1, c2 = plan.room(arm_c, CORRIDOR_TYPE), plan.room(leg_c, CORRIDOR_TYPE)
        plan.connect(rng, c2, c1)
        _band(rng, plan, (plate.x0, plate.x1), plate.y0, hy0, c1, avoid)
        for x in ((plate.x0, lx0), (lx1, plate.x1)):            # the arm below its corridor
            if x[1] - x[0] > 2.5:
                _band(rng, plan, x, ya, hy0 + hh, c1, avoid, split_p=0.0)
        top = hy0 + hh
        _column(rng, plan, lx0, vx0, (top, plate.y1), c2, avoid, split_p=0.0)
        _column(rng, plan, lx1, vx0 + vw, (top, plate.y1), c2, avoid, split_p=0.0)
        return plan, c1.index
    return _levels(num_floors, floor), stairs


def _office(rng: np.random.Generator, plate: Rect, num_floors: int):
    """Meeting rooms and small rooms along the top, an open-plan office below them."""
    yb = plate.y0 + float(rng.uniform(3.6, 5.0))
    open_r = Rect(plate.x0, yb, plate.x1, plate.y1)
    stairs = _corner_stairs(rng, open_r) if num_floors > 1 else None
    avoid = (stairs,) if stairs else ()

    def floor(level: int) -> tuple[_Plan, int]:
        plan = _Plan(plate)
        hub = plan.room(open_r, 'open office')
        _band(rng, plan, (plate.x0, plate.x1), plate.y0, yb, hub, avoid, split_p=0.0)
        return plan, hub.index
    return _levels(num_floors, floor), stairs


def _school(rng: np.random.Generator, plate: Rect, num_floors: int):
    """Classrooms of one width on both sides of a corridor, deep enough for rows of desks."""
    hh = float(rng.uniform(2.2, 2.8))
    hy0 = plate.y0 + plate.h * float(rng.uniform(0.45, 0.55)) - hh / 2
    return _two_sided(rng, plate, num_floors, hh, hy0, float(rng.uniform(6.0, 8.0)))


def _ward(rng: np.random.Generator, plate: Rect, num_floors: int):
    """Rooms of one width (the same on both floors) along both sides of a corridor."""
    hh = float(rng.uniform(2.0, 2.6))
    hy0 = plate.y0 + plate.h / 2 - hh / 2
    return _two_sided(rng, plate, num_floors, hh, hy0, float(rng.uniform(3.2, 3.8)))


def _two_sided(rng: np.random.Generator, plate: Rect, num_floors: int, hh: float, hy0: float,
               width_m: float):
    """Lay out a corridor ``hh`` wide at ``hy0`` across the plate, rooms ``width_m`` wide."""
    corridor = Rect(plate.x0, hy0, plate.x1, hy0 + hh)
    end = 'left' if rng.random() < 0.5 else 'right'
    stairs = _corridor_stairs(corridor, end) if num_floors > 1 else None
    avoid = (stairs,) if stairs else ()

    def floor(level: int) -> tuple[_Plan, int]:
        plan = _Plan(plate)
        c = plan.room(corridor, CORRIDOR_TYPE)
        _band(rng, plan, (plate.x0, plate.x1), plate.y0, hy0, c, avoid, width_m, split_p=0.0)
        _band(rng, plan, (plate.x0, plate.x1), plate.y1, hy0 + hh, c, avoid, width_m,
              split_p=0.0)
        return plan, c.index
    return _levels(num_floors, floor), stairs


def _warehouse(rng: np.random.Generator, plate: Rect, num_floors: int):
    """Lay out a storage hall, a loading dock along the bottom, small rooms along the top."""
    yd = plate.y1 - float(rng.uniform(3.4, 4.6))
    yt = plate.y0 + float(rng.uniform(3.2, 4.2))
    hall = Rect(plate.x0, yt, plate.x1, yd)
    stairs = _corner_stairs(rng, hall) if num_floors > 1 else None
    avoid = (stairs,) if stairs else ()

    def floor(level: int) -> tuple[_Plan, int]:
        plan = _Plan(plate)
        hub = plan.room(hall, 'storage hall')
        dock = plan.room(Rect(plate.x0, yd, plate.x1, plate.y1), 'loading dock')
        plan.connect(rng, hub, dock, avoid)
        plan.connect(rng, hub, dock, avoid)
        _band(rng, plan, (plate.x0, plate.x1), plate.y0, yt, hub, avoid, split_p=0.0)
        return plan, hub.index
    return _levels(num_floors, floor), stairs


def _ring(rng: np.random.Generator, plate: Rect, num_floors: int):
    """Lay out a corridor loop round a core of rooms, rooms on the plate's four sides."""
    d = float(rng.uniform(3.6, 5.0))                 # the outer rooms' depth
    c = float(rng.uniform(1.8, 2.4))                 # the corridors' width
    top = Rect(plate.x0 + d, plate.y0 + d, plate.x1 - d, plate.y0 + d + c)
    bottom = Rect(plate.x0 + d, plate.y1 - d - c, plate.x1 - d, plate.y1 - d)
    left = Rect(top.x0, top.y1, top.x0 + c, bottom.y0)
    right = Rect(top.x1 - c, top.y1, top.x1, bottom.y0)
    core = Rect(left.x1, top.y1, right.x0, bottom.y0)
    stairs = _corridor_stairs(right, 'bottom') if num_floors > 1 else None
    avoid = (stairs,) if stairs else ()

    def floor(level: int) -> tuple[_Plan, int]:
        plan = _Plan(plate)
        ct, cb = plan.room(top, CORRIDOR_TYPE), plan.room(bottom, CORRIDOR_TYPE)
        cl, cr = plan.room(left, CORRIDOR_TYPE), plan.room(right, CORRIDOR_TYPE)
        for a, b in ((cl, ct), (cl, cb), (cr, ct), (cr, cb)):
            plan.connect(rng, a, b, avoid)
        _band(rng, plan, (plate.x0, plate.x1), plate.y0, top.y0, ct, avoid, split_p=0.0)
        _band(rng, plan, (plate.x0, plate.x1), plate.y1, bottom.y1, cb, avoid, split_p=0.0)
        _column(rng, plan, plate.x0, left.x0, (top.y0, bottom.y1), cl, avoid, split_p=0.0)
        _column(rng, plan, plate.x1, right.x1, (top.y0, bottom.y1), cr, avoid, split_p=0.0)
        if core.h > 6.0:                                # two rows back to back, or one
            mid = core.y0 + core.h * float(rng.uniform(0.42, 0.58))
            _band(rng, plan, (core.x0, core.x1), mid, core.y0, ct, avoid, split_p=0.0)
            _band(rng, plan, (core.x0, core.x1), mid, core.y1, cb, avoid, split_p=0.0)
        else:
            _band(rng, plan, (core.x0, core.x1), core.y1, core.y0, ct, avoid, split_p=0.0)
        return plan, cr.index
    return _levels(num_floors, floor), stairs


def _comb(rng: np.random.Generator, plate: Rect, num_floors: int):
    """Lay out a spine corridor along the top, wing corridors down from it, rooms either side."""
    ds = float(rng.uniform(3.4, 4.6))
    c = float(rng.uniform(1.8, 2.4))
    spine = Rect(plate.x0, plate.y0 + ds, plate.x1, plate.y0 + ds + c)
    wings = 2 if plate.w < 31.0 else 3
    edges = [plate.x0 + plate.w * i / wings for i in range(wings + 1)]
    arms = []
    for a, b in zip(edges[:-1], edges[1:]):
        x = (a + b) / 2 + float(rng.uniform(-0.1, 0.1)) * (b - a) - c / 2
        arms.append(Rect(x, spine.y1, x + c, plate.y1))
    stairs = _corridor_stairs(arms[0], 'bottom') if num_floors > 1 else None
    avoid = (stairs,) if stairs else ()

    def floor(level: int) -> tuple[_Plan, int]:
        plan = _Plan(plate)
        cs = plan.room(spine, CORRIDOR_TYPE)
        corridors = [plan.room(r, CORRIDOR_TYPE) for r in arms]
        for wing in corridors:
            plan.connect(rng, wing, cs, avoid)
        _band(rng, plan, (plate.x0, plate.x1), plate.y0, spine.y0, cs, avoid)
        for (a, b), wing in zip(zip(edges[:-1], edges[1:]), corridors):
            _column(rng, plan, a, wing.rect.x0, (spine.y1, plate.y1), wing, avoid)
            _column(rng, plan, b, wing.rect.x1, (spine.y1, plate.y1), wing, avoid)
        return plan, corridors[0].index
    return _levels(num_floors, floor), stairs


def _branch(rng: np.random.Generator, plate: Rect, num_floors: int):
    """
    Lay out a corridor tree cut into the plate at random, rooms along every corridor.

    The plate is split recursively: each cut puts a corridor across the region (across the
    other axis from its parent's, so that it opens onto the parent's corridor), until a
    region is too small or the draw stops. Each leaf region becomes a band of rooms facing the
    corridor it shares the longest wall with, two bands back to back where a deep leaf has a
    corridor on each side. So the number, lengths and places of the corridors vary from one
    building to the next, where every other family fixes them.
    """
    corridors: list[tuple[Rect, int]] = []            # (rect, the index of its parent or -1)
    leaves: list[Rect] = []
    max_depth = int(rng.integers(2, 5))

    def cut(region: Rect, across_x: bool, depth: int, parent: int) -> None:
        # across_x: the corridor runs top to bottom, cutting the region's x range
        lo, hi = (region.x0, region.x1) if across_x else (region.y0, region.y1)
        c = float(rng.uniform(1.8, 2.4))
        if hi - lo < 2 * 3.4 + c or depth > 0 and (depth >= max_depth
                                                   or rng.random() < 0.2 + 0.15 * depth):
            leaves.append(region)       # never the plate: every plate is wider than 9 m
            return
        at = lo + 3.4 + (hi - lo - 2 * 3.4 - c) * float(rng.uniform(0.15, 0.85))
        if across_x:
            rect = Rect(at, region.y0, at + c, region.y1)
            halves = (Rect(region.x0, region.y0, at, region.y1),
                      Rect(at + c, region.y0, region.x1, region.y1))
        else:
            rect = Rect(region.x0, at, region.x1, at + c)
            halves = (Rect(region.x0, region.y0, region.x1, at),
                      Rect(region.x0, at + c, region.x1, region.y1))
        corridors.append((rect, parent))
        index = len(corridors) - 1
        for half in halves:
            cut(half, not across_x, depth + 1, index)

    first_across_x = rng.random() < (0.25 if plate.w > plate.h else 0.75)
    cut(plate, first_across_x, 0, -1)
    first = corridors[0][0]
    end = (('top', 'bottom') if first_across_x else ('left', 'right'))[int(rng.integers(2))]
    stairs = _corridor_stairs(first, end) if num_floors > 1 else None
    avoid = (stairs,) if stairs else ()

    def shared(a: Rect, b: Rect) -> tuple[str, float]:
        """Return the side of ``a`` that ``b`` lies against and the length they share."""
        if abs(a.y0 - b.y1) < 1e-6 or abs(a.y1 - b.y0) < 1e-6:
            side = 'top' if abs(a.y0 - b.y1) < 1e-6 else 'bottom'
            return side, min(a.x1, b.x1) - max(a.x0, b.x0)
        if abs(a.x0 - b.x1) < 1e-6 or abs(a.x1 - b.x0) < 1e-6:
            side = 'left' if abs(a.x0 - b.x1) < 1e-6 else 'right'
            return side, min(a.y1, b.y1) - max(a.y0, b.y0)
        return '', 0.0

    def fill(plan: _Plan, leaf: Rect, halls: list[Room]) -> None:
        touching = {}
        for hall in halls:
            side, length = shared(leaf, hall.rect)
            if length >= 1.6 and length > touching.get(side, (None, 0.0))[1]:
                touching[side] = (hall, length)
        side = max(touching, key=lambda s: touching[s][1])
        hall = touching[side][0]
        opposite = {'top': 'bottom', 'bottom': 'top', 'left': 'right', 'right': 'left'}[side]
        vertical = side in ('top', 'bottom')          # the rooms' depth runs along y
        near = leaf.y0 if side == 'top' else leaf.y1 if side == 'bottom' else \
            leaf.x0 if side == 'left' else leaf.x1
        far = leaf.y1 if side == 'top' else leaf.y0 if side == 'bottom' else \
            leaf.x1 if side == 'left' else leaf.x0
        depth = abs(far - near)
        strips = [(far, near, hall)]
        if opposite in touching and depth > 7.0 and rng.random() < 0.7:
            mid = (far + near) / 2 + float(rng.uniform(-0.1, 0.1)) * depth
            strips = [(mid, near, hall), (mid, far, touching[opposite][0])]
        span = (leaf.x0, leaf.x1) if vertical else (leaf.y0, leaf.y1)
        for f, n, h in strips:
            if vertical:
                rooms = _band(rng, plan, span, f, n, h, avoid, split_p=0.6)
            else:
                rooms = _column(rng, plan, f, n, span, h, avoid, split_p=0.6)
            for room in rooms:                        # a second door onto a side corridor
                for other in halls:
                    if other is not h and shared(room.rect, other.rect)[1] >= 1.6 \
                            and rng.random() < 0.3:
                        plan.connect(rng, room, other, avoid)

    def floor(level: int) -> tuple[_Plan, int]:
        plan = _Plan(plate)
        halls = [plan.room(rect, CORRIDOR_TYPE) for rect, _ in corridors]
        for (rect, parent), hall in zip(corridors, halls):
            if parent >= 0:
                plan.connect(rng, hall, halls[parent], avoid)
        for leaf in leaves:
            fill(plan, leaf, halls)
        return plan, halls[0].index
    return _levels(num_floors, floor), stairs


_HOUSE = (('bedroom', 3.0), ('bathroom', 2.0), ('office', 1.0), ('closet', 1.0),
          ('dining room', 0.6), ('laundry room', 0.6))
FAMILIES = {f.name: f for f in (
    Family('apartment', (16.0, 24.0), (12.0, 16.0), _apartment,
           (('kitchen', 'bathroom', 'bedroom'), ('bedroom', 'bathroom')), _HOUSE),
    Family('double', (24.0, 34.0), (17.0, 21.0), _double,
           (('kitchen', 'bathroom', 'meeting room'), ('bathroom', 'meeting room')),
           (('office', 3.0), ('meeting room', 1.2), ('bathroom', 1.0), ('closet', 0.8),
            ('kitchen', 0.3))),
    Family('lplate', (24.0, 32.0), (16.0, 21.0), _lplate,
           (('kitchen', 'living room', 'bathroom'), ('bedroom', 'bathroom')),
           _HOUSE + (('living room', 0.3), ('gym', 0.4))),
    Family('office', (22.0, 32.0), (13.0, 18.0), _office,
           (('meeting room', 'kitchen', 'bathroom'), ('meeting room', 'bathroom')),
           (('meeting room', 2.0), ('office', 2.0), ('bathroom', 0.8), ('closet', 0.6))),
    Family('school', (28.0, 36.0), (15.0, 19.0), _school,
           (('canteen', 'gym', 'bathroom', 'classroom'), ('classroom', 'bathroom')),
           (('classroom', 4.0), ('office', 0.6), ('bathroom', 0.4))),
    Family('ward', (26.0, 34.0), (12.0, 16.0), _ward,
           (('office', 'bathroom'), ('office', 'bathroom')),
           (('ward room', 6.0), ('bathroom', 0.6), ('closet', 0.5), ('kitchen', 0.2))),
    Family('warehouse', (24.0, 34.0), (15.0, 20.0), _warehouse,
           (('office', 'bathroom', 'kitchen'), ('office', 'bathroom')),
           (('storage hall', 1.5), ('office', 1.0), ('closet', 0.8))),
    Family('branch', (22.0, 36.0), (14.0, 24.0), _branch,
           (('kitchen', 'bathroom', 'office'), ('office', 'bathroom')),
           (('office', 2.0), ('meeting room', 1.0), ('bedroom', 1.0), ('bathroom', 0.8),
            ('classroom', 0.6), ('ward room', 0.6), ('closet', 0.6), ('living room', 0.3),
            ('dining room', 0.3))),
    # Held out of every training mixture (HELD_OUT_FAMILIES).
    Family('ring', (28.0, 36.0), (19.0, 24.0), _ring,
           (('meeting room', 'kitchen', 'bathroom'), ('meeting room', 'bathroom')),
           (('office', 3.0), ('meeting room', 1.0), ('bathroom', 0.6), ('closet', 0.6),
            ('dining room', 0.3))),
    Family('comb', (26.0, 36.0), (17.0, 22.0), _comb,
           (('office', 'bathroom', 'kitchen'), ('office', 'bathroom')),
           (('ward room', 3.0), ('bedroom', 1.0), ('office', 1.0), ('bathroom', 0.8),
            ('closet', 0.5))),
)}
FAMILY_NAMES = (DEFAULT_FAMILY,) + tuple(FAMILIES)
# The families drawn after the bundled model's last stage was trained: no training mixture
# (scripts/mixture_data.sh) has them, so their scores are those of a layout nobody trained on.
HELD_OUT_FAMILIES = ('ring', 'comb')


def check_families(names: tuple[str, ...] | list[str]) -> tuple[str, ...]:
    """Return ``names`` as a tuple, or raise ValueError naming an unknown family."""
    names = tuple(names)
    if not names:
        raise ValueError(f'families: name at least one of {", ".join(FAMILY_NAMES)}')
    for name in names:
        if name not in FAMILY_NAMES:
            raise ValueError(f'families: unknown family {name!r}; expected some of '
                             f'{", ".join(FAMILY_NAMES)}')
    return names


def _assign_types(rng: np.random.Generator, rooms: list[Room], family: Family,
                  level: int) -> None:
    """Give the untyped rooms types: the family's must-haves, then draws, big rooms big ones."""
    free = [r for r in rooms if not r.room_type]
    types = list(family.must[min(level, 1)][:len(free)])
    names = [n for n, _ in family.optional]
    weights = np.array([w for _, w in family.optional])
    while len(types) < len(free):
        types.append(names[int(rng.choice(len(names), p=weights / weights.sum()))])
    rank = sorted(types, key=lambda t: SIZE_RANK[t] + float(rng.normal(0, 0.18)))
    by_area = sorted(free, key=lambda r: r.rect.area + float(rng.normal(0, 3.0)))
    for room, kind in zip(by_area, rank):
        room.room_type = kind


def make_family_building(rng: np.random.Generator, scan: str, num_floors: int,
                         family: str = DEFAULT_FAMILY) -> Building:
    """Draw a building of ``family`` with ``num_floors`` (1 or 2) floors from ``rng``."""
    if family == DEFAULT_FAMILY:
        return make_building(rng, scan, num_floors)
    spec = FAMILIES[check_families((family,))[0]]
    width_m = float(rng.uniform(*spec.width_m))
    height_m = float(rng.uniform(*spec.height_m))
    px_per_m = min((MAP_WIDTH_PX - 80) / width_m, (MAP_HEIGHT_PX - 60) / height_m)
    px_per_m = round(px_per_m * float(rng.uniform(0.85, 1.0)), 3)
    x0 = (MAP_WIDTH_PX / px_per_m - width_m) / 2
    y0 = (MAP_HEIGHT_PX / px_per_m - height_m) / 2
    plate = Rect(x0, y0, x0 + width_m, y0 + height_m)
    levels, stairs = spec.layout(rng, plate, num_floors)
    avoid = (stairs,) if stairs else ()
    floors = []
    for level, (plan, stairs_room) in enumerate(levels):
        plan.ensure_connected(rng, avoid)
        _assign_types(rng, plan.rooms, spec, level)
        plan.add_windows(rng)
        order = rng.permutation(len(FLOOR_TONES))
        tones = {t: FLOOR_TONES[int(order[i % len(FLOOR_TONES)])]
                 for i, t in enumerate(sorted(ALL_FURNITURE))}
        floor = Floor(level, plate, plan.rooms, plan.doors, plan.windows, tones,
                      stairs_room if stairs else -1)
        _furnish(rng, floor, stairs, ALL_FURNITURE)
        floors.append(floor)
    return Building(scan, px_per_m, floors, family=family)


def family_of(families: tuple[str, ...], index: int, split_sizes: tuple[int, ...]) -> str:
    """
    Return the family of building ``index`` of a benchmark.

    ``families`` come in turn within each split (train, valUnseen, test buildings:
    ``split_sizes``), so each split has them all.
    """
    start = 0
    for size in split_sizes:
        if index < start + size:
            return families[(index - start) % len(families)]
        start += size
    return families[index % len(families)]
