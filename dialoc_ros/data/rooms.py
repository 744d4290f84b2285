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
Rooms read from a map image alone: a morphological room segmentation and what it tells.

A dialog says things about the observer's room as a whole ("two doors", "a window on my left",
"I'm in a corner"). Whether a room has a window, how many doors it has and where a spot lies in
it are facts about the room's extent, which a ViT at 224 pixels reads poorly (a window is a
pixel wide there and it cannot tell whose wall it is on). This module reads them from the map at
its own resolution, as a robot's room segmentation does:

1. Barriers: walls (and windows) on a floor plan drawn in this benchmark's convention, occupied
   and unknown cells on an occupancy map, and the white outside of a floor plan. A floor plan in
   grey levels or black on white (:func:`is_line_drawing`) has its walls told from thinner
   lines by their thickness, and its outside from what the walls enclose.
2. Door gaps are closed by a morphological closing along each axis, a little longer than a
   door (:data:`DOOR_CLOSING_M`); the free space left falls into connected rooms, and the pixels
   the closing added are the doorways.
3. Per room: its doorways, whether a window pixel lies on its walls (floor plans only), and,
   per spot, the distances to the room's bounding walls; corridors are told by their shape
   (long and narrow, with doorways: :func:`corridors`), not by size, so a building may have
   several or none.

:func:`parse_rooms` gives the segmentation; :func:`room_cells` the per-cell labels of a grid
over the map, in the classes of :mod:`dialoc_ros.model.map_labels`' room facts (window, doors,
corner/between/middle), which ``model.room_facts`` writes into the map tokens. Nothing here
knows a building's plan: it reads the map's pixels, drawn in the convention of
:mod:`dialoc_ros.data.synth.render`, and its scale only; "corner" and "middle" mean what the
dialogs mean by them (:mod:`dialoc_ros.data.synth.dialogs`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dialoc_ros.data.geometry import OCC_UNKNOWN
from dialoc_ros.data.synth.dialogs import CORNER_M, MIDDLE_M
from dialoc_ros.data.synth.render import WALL_RGB, WINDOW_RGB
import numpy as np
from scipy import ndimage

OCCUPIED_GREY = 100         # an occupancy grey at or under this is occupied (about 60 %)
DOOR_CLOSING_M = 1.25       # longer than a doorway (0.95 m), shorter than any room or hallway
WALL_HALF_M = 0.075         # half an inner wall: where no wall is seen behind a room's edge
WINDOW_REACH_M = 0.2        # a window pixel this near a room's free space is on its wall
MIN_ROOM_M2 = 1.0           # free regions smaller than this are clutter, not rooms
MIN_DOOR_M2 = 0.04          # closed gaps smaller than this are not doorways
FURNITURE_M = 0.35          # thicker than any wall: an occupied square this wide is furniture
CORRIDOR_MAX_M = 3.2        # a corridor is at most this wide (the generator's are 1.8 to 2.6 m)
CORRIDOR_ASPECT = 3.5       # and at least this many times as long as it is wide
CORRIDOR_DOORS = 2          # with at least this many doorways
WALL_LINE_M = 0.09          # on a grey line drawing, a dark line this thick or more is a wall
WALL_LINE_PX = 3            # and at least this many pixels (furniture is outlined thinner)
DRAWN_WALLS = 0.5           # a drawing's dark lines are mostly that thick (a lidar map's are not)
LIDAR_LINE_M = 0.12         # on a lidar map fewer than LIDAR_THIN_SHARE of the occupied pixels
LIDAR_THIN_SHARE = 0.8      # are on parts this thick (a map drawn from a plan: all of them)


class RoomParseError(ValueError):
    """A map that cannot be segmented; the message names the map and what is wrong."""


@dataclass
class Rooms:
    """The rooms of a map: ``member`` [rows, cols] int (0: outside), and per room 1..n."""

    member: np.ndarray         # the room each pixel inside the building belongs to
    doors: np.ndarray          # int [n + 1]: doorways touching each room (index 0 unused)
    window: np.ndarray         # bool [n + 1]: a window on the room's walls
    boxes: np.ndarray          # float [n + 1, 4]: row0, col0, row1, col1, at its walls' centres
    hallways: np.ndarray       # bool [n + 1]: the corridors (:func:`corridors`)
    occupancy: bool            # read as an occupancy map (no windows drawn)
    # Each doorway: its centre (row, col) [k, 2] and the rooms it joins (two, rarely more).
    door_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    door_rooms: tuple[tuple[int, ...], ...] = ()

    def neighbours(self, room: int) -> list[int]:
        """Return the rooms a doorway of ``room`` leads to, once each per doorway."""
        return [o for joined in self.door_rooms if room in joined for o in joined if o != room]

    @property
    def count(self) -> int:
        """Count the rooms."""
        return len(self.doors) - 1

    @property
    def hallway(self) -> int:
        """Return the longest corridor, or 0 where there is none."""
        if not self.hallways.any():
            return 0
        extent = np.max(self.boxes[:, 2:] - self.boxes[:, :2], axis=1)
        return int(np.argmax(np.where(self.hallways, extent, -1.0)))


def corridors(boxes: np.ndarray, doors: np.ndarray, px_per_m: float) -> np.ndarray:
    """
    Tell the corridors among rooms by their shape: bool [n + 1] from ``boxes`` and ``doors``.

    A corridor is narrow (at most :data:`CORRIDOR_MAX_M`), long (:data:`CORRIDOR_ASPECT` times
    its width) and has :data:`CORRIDOR_DOORS` doorways or more; the widest room of an open-plan
    office or a warehouse is none.
    """
    sides = np.sort(np.stack([boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]]), axis=0)
    short, long = sides[0] / px_per_m, sides[1] / px_per_m
    out = (short > 0) & (short <= CORRIDOR_MAX_M) & (long >= CORRIDOR_ASPECT * short) & \
        (doors >= CORRIDOR_DOORS)
    out[0] = False
    return out


def is_occupancy(rgb: np.ndarray) -> bool:
    """Whether an RGB map is an occupancy map: grey everywhere (a floor plan has colour)."""
    return bool(((rgb[..., 0] == rgb[..., 1]) & (rgb[..., 1] == rgb[..., 2])).all())


def is_line_drawing(rgb: np.ndarray) -> bool:
    """
    Whether a grey map may be a floor plan drawn in grey levels (or black on white).

    An occupancy map in map_server's greys is never pure white (free space is 254), and a grey
    or monochrome floor plan's paper is, out to the map's edge (where an occupancy image saved
    with white free space has unknown cells). :func:`parse_rooms` reads such a map as a drawing
    if its dark lines are also mostly a wall thick (:data:`DRAWN_WALLS`; a lidar map's are not).
    """
    return _on_paper(rgb) and is_occupancy(rgb)


def _on_paper(rgb: np.ndarray) -> bool:
    """Whether a map's edge has pure white pixels: a drawing's paper (map_server's free is 254)."""
    return bool((_edge(rgb[..., 0]) == 255).any())


def is_lidar_map(rgb: np.ndarray, px_per_m: float) -> bool:
    """
    Whether an RGB map is an occupancy map as a lidar makes it: its occupied cells thin lines.

    A 2-D lidar sees the faces of things, not their inside: on a SLAM map a wall is a line or two
    of occupied cells a cell or two thick, a cabinet an outline, a table its legs; an occupancy
    map drawn from a plan has walls a wall thick and furniture solid. Grey levels only, no pure
    white at the edge (a drawing's paper), and fewer than :data:`LIDAR_THIN_SHARE` of the
    occupied pixels left by an opening with a square :data:`LIDAR_LINE_M` wide (at least
    :data:`WALL_LINE_PX` pixels): such a map is read with the readers a model learnt on lidar
    maps (``model.lidar_readers``).
    """
    if _on_paper(rgb) or not is_occupancy(rgb):
        return False
    occupied = rgb[..., 0] <= OCCUPIED_GREY
    rows, cols = np.nonzero(occupied)
    line = max(WALL_LINE_PX, int(round(LIDAR_LINE_M * px_per_m)))
    return len(rows) > 0 and _in_squares(occupied, rows, cols, line) < LIDAR_THIN_SHARE * len(rows)


def _in_squares(mask: np.ndarray, rows: np.ndarray, cols: np.ndarray, size: int) -> int:
    """
    Count the pixels of ``mask`` (at ``rows``, ``cols``: all of them) in a ``size`` square in it.

    What ``_opened(mask, size).sum()`` gives, from the mask's pixels alone: on a map whose few
    occupied pixels are thin lines, a fraction of the full-size filters' cost.
    """
    h, w = mask.shape
    fits = (rows + size <= h) & (cols + size <= w)      # a square's top left corner
    r, c = rows[fits], cols[fits]
    for dr in range(size):
        for dc in range(size):
            inside = mask[r + dr, c + dc]
            r, c = r[inside], c[inside]
    covered = np.zeros(mask.shape, bool)
    for dr in range(size):
        for dc in range(size):
            covered[r + dr, c + dc] = True
    return int(covered.sum())


def _colour(rgb: np.ndarray, colour: tuple[int, int, int]) -> np.ndarray:
    return (rgb == np.asarray(colour, np.uint8)).all(axis=-1)


def _closed(barrier: np.ndarray, length: int) -> np.ndarray:
    """Close ``barrier`` along rows and along columns by a line ``length`` long."""
    pad = length + 1
    padded = np.pad(barrier, pad, constant_values=True).view(np.uint8)
    out = np.zeros(padded.shape, bool)
    for axis in (0, 1):
        grown = ndimage.maximum_filter1d(padded, length, axis=axis)
        out |= ndimage.minimum_filter1d(grown, length, axis=axis, origin=-1 + length % 2
                                        ).astype(bool)
    return out[pad:-pad, pad:-pad]


def _counts(labels: np.ndarray, n: int) -> np.ndarray:
    """``np.bincount`` of labels 0..n [rows, cols], a block of rows at a time (no int64 copy)."""
    out = np.zeros(n + 1, np.int64)
    step = max(1, (1 << 20) // max(1, labels.shape[1]))
    for row in range(0, labels.shape[0], step):
        out += np.bincount(labels[row:row + step].ravel(), minlength=n + 1)
    return out


def _edge(image: np.ndarray) -> np.ndarray:
    """Return the pixels of an image's border: first and last row, first and last column."""
    return np.concatenate([image[0], image[-1], image[:, 0], image[:, -1]])


def _reaching_edge(mask: np.ndarray) -> np.ndarray:
    """Return the pixels of ``mask`` in its connected pieces that touch the image's border."""
    regions, _ = ndimage.label(mask)
    edge = np.unique(_edge(regions))
    return np.isin(regions, edge[edge > 0])


def _neighbour_labels(label: np.ndarray, rows: np.ndarray, cols: np.ndarray, outside: int
                      ) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the largest and smallest label in each pixel's 3 x 3 neighbourhood (0 as ``outside``).

    For the pixels (``rows``, ``cols``) only: what a 3 x 3 grey dilation of ``label`` (and of
    its negation) gives there, past the map's edge reading the edge pixel as the dilation's
    reflection does, without the two full-size arrays.
    """
    grown = np.zeros(len(rows), label.dtype)
    lowest = np.full(len(rows), outside, label.dtype)
    for dr in (-1, 0, 1):
        r = np.clip(rows + dr, 0, label.shape[0] - 1)
        for dc in (-1, 0, 1):
            near = label[r, np.clip(cols + dc, 0, label.shape[1] - 1)]
            np.maximum(grown, near, out=grown)
            np.minimum(lowest, np.where(near > 0, near, outside), out=lowest)
    return grown, lowest


def _opened(mask: np.ndarray, size: int) -> np.ndarray:
    """
    Open ``mask`` by a ``size`` x ``size`` square: ``ndimage.binary_opening``'s result, faster.

    A square is a row times a column, so the erosion and the dilation are each two 1-D
    minimum or maximum filters, whose cost does not grow with the square (the 2-D opening's
    does: it took most of a large map's intake). An even square's dilation is shifted by one
    pixel, as scipy reflects the structure.
    """
    out = np.ascontiguousarray(mask, dtype=bool).view(np.uint8)
    for axis in (0, 1):
        out = ndimage.minimum_filter1d(out, size, axis=axis, mode='constant', cval=0)
    for axis in (0, 1):
        out = ndimage.maximum_filter1d(out, size, axis=axis, mode='constant', cval=0,
                                       origin=-1 + size % 2)
    return out.astype(bool)


def _wall_centres(walls: np.ndarray, box: tuple[slice, slice], px_per_m: float
                  ) -> tuple[float, float, float, float]:
    """
    Move a room's free-space box (row0, col0, row1, col1) out to its walls' centre lines.

    Each side moves by half its wall's thickness: the median run of wall pixels behind it
    (outer walls are drawn thicker than inner ones), or :data:`WALL_HALF_M` where none is seen.
    """
    r0, r1, c0, c1 = box[0].start, box[0].stop, box[1].start, box[1].stop
    reach = int(round(4 * WALL_HALF_M * px_per_m)) + 1
    h, w = walls.shape
    strips = (walls[max(r0 - reach, 0):r0, c0:c1][::-1], walls[r1:r1 + reach, c0:c1],
              walls[r0:r1, max(c0 - reach, 0):c0][:, ::-1].T, walls[r0:r1, c1:c1 + reach].T)
    half = []
    for strip in strips:
        # The run of wall pixels from the room's edge outwards, per column of the strip.
        runs = np.argmin(np.vstack([strip, np.zeros((1, strip.shape[1]), bool)]), axis=0)
        runs = runs[runs > 0]
        half.append(np.median(runs) / 2 if len(runs) else WALL_HALF_M * px_per_m)
    return r0 - half[0], c0 - half[2], r1 + half[1], c1 + half[3]


def _drawn_walls(grey: np.ndarray, px_per_m: float, square: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """
    Read a grey-level floor plan's walls, outside and furniture: bool [rows, cols] each.

    None where the map's dark lines are mostly thinner than a wall: no drawing.

    Dark pixels (as an occupancy map's occupied ones) at least :data:`WALL_LINE_M` thick are
    walls, and dark blobs wider than furniture are furniture; thinner lines (furniture
    outlines, door leaves and swings) are neither. Outside is the white paper the walls, their
    doorways closed, leave connected to the map's edge: the rooms' floors may be as white as
    the paper (black on white), or grey (a grey plan, whose windows are no walls).
    """
    dark = grey <= OCCUPIED_GREY
    obstacles = _opened(dark, square)
    line = max(WALL_LINE_PX, int(round(WALL_LINE_M * px_per_m)))
    lines = dark & ~obstacles
    del dark
    walls = _opened(lines, line)
    if walls.sum() < DRAWN_WALLS * lines.sum():
        return None
    del lines
    # Doorways closed, but not the paper between the building and the map's edge: past the
    # edge is open here (a margin wider than the closing keeps _closed's walled edge away).
    length = max(2, int(round(DOOR_CLOSING_M * px_per_m)))
    margin = length + 2
    sealed = _closed(np.pad(walls | obstacles, margin), length)[margin:-margin, margin:-margin]
    outside = _reaching_edge((grey == 255) & ~sealed)
    return walls, outside, obstacles


def parse_rooms(rgb: np.ndarray, px_per_m: float, source: str = 'map') -> Rooms:
    """
    Segment a map into rooms and read their doorways, windows and walls.

    ``rgb`` is uint8 [rows, cols, 3], as :func:`~dialoc_ros.data.way.map_to_rgb` gives it, at
    ``px_per_m`` map pixels per metre; ``source`` names it in an error.
    """
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise RoomParseError(f'{source}: expected an RGB uint8 image, got shape {rgb.shape} '
                             f'{rgb.dtype}')
    if not (np.isfinite(px_per_m) and px_per_m > 0):
        raise RoomParseError(f'{source}: pixels per metre must be positive, got {px_per_m}')
    occupancy = is_occupancy(rgb)
    square = max(2, int(round(FURNITURE_M * px_per_m)))
    drawn = _drawn_walls(rgb[..., 0], px_per_m, square) if is_line_drawing(rgb) else None
    if drawn is not None:
        walls, outside, obstacles = drawn
        window = np.zeros(walls.shape, bool)      # not told from a wall in grey levels
    elif occupancy:
        grey = rgb[..., 0]
        outside = grey == OCC_UNKNOWN
        occupied = grey <= OCCUPIED_GREY
        # Walls are thin; what a square wider than a wall fits into is furniture (or the wall
        # it stands against), which bounds the free space but does not split rooms.
        obstacles = _opened(occupied, square)
        walls = occupied & ~obstacles
        del occupied
        window = np.zeros(grey.shape, bool)
    else:
        white = _colour(rgb, (255, 255, 255))
        outside = _reaching_edge(white)
        del white
        window = _colour(rgb, WINDOW_RGB)
        walls = _colour(rgb, WALL_RGB) | window
        obstacles = np.zeros(walls.shape, bool)
    barrier = walls | outside
    closed = _closed(barrier, max(2, int(round(DOOR_CLOSING_M * px_per_m))))
    area = px_per_m ** 2
    label, n = ndimage.label(~(closed | obstacles))
    sizes = _counts(label, n)
    keep = sizes >= MIN_ROOM_M2 * area
    keep[0] = False
    # int32 labels (ndimage's own) throughout: a large map's parse is a few full-size arrays.
    remap = np.zeros(n + 1, np.int32)
    remap[keep] = np.arange(1, int(keep.sum()) + 1, dtype=np.int32)
    label = remap[label]
    n = int(keep.sum())
    # Every pixel of the building belongs to its nearest room: furniture, walls and doorways.
    ir, ic = ndimage.distance_transform_edt(label == 0, return_distances=False,
                                            return_indices=True)
    member = label[ir, ic] if n else np.zeros_like(label)
    del ir, ic                  # two full-size index arrays, not needed past here
    member[outside] = 0
    boxes = np.zeros((n + 1, 4))
    body = np.where(closed & ~obstacles, 0, member)   # free space and furniture
    for i, sl in enumerate(ndimage.find_objects(body, max_label=n), start=1):
        if sl is not None:
            boxes[i] = _wall_centres(walls, sl, px_per_m)
    del body
    # Doorways: the pixels the closing filled, in pieces large enough to walk through, that
    # join two rooms (a gap between furniture and a wall touches one).
    gaps, g = ndimage.label(closed & ~barrier & ~obstacles)
    gap_sizes = _counts(gaps, g)
    rows, cols = np.nonzero(gaps)
    grown, lowest = _neighbour_labels(label, rows, cols, n + 1)
    doors = np.zeros(n + 1, np.int64)
    sides: dict[int, set[int]] = {}
    for gap, hi, lo in zip(gaps[rows, cols], grown, lowest):
        if gap_sizes[gap] >= MIN_DOOR_M2 * area:
            sides.setdefault(int(gap), set()).update(x for x in (int(hi), int(lo))
                                                     if 0 < x <= n)
    centre = np.stack([np.bincount(gaps[rows, cols], weights=w, minlength=g + 1)
                       for w in (rows, cols)], 1) / np.maximum(gap_sizes, 1)[:, None]
    door_px, door_rooms = [], []
    for gap, rooms in sorted(sides.items()):
        if len(rooms) >= 2:
            for room in rooms:
                doors[room] += 1
            door_px.append(centre[gap])
            door_rooms.append(tuple(sorted(rooms)))
    windowed = np.zeros(n + 1, bool)
    if window.any() and n:
        reach = max(1, int(round(WINDOW_REACH_M * px_per_m)))
        near = ndimage.grey_dilation(label, size=(2 * reach + 1, 2 * reach + 1))
        windowed[np.unique(near[window])] = True
        windowed[0] = False
    return Rooms(member, doors, windowed, boxes, corridors(boxes, doors, px_per_m), occupancy,
                 np.asarray(door_px, float).reshape(-1, 2), tuple(door_rooms))


def place_of(walls: np.ndarray) -> np.ndarray:
    """
    Name each spot's place in its room from its distances to the four walls, sorted, in metres.

    ``walls`` [4, ...], nearest first; returns 2 (corner: two walls nearer than ``CORNER_M``),
    4 (middle: every wall farther than ``MIDDLE_M``) or 3 (between), as ``POSITION_CLASSES``
    of :mod:`dialoc_ros.model.map_labels` number them.
    """
    return np.where(walls[1] < CORNER_M, 2, np.where(walls[0] > MIDDLE_M, 4, 3))


def spots(rooms: Rooms, rows: np.ndarray, cols: np.ndarray, px_per_m: float
          ) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the room of each spot at pixel ``rows``, ``cols`` (0 outside) and its place in it.

    The place is :func:`place_of`'s, except that corridors have no corners (the dialogs say
    "corner" of rooms only).
    """
    h, w = rooms.member.shape
    r = np.clip(np.asarray(rows, dtype=np.float64), 0, h - 1)
    c = np.clip(np.asarray(cols, dtype=np.float64), 0, w - 1)
    room = rooms.member[r.astype(int), c.astype(int)]
    box = rooms.boxes[room]
    walls = np.sort(np.stack([r - box[..., 0], box[..., 2] - r, c - box[..., 1],
                              box[..., 3] - c]), axis=0) / px_per_m
    place = place_of(walls)
    place[rooms.hallways[room] & (place == 2)] = 3
    return room, place


# Classes as in dialoc_ros.model.map_labels (WINDOW_CLASSES, DOOR_CLASSES, POSITION_CLASSES).
def room_cells(rooms: Rooms, grid_hw: tuple[int, int], px_per_m: float) -> np.ndarray:
    """
    Label the centres of a ``grid_hw`` grid over the map with its rooms' facts.

    Returns int64 [4, rows, cols]: the room's window (0 outside, 1 none, 2 a window; -1, unknown,
    on an occupancy map, which draws none), its doorways (0 outside, then 1, 2, 3, 4 or more),
    the cell's place (0 outside, 1 hallway, 2 corner, 3 between, 4 middle), and the room's
    number (0 outside, 1 to ``rooms.count``). A centre on a wall, in a doorway or on furniture
    takes its nearest room.
    """
    rows, cols = grid_hw
    h, w = rooms.member.shape
    rr, cc = np.meshgrid((np.arange(rows) + 0.5) * h / rows, (np.arange(cols) + 0.5) * w / cols,
                         indexing='ij')
    room, place = spots(rooms, rr, cc, px_per_m)
    out = np.zeros((4, rows, cols), np.int64)
    inside = room > 0
    out[0][inside] = -1 if rooms.occupancy else 1 + rooms.window[room[inside]]
    out[1][inside] = np.clip(rooms.doors[room[inside]], 1, 4)
    place[rooms.hallways[room]] = 1
    out[2][inside] = place[inside]
    out[3] = room
    return out
