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
Synthetic buildings: floor plates partitioned into typed rooms with doors, windows, furniture.

Geometry is in metres on the map canvas, x to the right and y down (the image convention), with
the origin at the canvas' top-left corner, so that a pixel is simply ``metres * px_per_m``.
This module's own layout (the family ``hallway`` of :mod:`dialoc_ros.data.synth.families`) is a
hallway running across the plate with rooms on both sides; deep rooms are split into a front
room on the hallway and a back room behind it. Two-floor buildings have stairs at the same end of
both hallways. Nothing downstream relies on that layout: a corridor is a room of type
:data:`CORRIDOR_TYPE` (a floor may have several, or none), and each floor names the room its
stairs stand in (``Floor.stairs_room``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dialoc_ros.data.way import MAP_HEIGHT_PX, MAP_WIDTH_PX
import numpy as np

WALL_M = 0.15
CORRIDOR_TYPE = 'hallway'       # the room type of corridors, whatever the family
DOOR_M = 0.95
STAIRS_M = 2.6

COLOURS = {
    'red': (196, 42, 42), 'blue': (42, 84, 200), 'green': (46, 150, 64),
    'yellow': (232, 200, 40), 'orange': (238, 136, 28), 'purple': (128, 62, 168),
    'pink': (236, 128, 178), 'brown': (128, 84, 44), 'black': (34, 34, 34),
    'white': (246, 246, 246), 'grey': (138, 138, 138),
}
WOOD = ('brown', 'white', 'black')
FLOOR_TONES = (
    (236, 222, 196), (214, 190, 150), (226, 226, 226), (206, 218, 230), (214, 230, 206),
    (238, 214, 206), (222, 214, 236), (200, 200, 188), (240, 236, 214), (190, 206, 212),
)


@dataclass(frozen=True)
class ItemKind:
    """
    A furniture type: footprint (width along its back wall x depth) in metres and placement.

    ``obstacle`` is False for things a robot drives over (rugs, mats): they are drawn on the floor
    plan but free on the occupancy map. ``colours`` lists the colour words it may take.
    """

    name: str
    size_m: tuple[float, float]
    place: str                      # 'wall', 'center' or 'corner'
    colours: tuple[str, ...]
    obstacle: bool = True


KINDS = {k.name: k for k in (
    ItemKind('bed', (1.5, 2.0), 'wall', ('red', 'blue', 'green', 'yellow', 'purple', 'pink',
                                         'white', 'grey', 'orange')),
    ItemKind('nightstand', (0.5, 0.45), 'wall', WOOD),
    ItemKind('wardrobe', (1.3, 0.6), 'wall', WOOD),
    ItemKind('desk', (1.2, 0.65), 'wall', WOOD + ('grey',)),
    ItemKind('toilet', (0.45, 0.7), 'wall', ('white',)),
    ItemKind('sink', (0.6, 0.45), 'wall', ('white',)),
    ItemKind('bathtub', (0.8, 1.7), 'wall', ('white',)),
    ItemKind('shower', (0.9, 0.9), 'corner', ('white',)),
    ItemKind('stove', (0.65, 0.6), 'wall', ('black', 'white', 'grey')),
    ItemKind('fridge', (0.75, 0.7), 'wall', ('white', 'grey', 'black')),
    ItemKind('counter', (1.8, 0.6), 'wall', ('white', 'brown', 'grey', 'black')),
    ItemKind('sofa', (2.0, 0.9), 'wall', ('red', 'blue', 'green', 'yellow', 'grey', 'brown',
                                          'purple', 'orange', 'black', 'pink')),
    ItemKind('armchair', (0.85, 0.85), 'corner', ('red', 'blue', 'green', 'yellow', 'grey',
                                                  'brown', 'purple', 'orange')),
    ItemKind('coffee table', (1.0, 0.6), 'center', WOOD),
    ItemKind('tv', (1.3, 0.3), 'wall', ('black',)),
    ItemKind('rug', (2.2, 1.5), 'center', ('red', 'blue', 'green', 'yellow', 'orange',
                                           'purple', 'pink', 'grey'), obstacle=False),
    ItemKind('fireplace', (1.5, 0.5), 'wall', ('red', 'grey', 'brown')),
    ItemKind('piano', (1.5, 0.65), 'wall', ('black', 'brown', 'white')),
    ItemKind('bookshelf', (1.6, 0.4), 'wall', WOOD + ('red', 'blue')),
    ItemKind('plant', (0.55, 0.55), 'corner', ('green',)),
    ItemKind('dining table', (1.8, 1.0), 'center', WOOD),
    ItemKind('kitchen table', (1.2, 0.8), 'center', WOOD + ('red', 'blue', 'yellow')),
    ItemKind('cabinet', (1.0, 0.5), 'wall', WOOD + ('blue', 'green')),
    ItemKind('washing machine', (0.65, 0.65), 'wall', ('white', 'grey')),
    ItemKind('dryer', (0.65, 0.65), 'wall', ('white', 'grey')),
    ItemKind('shelves', (1.0, 0.4), 'wall', WOOD),
    ItemKind('treadmill', (0.8, 1.8), 'wall', ('black', 'grey')),
    ItemKind('weight bench', (0.5, 1.3), 'center', ('black', 'red', 'blue')),
    ItemKind('exercise mat', (0.8, 1.8), 'center', ('blue', 'purple', 'green', 'pink'),
             obstacle=False),
    ItemKind('bench', (1.2, 0.45), 'wall', WOOD),
    ItemKind('stairs', (1.2, 3.0), 'wall', ('grey',)),
)}

# Furniture per room type: (kind, probability); probability 1 means always there.
ROOM_FURNITURE = {
    'bedroom': [('bed', 1), ('nightstand', .7), ('wardrobe', .6), ('rug', .4), ('desk', .3),
                ('plant', .3), ('armchair', .2), ('bookshelf', .2)],
    'bathroom': [('toilet', 1), ('sink', 1), ('bathtub', .55), ('shower', .4), ('plant', .15),
                 ('cabinet', .2)],
    'kitchen': [('stove', 1), ('fridge', 1), ('counter', .9), ('kitchen table', .5),
                ('sink', .6), ('plant', .2), ('cabinet', .3)],
    'living room': [('sofa', 1), ('tv', .7), ('coffee table', .7), ('rug', .6), ('armchair', .5),
                    ('fireplace', .35), ('piano', .25), ('bookshelf', .4), ('plant', .5)],
    'dining room': [('dining table', 1), ('cabinet', .5), ('plant', .4), ('rug', .3),
                    ('piano', .1), ('bookshelf', .15)],
    'office': [('desk', 1), ('bookshelf', .7), ('plant', .4), ('armchair', .3), ('cabinet', .4),
               ('rug', .2)],
    'laundry room': [('washing machine', 1), ('dryer', .7), ('sink', .5), ('shelves', .5)],
    'closet': [('shelves', 1), ('wardrobe', .3)],
    'gym': [('treadmill', 1), ('weight bench', .7), ('exercise mat', .7), ('plant', .2),
            ('tv', .3)],
    'hallway': [('plant', .5), ('bench', .35), ('bookshelf', .2), ('cabinet', .25)],
}
# Typical size rank (0 small .. 1 large), to give big rooms the big programmes.
ROOM_SIZE_RANK = {'closet': 0.0, 'laundry room': 0.15, 'bathroom': 0.2, 'office': 0.45,
                  'gym': 0.55, 'bedroom': 0.6, 'kitchen': 0.7, 'dining room': 0.75,
                  'living room': 1.0}
OPTIONAL_ROOMS = (('bedroom', 3.0), ('bathroom', 2.0), ('office', 1.2), ('closet', 1.0),
                  ('dining room', 0.8), ('laundry room', 0.7), ('gym', 0.5),
                  ('living room', 0.3), ('kitchen', 0.2))


@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle in metres: x0 <= x <= x1, y0 <= y <= y1 (y down)."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def w(self) -> float:
        return self.x1 - self.x0

    @property
    def h(self) -> float:
        return self.y1 - self.y0

    @property
    def area(self) -> float:
        return self.w * self.h

    @property
    def center(self) -> tuple[float, float]:
        return (self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2

    def grow(self, d: float) -> 'Rect':
        return Rect(self.x0 - d, self.y0 - d, self.x1 + d, self.y1 + d)

    def overlaps(self, o: 'Rect') -> bool:
        return self.x0 < o.x1 and o.x0 < self.x1 and self.y0 < o.y1 and o.y0 < self.y1

    def contains(self, x: float, y: float) -> bool:
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1


@dataclass
class Item:
    """A piece of furniture: its footprint, the side its back faces ('n', 's', 'e', 'w')."""

    kind: str
    colour: str
    rect: Rect
    back: str

    @property
    def obstacle(self) -> bool:
        return KINDS[self.kind].obstacle


@dataclass
class Door:
    """
    A doorway between rooms ``a`` and ``b`` (indices on the floor), centred at ``xy`` metres.

    ``horizontal`` is True when the door lies in a horizontal wall (people cross it vertically).
    """

    a: int
    b: int
    xy: tuple[float, float]
    horizontal: bool


@dataclass
class Window:
    """A window in an exterior wall: the segment from ``p0`` to ``p1`` in metres."""

    room: int
    p0: tuple[float, float]
    p1: tuple[float, float]


@dataclass
class Room:
    """A room of a floor: its rectangle (inside the walls' centre lines) and its type."""

    index: int
    rect: Rect
    room_type: str = ''
    items: list[Item] = field(default_factory=list)
    band: str = ''                  # 'top', 'bottom' or 'hall'


@dataclass
class Floor:
    """One floor of a building."""

    level: int
    plate: Rect
    rooms: list[Room]
    doors: list[Door]
    windows: list[Window]
    floor_tones: dict[str, tuple[int, int, int]]
    stairs_room: int = -1           # the room the stairs stand in (two floors), or -1

    def doors_of(self, room: int) -> list[Door]:
        return [d for d in self.doors if room in (d.a, d.b)]


@dataclass
class Building:
    """A scan: a name, a scale, one or two floors."""

    scan: str
    px_per_m: float
    floors: list[Floor]
    stairs_end: str = ''            # family hallway: 'left' or 'right' when there are two floors
    family: str = 'hallway'         # the layout family (dialoc_ros.data.synth.families)


def is_corridor(room_type: str) -> bool:
    """Whether a room of ``room_type`` is a corridor (no corners; its doors are told apart)."""
    return room_type == CORRIDOR_TYPE


def scan_name(rng: np.random.Generator) -> str:
    """Draw an 11-character id in the style of Matterport3D scan names."""
    alphabet = 'abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789'
    return ''.join(alphabet[i] for i in rng.integers(0, len(alphabet), 11))


def _split_band(rng: np.random.Generator, x0: float, x1: float) -> list[float]:
    """Cut [x0, x1] into room widths of about 3 to 7 m; returns the cut positions."""
    cuts = [x0]
    while x1 - cuts[-1] > 8.0:
        cuts.append(cuts[-1] + float(rng.uniform(3.0, 6.5)))
    if len(cuts) > 1 and x1 - cuts[-1] < 1.6:     # no room for a door: join the last two
        cuts.pop()
    if x1 - cuts[-1] > 6.0 and rng.random() < 0.6:
        cuts.append(cuts[-1] + (x1 - cuts[-1]) * float(rng.uniform(0.4, 0.6)))
    cuts.append(x1)
    return cuts


def _floor_layout(rng: np.random.Generator, plate: Rect, hall_y: tuple[float, float],
                  stairs_end: str) -> tuple[list[Room], list[Door], list[Window]]:
    """
    Hallway (room 0) across the plate, rooms above and below it, their doors and windows.

    With stairs at one end of the hallway, no hallway door opens within ``clear_m`` of it.
    """
    clear_m = STAIRS_M + 1.0
    rooms: list[Room] = [Room(0, Rect(plate.x0, hall_y[0], plate.x1, hall_y[1]), 'hallway',
                              band='hall')]
    doors: list[Door] = []
    windows: list[Window] = []
    for band, (y_far, y_near) in (('top', (plate.y0, hall_y[0])),
                                  ('bottom', (plate.y1, hall_y[1]))):
        cuts = _split_band(rng, plate.x0, plate.x1)
        # The room at the stairs' end must be wide enough for a door beside the stairs.
        if stairs_end == 'left' and len(cuts) > 2 and cuts[1] - plate.x0 < clear_m + 1.0:
            del cuts[1]
        if stairs_end == 'right' and len(cuts) > 2 and plate.x1 - cuts[-2] < clear_m + 1.0:
            del cuts[-2]
        band_rooms = []
        for xa, xb in zip(cuts[:-1], cuts[1:]):
            depth = abs(y_near - y_far)
            lo, hi = sorted((y_far, y_near))
            if depth > 6.0 and rng.random() < 0.45:
                cut = float(rng.uniform(0.4, 0.6)) * depth
                split = (lo + cut) if band == 'top' else (hi - cut)
                back = Room(len(rooms), Rect(xa, lo, xb, split) if band == 'top'
                            else Rect(xa, split, xb, hi), band=band)
                rooms.append(back)
                front = Room(len(rooms), Rect(xa, split, xb, hi) if band == 'top'
                             else Rect(xa, lo, xb, split), band=band)
                rooms.append(front)
                dx = float(rng.uniform(xa + 0.8, xb - 0.8))
                doors.append(Door(back.index, front.index, (dx, split), True))
                far_room = back
            else:
                front = Room(len(rooms), Rect(xa, lo, xb, hi), band=band)
                rooms.append(front)
                far_room = front
            band_rooms.append(front)
            lo_x = max(xa + 0.8, plate.x0 + clear_m) if stairs_end == 'left' else xa + 0.8
            hi_x = min(xb - 0.8, plate.x1 - clear_m) if stairs_end == 'right' else xb - 0.8
            dx = float(rng.uniform(lo_x, hi_x))
            doors.append(Door(0, front.index, (dx, y_near), True))
            widest = min(1.2, (xb - xa) / 2 - 0.4)
            if rng.random() < 0.7 and widest >= 0.5:   # a window in the exterior wall
                half = float(rng.uniform(0.5, widest))
                cx = float(rng.uniform(xa + half + 0.3, xb - half - 0.3))
                windows.append(Window(far_room.index, (cx - half, y_far), (cx + half, y_far)))
        for left, right in zip(band_rooms[:-1], band_rooms[1:]):
            if rng.random() < 0.25:         # an extra door between neighbours
                lo = max(left.rect.y0, right.rect.y0) + 0.8
                hi = min(left.rect.y1, right.rect.y1) - 0.8
                if hi > lo:
                    doors.append(Door(left.index, right.index,
                                      (left.rect.x1, float(rng.uniform(lo, hi))), False))
    for room in rooms[1:]:              # side windows of the end rooms
        for x_wall in (plate.x0, plate.x1):
            if abs(room.rect.x0 - x_wall) < 1e-6 or abs(room.rect.x1 - x_wall) < 1e-6:
                if room.rect.h > 2.4 and rng.random() < 0.5:
                    half = float(rng.uniform(0.5, min(1.0, room.rect.h / 2 - 0.4)))
                    cy = float(rng.uniform(room.rect.y0 + half + 0.3, room.rect.y1 - half - 0.3))
                    windows.append(Window(room.index, (x_wall, cy - half), (x_wall, cy + half)))
    return rooms, doors, windows


def _room_types(rng: np.random.Generator, rooms: list[Room], level: int) -> None:
    """Give each non-hallway room a type; the ground floor has a kitchen and a living room."""
    others = [r for r in rooms if r.room_type != 'hallway']
    must = ['kitchen', 'living room', 'bathroom', 'bedroom'] if level == 0 else \
        ['bedroom', 'bathroom', 'bedroom']
    types = must[:len(others)]
    names = [n for n, _ in OPTIONAL_ROOMS]
    weights = np.array([w for _, w in OPTIONAL_ROOMS])
    if level > 0:                           # upstairs: no second kitchen, fewer living rooms
        weights = weights * np.array([1.2, 1.0, 1.0, 1.0, 0.2, 0.8, 0.6, 0.3, 0.0])
    weights = weights / weights.sum()
    while len(types) < len(others):
        types.append(names[int(rng.choice(len(names), p=weights))])
    rank = sorted(types, key=lambda t: ROOM_SIZE_RANK[t] + float(rng.normal(0, 0.18)))
    by_area = sorted(others, key=lambda r: r.rect.area + float(rng.normal(0, 3.0)))
    for room, kind in zip(by_area, rank):
        room.room_type = kind


def _wall_slot(rng: np.random.Generator, inner: Rect, size: tuple[float, float],
               wall: str) -> tuple[Rect, str] | None:
    """Draw a footprint of ``size`` (width along the wall, depth) against ``wall``."""
    w, d = size
    if wall in ('e', 'w'):
        w, d = d, w
    if w > inner.w or d > inner.h:
        return None
    if wall == 'n':
        x = float(rng.uniform(inner.x0, inner.x1 - w))
        return Rect(x, inner.y0, x + w, inner.y0 + d), 'n'
    if wall == 's':
        x = float(rng.uniform(inner.x0, inner.x1 - w))
        return Rect(x, inner.y1 - d, x + w, inner.y1), 's'
    if wall == 'w':
        y = float(rng.uniform(inner.y0, inner.y1 - d))
        return Rect(inner.x0, y, inner.x0 + w, y + d), 'w'
    y = float(rng.uniform(inner.y0, inner.y1 - d))
    return Rect(inner.x1 - w, y, inner.x1, y + d), 'e'


def _place(rng: np.random.Generator, kind: ItemKind, inner: Rect, blocked: list[Rect],
           tries: int = 40) -> tuple[Rect, str] | None:
    """Find a free footprint for ``kind`` inside ``inner`` avoiding ``blocked`` (or None)."""
    for _ in range(tries):
        if kind.place == 'center':
            w, d = kind.size_m if rng.random() < 0.5 else kind.size_m[::-1]
            if w > inner.w - 1.2 or d > inner.h - 1.2:
                continue
            cx = float(rng.uniform(inner.x0 + 0.6 + w / 2, inner.x1 - 0.6 - w / 2))
            cy = float(rng.uniform(inner.y0 + 0.6 + d / 2, inner.y1 - 0.6 - d / 2))
            slot = (Rect(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2),
                    'n' if rng.random() < 0.5 else 'w')
        elif kind.place == 'corner':
            w, d = kind.size_m
            if w > inner.w or d > inner.h:
                continue
            x = inner.x0 if rng.random() < 0.5 else inner.x1 - w
            y = inner.y0 if rng.random() < 0.5 else inner.y1 - d
            slot = (Rect(x, y, x + w, y + d), 'n' if y == inner.y0 else 's')
        else:
            slot = _wall_slot(rng, inner, kind.size_m, 'nsew'[int(rng.integers(4))])
            if slot is None:
                continue
        if not any(slot[0].grow(0.25).overlaps(b) for b in blocked):
            return slot
    return None


def _furnish(rng: np.random.Generator, floor: Floor, stairs: Rect | None,
             furniture: dict[str, list[tuple[str, float]]] | None = None) -> None:
    """Put the stairs in ``floor.stairs_room`` and furniture (``furniture``'s lists) in rooms."""
    for room in floor.rooms:
        inner = room.rect.grow(-WALL_M / 2 - 0.05)
        # Keep doorways and their swing clear, and a walking lane down a corridor.
        blocked = [Rect(d.xy[0] - 0.9, d.xy[1] - 0.9, d.xy[0] + 0.9, d.xy[1] + 0.9)
                   for d in floor.doors_of(room.index)]
        if is_corridor(room.room_type):
            cx, cy = room.rect.center
            blocked.append(Rect(room.rect.x0, cy - 0.55, room.rect.x1, cy + 0.55)
                           if room.rect.w >= room.rect.h else
                           Rect(cx - 0.55, room.rect.y0, cx + 0.55, room.rect.y1))
        if stairs is not None and room.index == floor.stairs_room:
            room.items.append(Item('stairs', 'grey', stairs, 'n'))
            blocked.append(stairs.grow(0.6))
        for name, p in (furniture or ROOM_FURNITURE)[room.room_type]:
            if rng.random() >= p:
                continue
            kind = KINDS[name]
            slot = _place(rng, kind, inner, blocked)
            if slot is None:
                continue
            colour = kind.colours[int(rng.integers(len(kind.colours)))]
            room.items.append(Item(name, colour, slot[0], slot[1]))
            if kind.obstacle:
                blocked.append(slot[0])


def make_building(rng: np.random.Generator, scan: str, num_floors: int) -> Building:
    """Draw a random building of ``num_floors`` (1 or 2) floors from ``rng``."""
    width_m = float(rng.uniform(22.0, 34.0))
    height_m = float(rng.uniform(13.0, 19.0))
    px_per_m = min((MAP_WIDTH_PX - 80) / width_m, (MAP_HEIGHT_PX - 60) / height_m)
    px_per_m = round(px_per_m * float(rng.uniform(0.85, 1.0)), 3)
    x0 = (MAP_WIDTH_PX / px_per_m - width_m) / 2
    y0 = (MAP_HEIGHT_PX / px_per_m - height_m) / 2
    plate = Rect(x0, y0, x0 + width_m, y0 + height_m)
    hall_h = float(rng.uniform(1.8, 2.6))
    hall_top = y0 + height_m * float(rng.uniform(0.38, 0.58)) - hall_h / 2
    hall_y = (hall_top, hall_top + hall_h)
    stairs_end = ('left' if rng.random() < 0.5 else 'right') if num_floors > 1 else ''
    tones = list(FLOOR_TONES)
    floors = []
    for level in range(num_floors):
        rooms, doors, windows = _floor_layout(rng, plate, hall_y, stairs_end)
        _room_types(rng, rooms, level)
        order = rng.permutation(len(tones))
        floor_tones = {t: tones[int(order[i % len(tones)])]
                       for i, t in enumerate(sorted(ROOM_FURNITURE))}
        floor = Floor(level, plate, rooms, doors, windows, floor_tones, 0 if stairs_end else -1)
        stairs = None
        if stairs_end:
            inset = WALL_M / 2 + 0.05
            sy0, sy1 = hall_y[0] + inset, hall_y[1] - inset
            sx = plate.x0 + inset if stairs_end == 'left' else plate.x1 - inset - STAIRS_M
            stairs = Rect(sx, sy0, sx + STAIRS_M, sy1)
        _furnish(rng, floor, stairs)
        floors.append(floor)
    return Building(scan, px_per_m, floors, stairs_end)
