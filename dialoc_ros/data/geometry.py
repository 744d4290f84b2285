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
The map conventions every layer shares: occupancy codes and pixel <-> map-frame metres.

Occupancy renders use the map_server grey codes ``OCC_FREE`` 254, ``OCC_OCCUPIED`` 0 and
``OCC_UNKNOWN`` 205; nav_msgs/OccupancyGrid values are -1 (unknown) and 0..100.
:func:`occupancy_values` and :func:`occupancy_grey` turn one into the other.

A WAY map is an image [row, col] with row 0 at the top; the map frame has its origin at the
image's bottom-left corner, x along the columns and y up the rows. Pixel (x=col, y=row) of a map
``height_px`` rows high at ``px_per_m`` pixels per metre sits at ``x = col / px_per_m``,
``y = (height_px - row) / px_per_m`` (the same geometry for ``/map`` and ``/map_image``).
No torch, no rclpy.
"""

from __future__ import annotations

import numpy as np

OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN = 254, 0, 205


def occupancy_values(grey: np.ndarray) -> np.ndarray:
    """Map a map_server grey render (254 free, 0 occupied, 205 unknown) to int8 -1..100."""
    grey = np.asarray(grey)
    values = np.round((OCC_FREE - grey.astype(np.float32)) / 2.54).clip(0, 100).astype(np.int8)
    values[grey == OCC_UNKNOWN] = -1
    return values


def occupancy_grey(values: np.ndarray) -> np.ndarray:
    """Render occupancy values (-1 unknown, 0..100) as map_server grey uint8, the inverse."""
    v = np.asarray(values).astype(np.int16)
    return np.where(v < 0, OCC_UNKNOWN, np.round(OCC_FREE - v * 2.54)).astype(np.uint8)


def pixels_to_map_m(pixels_xy: np.ndarray, height_px: int, px_per_m: float) -> np.ndarray:
    """Map pixel positions [N, 2] as (x=col, y=row) to map-frame metres [N, 2] (x, y)."""
    p = np.asarray(pixels_xy, dtype=np.float64).reshape(-1, 2)
    return np.stack([p[:, 0] / px_per_m, (height_px - p[:, 1]) / px_per_m], -1)


def map_m_to_pixels(xy_m: np.ndarray, height_px: int, px_per_m: float) -> np.ndarray:
    """Map map-frame metres [N, 2] (x, y) to pixel positions [N, 2] as (x=col, y=row)."""
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    return np.stack([xy[:, 0] * px_per_m, height_px - xy[:, 1] * px_per_m], -1)
