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
Lidar maps made solid: what a robot's SLAM map shows, drawn as an occupancy map shows a building.

A 2-D lidar sees the faces of things, not their inside. On a SLAM map a wall is two thin lines
of occupied cells with unknown cells between them (an outer wall one line, its outside unknown),
a cabinet or a bed an outline around unknown cells; at the model's 224 pixels a line one or two
cells thick is a faint grey, where an occupancy map drawn from a plan has walls 0.15 m thick.

:func:`is_lidar_map` tells such a map: an occupancy map (grey levels only, not a line drawing)
whose occupied pixels are mostly thinner than a wall (:data:`THIN_SHARE`). :func:`solid` then
fills the unknown pockets no ``POCKET_M`` square fits in and occupied cells enclose (a wall's
inside, a box's; not the gaps between beams or the shadow behind a box) and grows
occupied cells into unknown ones up to ``WALL_M`` thick. Free space, what the robot saw empty,
is never changed, so the map's geometry stays the robot's; maps of any other kind are returned
as they are.
"""

from __future__ import annotations

from dialoc_ros.data.geometry import OCC_UNKNOWN
import numpy as np
from scipy import ndimage

OCCUPIED_GREY = 100    # as the room parse reads an occupancy map: at or under this is occupied
THIN_M = 0.12          # an occupied line thinner than this is a surface a beam hit, not a wall
THIN_PX = 3            # and thinner than this many pixels
THIN_SHARE = 0.8       # fewer of a lidar map's occupied pixels are thicker (a plan's: all)
POCKET_M = 0.8         # an unknown pocket no square this wide fits in is inside a wall or a box
ENCLOSED = 0.8         # and at least this share of the cells around it are occupied
WALL_M = 0.15          # occupied cells grown into unknown ones to this thickness


def _grey(rgb: np.ndarray) -> np.ndarray | None:
    """The grey level of an RGB map [rows, cols, 3], or None where it has colour."""
    g = rgb[..., 0]
    if not ((g == rgb[..., 1]).all() and (g == rgb[..., 2]).all()):
        return None
    return g


def _square(mask: np.ndarray, size: int) -> np.ndarray:
    """Open ``mask`` by a ``size`` x ``size`` square (two 1-D erosions, two 1-D dilations)."""
    out = np.ascontiguousarray(mask, dtype=bool).view(np.uint8)
    for axis in (0, 1):
        out = ndimage.minimum_filter1d(out, size, axis=axis, mode='constant', cval=0)
    for axis in (0, 1):
        out = ndimage.maximum_filter1d(out, size, axis=axis, mode='constant', cval=0,
                                       origin=-1 + size % 2)
    return out.astype(bool)


def is_lidar_map(rgb: np.ndarray, px_per_m: float) -> bool:
    """Whether an RGB map is an occupancy map whose occupied cells are mostly thin lines."""
    grey = _grey(rgb)
    if grey is None or (np.concatenate([grey[0], grey[-1], grey[:, 0], grey[:, -1]]) == 255).any():
        return False        # a floor plan, in colour or drawn in grey on white paper
    occupied = grey <= OCCUPIED_GREY
    total = int(occupied.sum())
    if total == 0:
        return False
    thick = _square(occupied, max(THIN_PX, int(round(THIN_M * px_per_m))))
    return int(thick.sum()) < THIN_SHARE * total


def solid(rgb: np.ndarray, px_per_m: float) -> np.ndarray:
    """
    Return a lidar map with its walls and boxes drawn solid (any other map unchanged).

    Unknown pockets (unknown pieces not reaching the map's edge) that no :data:`POCKET_M` square
    fits in and whose border is mostly occupied (:data:`ENCLOSED`) become occupied; then unknown cells within half of :data:`WALL_M` of an occupied
    one do. A new array; ``rgb`` is not changed.
    """
    if not is_lidar_map(rgb, px_per_m):
        return rgb
    grey = rgb[..., 0]
    unknown = grey == OCC_UNKNOWN
    occupied = grey <= OCCUPIED_GREY
    regions, n = ndimage.label(unknown)
    edge = np.unique(np.concatenate([regions[0], regions[-1], regions[:, 0], regions[:, -1]]))
    wide = np.unique(regions[_square(unknown, max(2, int(round(POCKET_M * px_per_m))))])
    # Which known cells border each piece: a wall's or a box's inside is walled by occupied
    # cells, a gap between beams or a shadow behind a box lies against free ones.
    border = ndimage.maximum_filter(regions, size=3)
    border[unknown] = 0
    walled = np.bincount(border[occupied], minlength=n + 1)
    opened = np.bincount(border[~occupied & ~unknown], minlength=n + 1)
    del border
    keep = walled < ENCLOSED * (walled + opened)
    keep[0] = True
    keep[edge] = True
    keep[wide] = True
    pocket = ~keep[regions]          # label 0 (not unknown) is kept, so pockets are unknown
    del regions
    occupied |= pocket
    grow = max(1, int(round(WALL_M * px_per_m / 2)))
    near = ndimage.maximum_filter(occupied.view(np.uint8), size=2 * grow + 1).astype(bool)
    occupied |= near & unknown
    out = grey.copy()
    out[occupied & ~(grey <= OCCUPIED_GREY)] = 0
    return np.repeat(out[..., None], 3, axis=-1)
