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
Maps for the localizer: an image with its metric geometry, from any of the inputs it accepts.

A :class:`GridMap` is an image [row, col] with row 0 at the top, ``resolution_m`` metres per
pixel and ``origin`` = (x, y, yaw) of the bottom-left corner in the map frame, as map_server
and nav_msgs/OccupancyGrid define it. Pixel (x=col, y=row) sits in the map frame at
``x = origin_x + col * resolution``, ``y = origin_y + (rows - row) * resolution`` (rotated by
yaw about the origin). It comes from occupancy values (-1 unknown, 0..100), an RGB or grey
image with a resolution, a map_server YAML, or a WAY floor plan. No torch, no rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path

import cv2
from dialoc_ros.data import geometry
from dialoc_ros.data.figures import belief_colour_lut
from dialoc_ros.data.geometry import map_m_to_pixels, occupancy_grey, pixels_to_map_m
from dialoc_ros.data.way import map_to_rgb
import numpy as np

# The data layer's occupancy codes, under the names this module has always exported.
OCC_FREE_PX, OCC_OCCUPIED_PX, OCC_UNKNOWN_PX = (
    geometry.OCC_FREE, geometry.OCC_OCCUPIED, geometry.OCC_UNKNOWN)


class MapError(ValueError):
    """A map input is unusable; the message names the input and what is wrong."""


@dataclass(frozen=True)
class GridMap:
    """An image with its geometry. ``free`` marks cells a person can stand on (or None)."""

    rgb: np.ndarray                          # uint8 [rows, cols, 3], row 0 at the top
    resolution_m: float
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    free: np.ndarray | None = None           # bool [rows, cols]
    source: str = 'map'

    def __post_init__(self) -> None:
        if self.rgb.ndim != 3 or self.rgb.shape[2] != 3 or self.rgb.dtype != np.uint8:
            raise MapError(f'{self.source}: expected an RGB uint8 image, got shape '
                           f'{self.rgb.shape} {self.rgb.dtype}')
        if min(self.rgb.shape[:2]) < 2:
            raise MapError(f'{self.source}: map of {self.rgb.shape[1]} x {self.rgb.shape[0]} '
                           'cells is too small')
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise MapError(f'{self.source}: resolution must be a positive number of metres '
                           f'per cell, got {self.resolution_m}')
        if not all(math.isfinite(v) for v in self.origin):
            raise MapError(f'{self.source}: origin must be finite, got {self.origin}')

    @property
    def rows(self) -> int:
        return self.rgb.shape[0]

    @property
    def cols(self) -> int:
        return self.rgb.shape[1]

    def pixels_to_metres(self, cols: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Map pixel positions (x=col, y=row; arrays) to map-frame [N, 2] metres."""
        pixels = np.stack([np.asarray(cols, dtype=np.float64).ravel(),
                           np.asarray(rows, dtype=np.float64).ravel()], -1)
        x, y = pixels_to_map_m(pixels, self.rows, 1.0 / self.resolution_m).T
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        return np.stack([self.origin[0] + c * x - s * y, self.origin[1] + s * x + c * y], -1)

    def metres_to_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Map map-frame [N, 2] metres to pixel positions [N, 2] as (x=col, y=row)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        dx, dy = xy[:, 0] - self.origin[0], xy[:, 1] - self.origin[1]
        c, s = math.cos(self.origin[2]), math.sin(self.origin[2])
        x, y = c * dx + s * dy, -s * dx + c * dy
        return map_m_to_pixels(np.stack([x, y], -1), self.rows, 1.0 / self.resolution_m)

    def inside(self, pixels_xy: np.ndarray) -> np.ndarray:
        """Tell which pixel positions lie on the map."""
        p = np.asarray(pixels_xy).reshape(-1, 2)
        return (p[:, 0] >= 0) & (p[:, 0] < self.cols) & (p[:, 1] >= 0) & (p[:, 1] < self.rows)

    def grid_waypoints(self, spacing_m: float) -> np.ndarray:
        """Candidate waypoints: free cells on a grid ``spacing_m`` apart, as [N, 2] metres."""
        step = max(1, int(round(spacing_m / self.resolution_m)))
        rows = np.arange(step // 2, self.rows, step)
        cols = np.arange(step // 2, self.cols, step)
        rr, cc = np.meshgrid(rows, cols, indexing='ij')
        keep = np.ones(rr.shape, dtype=bool) if self.free is None else self.free[rr, cc]
        if not keep.any():                   # no free cell on the grid: use the whole grid
            keep[:] = True
        return self.pixels_to_metres(cc[keep] + 0.5, rr[keep] + 0.5)


def from_occupancy(data: np.ndarray | bytes | list, width: int, height: int,
                   resolution_m: float, origin: tuple[float, float, float],
                   source: str = 'map', free_thresh: int = 25) -> GridMap:
    """
    Build a map from nav_msgs/OccupancyGrid fields: row-major ``data`` from the origin cell.

    The grid's row 0 is the bottom (at the origin); the image's row 0 is the top, hence the
    vertical flip. Values must be -1 (unknown) or 0..100.
    """
    if width <= 0 or height <= 0:
        raise MapError(f'{source}: grid of {width} x {height} cells is empty')
    values = np.frombuffer(data, dtype=np.int8) if isinstance(data, (bytes, bytearray)) \
        else np.asarray(data)
    if values.size != width * height:
        raise MapError(f'{source}: data has {values.size} cells, width x height is '
                       f'{width} x {height} = {width * height}')
    values = values.astype(np.int16, copy=False).reshape(height, width)
    bad = (values < -1) | (values > 100)
    if bad.any():
        raise MapError(f'{source}: {int(bad.sum())} cells outside -1..100 (e.g. '
                       f'{int(values[bad][0])})')
    image = occupancy_grey(values[::-1])
    rgb = np.repeat(image[..., None], 3, axis=2)
    free = (values[::-1] >= 0) & (values[::-1] <= free_thresh)
    return GridMap(rgb, float(resolution_m), tuple(float(v) for v in origin), free, source)


def from_image(image: np.ndarray, resolution_m: float,
               origin: tuple[float, float, float] = (0.0, 0.0, 0.0),
               source: str = 'map_image') -> GridMap:
    """
    Build a map from an RGB, RGBA or grey image (row 0 at the top) with its resolution.

    Free space is the floor plan's floor: the opaque pixels of an RGBA plan, the pixels of an
    RGB plan that are not its white background (a WAY plan flattened on white); a grey image
    says nothing about it.
    """
    a = np.asarray(image)
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] in (3, 4))):
        raise MapError(f'{source}: expected a grey, RGB or RGBA image, got shape {a.shape}')
    free = None
    if a.ndim == 3:
        free = a[..., 3] > 0 if a.shape[2] == 4 else (a[..., :3] != 255).any(-1)
        if not free.any():
            free = None                          # a blank plan: no floor to restrict to
    return GridMap(map_to_rgb(a.astype(np.uint8, copy=False)), float(resolution_m),
                   tuple(float(v) for v in origin), free, source)


def load_map_file(path: Path | str, resolution_m: float | None = None) -> GridMap:
    """
    Load a map_server YAML (with its PGM/PNG), or an image with ``resolution_m``.

    map_server semantics: with ``negate: 0`` dark is occupied; a cell is free when
    (255 - value) / 255 < free_thresh. A WAY floor plan (RGBA PNG) loads as an image.
    """
    from PIL import Image, UnidentifiedImageError

    path = Path(path)
    if not path.is_file():
        raise MapError(f'{path}: map file not found')
    if path.suffix.lower() in ('.yaml', '.yml'):
        import yaml

        try:
            meta = yaml.safe_load(path.read_text(encoding='utf-8'))
        except yaml.YAMLError as e:
            raise MapError(f'{path}: malformed YAML ({e})') from None
        if not isinstance(meta, dict) or 'image' not in meta or 'resolution' not in meta:
            raise MapError(f'{path}: a map_server YAML needs image and resolution')
        image_path = (path.parent / str(meta['image'])).resolve()
        origin = tuple(float(v) for v in (meta.get('origin') or [0, 0, 0])[:3])
        try:
            with Image.open(image_path) as im:
                grey = np.asarray(im.convert('L'))
        except (FileNotFoundError, UnidentifiedImageError, OSError) as e:
            raise MapError(f'{path}: cannot read its image {image_path} ({e})') from None
        if int(meta.get('negate', 0)):
            grey = 255 - grey
        occ = (255 - grey.astype(np.float32)) / 255.0
        free = occ < float(meta.get('free_thresh', 0.196))
        occupied = occ > float(meta.get('occupied_thresh', 0.65))
        shown = np.full(grey.shape, OCC_UNKNOWN_PX, dtype=np.uint8)
        shown[free], shown[occupied] = OCC_FREE_PX, OCC_OCCUPIED_PX
        return GridMap(np.repeat(shown[..., None], 3, axis=2), float(meta['resolution']),
                       origin, free, str(path))
    if resolution_m is None:
        raise MapError(f'{path}: an image map needs --resolution (metres per pixel); a '
                       'map_server YAML carries its own')
    try:
        with Image.open(path) as im:
            array = np.asarray(im.convert('RGBA') if im.mode in ('RGBA', 'LA', 'P')
                               else im.convert('RGB'))
    except (UnidentifiedImageError, OSError) as e:
        raise MapError(f'{path}: not a readable image ({e})') from None
    return from_image(array, resolution_m, source=str(path))


def _overlay_luts() -> tuple[np.ndarray, np.ndarray]:
    """
    Return the belief ramp's blend as two lookups by belief level.

    The map's share of a pixel (255 = all map) and the colour's contribution, already
    weighted, as an OpenCV colour map: the overlay is then ``rgb * keep / 255 + colour``.
    """
    colours, weights = belief_colour_lut()
    w = weights / 256.0
    return (np.rint(255.0 * (1.0 - w)).astype(np.uint8),
            np.ascontiguousarray(np.rint(colours * w[:, None]).astype(np.uint8)[:, None, :]))


_KEEP, _COLOURS = _overlay_luts()


def belief_levels(heatmap: np.ndarray) -> np.ndarray:
    """Quantise a [0, 1] belief to 256 levels (uint8), saturating outside the range."""
    return cv2.convertScaleAbs(np.asarray(heatmap, dtype=np.float32), alpha=255.0)


def overlay_rgb(rgb: np.ndarray, heatmap: np.ndarray) -> np.ndarray:
    """Blend a [0, 1] belief colour-mapped over an RGB map (opaque where it is high), uint8."""
    level = belief_levels(heatmap)
    keep = cv2.cvtColor(cv2.LUT(level, _KEEP), cv2.COLOR_GRAY2RGB)
    return cv2.add(cv2.multiply(np.ascontiguousarray(rgb), keep, scale=1.0 / 255),
                   cv2.applyColorMap(level, _COLOURS))
