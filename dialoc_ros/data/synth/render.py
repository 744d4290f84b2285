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
Top-down renders of a synthetic floor: the RGBA floor plan and its occupancy-style twin.

The floor plan is drawn like the WAY maps: transparent outside the building, a floor tone per
room, dark walls with door gaps and swings, light-blue windows, and each piece of furniture as a
recognisable top-down glyph in its colour. The occupancy render uses the map_server convention
(free 254, occupied 0, unknown 205): walls and furniture occupied, floor free, outside unknown.
Rugs and mats are drawn on the floor plan but are free space on the occupancy map.
"""

from __future__ import annotations

from dialoc_ros.data.geometry import OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN
from dialoc_ros.data.synth.buildings import (
    Building, COLOURS, DOOR_M, Floor, Item, Rect, WALL_M)
from dialoc_ros.data.way import MAP_HEIGHT_PX, MAP_WIDTH_PX
import numpy as np
from PIL import Image, ImageDraw, ImageFont

WALL_RGB = (58, 58, 62)
WINDOW_RGB = (150, 204, 240)
OUTLINE_RGB = (70, 70, 70)
LABEL_RGB = (20, 20, 20)


def _shade(rgb: tuple[int, int, int], f: float) -> tuple[int, int, int]:
    return tuple(int(max(0, min(255, c * f))) for c in rgb)  # type: ignore[return-value]


class _Pen:
    """Draws metre-space shapes on a pixel canvas."""

    def __init__(self, draw: ImageDraw.ImageDraw, px_per_m: float, outline_only: bool = False,
                 width_scale: float = 1.0):
        self.d = draw
        self.s = px_per_m
        self.outline_only = outline_only      # shapes drawn as their outline in the fill colour
        self.k = width_scale                  # line widths times this

    def _style(self, fill, outline, width: int):
        if self.outline_only and fill is not None:
            fill, outline = None, outline if outline is not None else fill
        return fill, outline, max(1, round(width * self.k))

    def box(self, r: Rect) -> list[float]:
        return [r.x0 * self.s, r.y0 * self.s, r.x1 * self.s, r.y1 * self.s]

    def rect(self, r: Rect, fill, outline=None, width: int = 1) -> None:
        fill, outline, width = self._style(fill, outline, width)
        self.d.rectangle(self.box(r), fill=fill, outline=outline, width=width)

    def ellipse(self, r: Rect, fill, outline=None, width: int = 1) -> None:
        fill, outline, width = self._style(fill, outline, width)
        self.d.ellipse(self.box(r), fill=fill, outline=outline, width=width)

    def line(self, p0, p1, fill, width_m: float) -> None:
        self.d.line([p0[0] * self.s, p0[1] * self.s, p1[0] * self.s, p1[1] * self.s],
                    fill=fill, width=max(1, round(width_m * self.s * self.k)))


def _local(item: Item, u0: float, v0: float, u1: float, v1: float) -> Rect:
    """
    Map a sub-rectangle given in the item's own frame to metres.

    u runs along the back wall, v away from it, both as fractions of the footprint.
    """
    r = item.rect
    if item.back == 'n':
        return Rect(r.x0 + u0 * r.w, r.y0 + v0 * r.h, r.x0 + u1 * r.w, r.y0 + v1 * r.h)
    if item.back == 's':
        return Rect(r.x0 + u0 * r.w, r.y1 - v1 * r.h, r.x0 + u1 * r.w, r.y1 - v0 * r.h)
    if item.back == 'w':
        return Rect(r.x0 + v0 * r.w, r.y0 + u0 * r.h, r.x0 + v1 * r.w, r.y0 + u1 * r.h)
    return Rect(r.x1 - v1 * r.w, r.y0 + u0 * r.h, r.x1 - v0 * r.w, r.y0 + u1 * r.h)


def _glyph(pen: _Pen, item: Item) -> None:
    """Draw one piece of furniture as its top-down glyph."""
    c = COLOURS[item.colour]
    dark, light = _shade(c, 0.6), _shade(c, 1.25)
    k, L = item.kind, (lambda *a: _local(item, *a))
    if k == 'bed':
        pen.rect(item.rect, c, OUTLINE_RGB)
        pen.rect(L(0, 0, 1, 0.08), dark)                       # headboard
        pen.rect(L(0.08, 0.1, 0.46, 0.26), (250, 250, 250), OUTLINE_RGB)
        pen.rect(L(0.54, 0.1, 0.92, 0.26), (250, 250, 250), OUTLINE_RGB)
        pen.rect(L(0, 0.36, 1, 1), light, OUTLINE_RGB)         # blanket
    elif k == 'sofa':
        pen.rect(item.rect, c, OUTLINE_RGB)
        pen.rect(L(0, 0, 1, 0.3), dark)                        # back
        pen.rect(L(0, 0, 0.12, 1), dark)
        pen.rect(L(0.88, 0, 1, 1), dark)
        pen.rect(L(0.14, 0.34, 0.49, 0.95), light, OUTLINE_RGB)
        pen.rect(L(0.51, 0.34, 0.86, 0.95), light, OUTLINE_RGB)
    elif k == 'armchair':
        pen.rect(item.rect, c, OUTLINE_RGB)
        pen.rect(L(0, 0, 1, 0.3), dark)
        pen.rect(L(0.2, 0.35, 0.8, 0.92), light, OUTLINE_RGB)
    elif k == 'toilet':
        pen.rect(L(0.05, 0, 0.95, 0.3), c, OUTLINE_RGB)         # tank
        pen.ellipse(L(0.1, 0.25, 0.9, 1.0), c, OUTLINE_RGB, 2)  # bowl
        pen.ellipse(L(0.3, 0.45, 0.7, 0.85), (190, 220, 235))
    elif k == 'sink':
        pen.rect(item.rect, c, OUTLINE_RGB)
        pen.ellipse(L(0.2, 0.2, 0.8, 0.85), (190, 220, 235), OUTLINE_RGB)
    elif k == 'bathtub':
        pen.rect(item.rect, c, OUTLINE_RGB, 2)
        pen.ellipse(L(0.12, 0.08, 0.88, 0.92), (180, 214, 236), OUTLINE_RGB)
    elif k == 'shower':
        pen.rect(item.rect, (214, 232, 240), OUTLINE_RGB, 2)
        pen.line(L(0, 0, 1, 1).center, (item.rect.x0, item.rect.y0), OUTLINE_RGB, 0.03)
        pen.line(L(0, 0, 1, 1).center, (item.rect.x1, item.rect.y1), OUTLINE_RGB, 0.03)
        pen.ellipse(L(0.42, 0.42, 0.58, 0.58), OUTLINE_RGB)
    elif k == 'stove':
        pen.rect(item.rect, c, OUTLINE_RGB)
        for u, v in ((0.28, 0.3), (0.72, 0.3), (0.28, 0.72), (0.72, 0.72)):
            pen.ellipse(L(u - 0.15, v - 0.15, u + 0.15, v + 0.15), None, (200, 60, 40), 2)
    elif k == 'fridge':
        pen.rect(item.rect, c, OUTLINE_RGB, 2)
        pen.rect(L(0, 0.8, 1, 0.86), dark)
        pen.rect(L(0.4, 0.88, 0.6, 0.96), OUTLINE_RGB)
    elif k == 'counter':
        pen.rect(item.rect, c, OUTLINE_RGB)
        pen.rect(L(0, 0.82, 1, 1), dark)
    elif k in ('dining table', 'kitchen table', 'coffee table'):
        r = item.rect
        if k != 'coffee table':                                # chairs around the table
            for fx in (0.25, 0.75):
                for top in (True, False):
                    cx, cy = r.x0 + fx * r.w, r.y0 - 0.28 if top else r.y1 + 0.28
                    pen.rect(Rect(cx - 0.2, cy - 0.18, cx + 0.2, cy + 0.18), _shade(c, 0.8),
                             OUTLINE_RGB)
        pen.rect(r, c, OUTLINE_RGB, 2)
        pen.rect(r.grow(-min(r.w, r.h) * 0.15), light)
    elif k == 'desk':
        pen.rect(item.rect, c, OUTLINE_RGB, 2)
        pen.rect(L(0.08, 0.1, 0.45, 0.45), (40, 40, 40))        # monitor/laptop
        pen.ellipse(L(0.55, 0.75, 0.85, 1.1), (90, 90, 90), OUTLINE_RGB)   # chair
    elif k == 'tv':
        pen.rect(item.rect, c, (10, 10, 10))
        pen.rect(L(0.05, 0.3, 0.95, 0.7), (80, 90, 110))
    elif k == 'rug' or k == 'exercise mat':
        pen.rect(item.rect, c, dark, 3)
        pen.rect(item.rect.grow(-0.18), None, light, 2)
    elif k == 'fireplace':
        pen.rect(item.rect, (150, 150, 150), OUTLINE_RGB, 2)
        pen.rect(L(0.25, 0, 0.75, 0.7), (30, 30, 30))
        pen.ellipse(L(0.36, 0.1, 0.64, 0.55), (240, 120, 30))
    elif k == 'piano':
        pen.rect(item.rect, c, OUTLINE_RGB)
        keys = L(0.05, 0.65, 0.95, 0.95)
        pen.rect(keys, (250, 250, 250), OUTLINE_RGB)
        for i in range(1, 12):
            u = 0.05 + 0.9 * i / 12
            pen.rect(L(u - 0.012, 0.65, u + 0.012, 0.85), (20, 20, 20))
        pen.rect(L(0.35, 1.05, 0.65, 1.35), dark)              # stool
    elif k in ('bookshelf', 'shelves', 'cabinet', 'wardrobe'):
        pen.rect(item.rect, c, OUTLINE_RGB, 2)
        n = {'bookshelf': 6, 'shelves': 4, 'cabinet': 2, 'wardrobe': 2}[k]
        for i in range(1, n):
            a, b = L(i / n - 0.005, 0, i / n + 0.005, 1), None
            pen.rect(a, dark, b)
        if k == 'bookshelf':
            for i in range(n):
                book = ((200, 60, 60), (60, 100, 190), (230, 190, 60))[i % 3]
                pen.rect(L(i / n + 0.03, 0.1, (i + 1) / n - 0.03, 0.6), book)
    elif k == 'plant':
        pen.ellipse(L(0.2, 0.2, 0.8, 0.8), (120, 78, 40), OUTLINE_RGB)   # pot
        for du, dv in ((0, -0.25), (0.25, 0), (0, 0.25), (-0.25, 0), (0, 0)):
            pen.ellipse(L(0.3 + du, 0.3 + dv, 0.7 + du, 0.7 + dv), c)
        pen.ellipse(L(0.38, 0.38, 0.62, 0.62), _shade(c, 0.7))
    elif k in ('washing machine', 'dryer'):
        pen.rect(item.rect, c, OUTLINE_RGB, 2)
        pen.ellipse(L(0.18, 0.18, 0.82, 0.82), (170, 200, 225) if k == 'washing machine'
                    else (200, 200, 200), OUTLINE_RGB, 2)
    elif k == 'treadmill':
        pen.rect(item.rect, c, OUTLINE_RGB)
        pen.rect(L(0.12, 0.18, 0.88, 0.95), (70, 70, 70))
        for i in range(1, 8):
            pen.rect(L(0.12, 0.18 + 0.77 * i / 8, 0.88, 0.19 + 0.77 * i / 8), (110, 110, 110))
        pen.rect(L(0, 0, 1, 0.1), dark)
    elif k == 'weight bench':
        pen.rect(L(0.25, 0, 0.75, 1), c, OUTLINE_RGB)
        pen.rect(L(0, 0.1, 1, 0.16), (60, 60, 60))
        pen.ellipse(L(-0.1, 0.02, 0.12, 0.24), (30, 30, 30))
        pen.ellipse(L(0.88, 0.02, 1.1, 0.24), (30, 30, 30))
    elif k == 'bench':
        pen.rect(item.rect, c, OUTLINE_RGB, 2)
        pen.rect(L(0.05, 0.3, 0.95, 0.7), _shade(c, 1.15))
    elif k == 'stairs':
        r = item.rect
        pen.rect(r, (200, 200, 200), OUTLINE_RGB, 2)
        steps = 11
        for i in range(1, steps):
            x = r.x0 + r.w * i / steps
            pen.line((x, r.y0), (x, r.y1), OUTLINE_RGB, 0.03)
        cy = r.center[1]
        pen.line((r.x0 + 0.2, cy), (r.x1 - 0.2, cy), (40, 40, 40), 0.05)
    elif k == 'nightstand':
        pen.rect(item.rect, c, OUTLINE_RGB, 2)
        pen.ellipse(L(0.3, 0.3, 0.7, 0.7), (250, 230, 140))     # lamp
    else:  # pragma: no cover - every kind above has a glyph
        raise ValueError(f'no glyph for {k}')


def _wall_segments(floor: Floor) -> list[tuple[tuple[float, float], tuple[float, float], float]]:
    """Wall segments (p0, p1, thickness in metres) with the door gaps cut out."""
    plate = floor.plate
    walls: dict[tuple[float, float, float, float], float] = {}
    for room in floor.rooms:
        r = room.rect
        for x0, y0, x1, y1 in ((r.x0, r.y0, r.x1, r.y0), (r.x0, r.y1, r.x1, r.y1),
                               (r.x0, r.y0, r.x0, r.y1), (r.x1, r.y0, r.x1, r.y1)):
            outer = (y0 == y1 and y0 in (plate.y0, plate.y1)) or \
                    (x0 == x1 and x0 in (plate.x0, plate.x1))
            walls[(x0, y0, x1, y1)] = WALL_M * (1.7 if outer else 1.0)
    out = []
    for (x0, y0, x1, y1), thickness in walls.items():
        horizontal = y0 == y1
        if horizontal:
            cuts = [d.xy[0] for d in floor.doors
                    if d.horizontal and abs(d.xy[1] - y0) < 1e-6 and x0 <= d.xy[0] <= x1]
        else:
            cuts = [d.xy[1] for d in floor.doors
                    if not d.horizontal and abs(d.xy[0] - x0) < 1e-6 and y0 <= d.xy[1] <= y1]
        pos, end = (x0, x1) if horizontal else (y0, y1)
        spans = []
        for c in sorted(cuts):
            spans.append((pos, c - DOOR_M / 2))
            pos = c + DOOR_M / 2
        spans.append((pos, end))
        for a, b in spans:
            if b > a:
                out.append(((a, y0), (b, y0), thickness) if horizontal
                           else ((x0, a), (x0, b), thickness))
    return out


def _draw_walls(pen: _Pen, floor: Floor, fill) -> None:
    """Draw the walls with their door gaps, and a post at every room corner to join them."""
    for p0, p1, t in _wall_segments(floor):
        pen.line(p0, p1, fill, t)
    h = WALL_M * 0.85 * pen.k
    for room in floor.rooms:
        r = room.rect
        for x, y in ((r.x0, r.y0), (r.x1, r.y0), (r.x0, r.y1), (r.x1, r.y1)):
            pen.rect(Rect(x - h, y - h, x + h, y + h), fill)


def render_floorplan(building: Building, floor: Floor, fills: bool = True,
                     line_scale: float = 1.0, glyphs: str = 'full',
                     labels: bool = False) -> np.ndarray:
    """
    Render the RGBA floor plan of ``floor``: [row, col, 4] uint8, 700 x 1200.

    The defaults draw the benchmark's floor plan. ``fills=False`` leaves rooms unfilled and
    draws furniture as outlines; ``line_scale`` scales line widths and walls; ``glyphs='boxes'``
    draws each piece of furniture as a plain box in its colour; ``labels`` writes room names.
    """
    image = Image.new('RGBA', (MAP_WIDTH_PX, MAP_HEIGHT_PX), (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    pen = _Pen(draw, building.px_per_m, width_scale=line_scale)
    furniture = _Pen(draw, building.px_per_m, outline_only=not fills, width_scale=line_scale)
    for room in floor.rooms:
        if fills:
            pen.rect(room.rect, floor.floor_tones[room.room_type] + (255,))
    for room in floor.rooms:          # flat things first, so furniture stands on rugs
        for item in sorted(room.items, key=lambda i: i.obstacle):
            if glyphs == 'boxes':
                furniture.rect(item.rect, COLOURS[item.colour], OUTLINE_RGB)
            else:
                _glyph(furniture, item)
    _draw_walls(pen, floor, WALL_RGB)
    if labels:
        _draw_labels(draw, building, floor)
    for w in floor.windows:
        pen.line(w.p0, w.p1, WINDOW_RGB, WALL_M * 0.9)
    for d in floor.doors:             # the door leaf and its swing
        x, y = d.xy
        half = DOOR_M / 2
        s = building.px_per_m
        if d.horizontal:
            hinge, tip = (x - half, y), (x - half, y + DOOR_M)
            box = [(x - half - DOOR_M) * s, (y - DOOR_M) * s, (x - half + DOOR_M) * s,
                   (y + DOOR_M) * s]
            pen.d.arc(box, 0, 90, fill=(120, 120, 120), width=1)
        else:
            hinge, tip = (x, y - half), (x + DOOR_M, y - half)
            box = [(x - DOOR_M) * s, (y - half - DOOR_M) * s, (x + DOOR_M) * s,
                   (y - half + DOOR_M) * s]
            pen.d.arc(box, 0, 90, fill=(120, 120, 120), width=1)
        pen.line(hinge, tip, (110, 110, 110), 0.04)
    return np.asarray(image)


def _draw_labels(draw: ImageDraw.ImageDraw, building: Building, floor: Floor) -> None:
    """Write each room's type at its centre in PIL's default font, sized to the map's scale."""
    font = ImageFont.load_default(size=max(8, round(0.35 * building.px_per_m)))
    for room in floor.rooms:
        x, y = room.rect.center
        draw.text((x * building.px_per_m, y * building.px_per_m), room.room_type,
                  fill=LABEL_RGB + (255,), font=font, anchor='mm')


def render_occupancy(building: Building, floor: Floor) -> np.ndarray:
    """Render the occupancy map of ``floor``: [row, col] uint8, 254 free/0 occupied/205 unknown."""
    image = Image.new('L', (MAP_WIDTH_PX, MAP_HEIGHT_PX), OCC_UNKNOWN)
    pen = _Pen(ImageDraw.Draw(image), building.px_per_m)
    for room in floor.rooms:
        pen.rect(room.rect, OCC_FREE)
    for room in floor.rooms:
        for item in room.items:
            if item.obstacle:
                pen.rect(item.rect, OCC_OCCUPIED)
    _draw_walls(pen, floor, OCC_OCCUPIED)
    return np.asarray(image)
