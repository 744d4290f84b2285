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
Conversions between ROS messages and the localizer's arrays. Message types only, no node.

Frames and conventions: nav_msgs/OccupancyGrid is row-major from cell (0, 0) at
``info.origin`` (the bottom-left corner), image row 0 is the top, so grids flip vertically on
the way in and on the way out. Image data is read with numpy straight from the message buffer
(respecting ``step``); no Python loops over pixels.
"""

from __future__ import annotations

import array
import math
import struct
from typing import Sequence

import cv2
from dialoc_ros.localizer.maps import (
    from_image, from_occupancy, GridMap, MapError, overlay_rgb)
from geometry_msgs.msg import Pose, PoseArray, PoseStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid
import numpy as np
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image
from std_msgs.msg import Header

IMAGE_CHANNELS = {'rgb8': 3, 'bgr8': 3, 'rgba8': 4, 'bgra8': 4, 'mono8': 1}
YAW_VARIANCE = math.pi ** 2 / 3.0        # a heading uniform on [-pi, pi): none is estimated
_CDR_LE = b'\x00\x01'                    # the encapsulation of little-endian plain CDR
_BELIEF_LUT = np.minimum(np.arange(256), 98).astype(np.uint8)
_BELIEF_LUT[1] = 0


def yaw_of(q) -> float:
    """Yaw (rad) of a geometry_msgs/Quaternion."""
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


def grid_from_occupancy(msg: OccupancyGrid, source: str = 'map') -> GridMap:
    """Turn an OccupancyGrid into a :class:`GridMap` (validated: size, values, resolution)."""
    info = msg.info
    data = msg.data
    # rclpy holds int8[] as array.array('b'): read its buffer; lists (hand-made) as they are.
    if isinstance(data, (array.array, bytes, bytearray, memoryview)):
        raw = np.frombuffer(data, dtype=np.int8)
    else:
        raw = np.asarray(data, dtype=np.int16)
    origin = (info.origin.position.x, info.origin.position.y, yaw_of(info.origin.orientation))
    return from_occupancy(raw, int(info.width), int(info.height), float(info.resolution),
                          origin, source=source)


def image_to_array(msg: Image, source: str = 'map_image') -> np.ndarray:
    """Decode an Image message to [rows, cols] (mono8) or [rows, cols, 3|4] RGB(A) uint8."""
    encoding = msg.encoding.lower()
    if encoding not in IMAGE_CHANNELS:
        raise MapError(f'{source}: unsupported encoding {msg.encoding!r} (expected one of '
                       f'{", ".join(IMAGE_CHANNELS)})')
    channels = IMAGE_CHANNELS[encoding]
    rows, cols, step = int(msg.height), int(msg.width), int(msg.step)
    if rows <= 0 or cols <= 0:
        raise MapError(f'{source}: image of {cols} x {rows} pixels is empty')
    if step < cols * channels:
        raise MapError(f'{source}: step {step} is smaller than width x channels '
                       f'({cols} x {channels})')
    buffer = np.frombuffer(msg.data, dtype=np.uint8)
    if buffer.size < step * rows:
        raise MapError(f'{source}: data has {buffer.size} bytes, step x height is '
                       f'{step} x {rows} = {step * rows}')
    array = buffer[:step * rows].reshape(rows, step)[:, :cols * channels]
    array = array.reshape(rows, cols, channels) if channels > 1 else array.reshape(rows, cols)
    if encoding in ('bgr8', 'bgra8'):
        array = array[..., [2, 1, 0] + ([3] if channels == 4 else [])]
    return array


def grid_from_image(msg: Image, resolution_m: float, origin: Sequence[float],
                    source: str = 'map_image') -> GridMap:
    """Turn a floor-plan Image with its resolution and origin into a :class:`GridMap`."""
    if len(origin) != 3:
        raise MapError(f'{source}: map_image.origin must be [x, y, yaw], got {list(origin)}')
    return from_image(image_to_array(msg, source), resolution_m,
                      tuple(float(v) for v in origin), source)


def waypoints_from_pose_array(msg: PoseArray) -> np.ndarray:
    """Positions [N, 2] (map frame, metres) of a PoseArray."""
    return np.array([[p.position.x, p.position.y] for p in msg.poses],
                    dtype=np.float64).reshape(-1, 2)


def _pose(x: float, y: float) -> Pose:
    p = Pose()
    p.position.x, p.position.y = float(x), float(y)
    p.orientation.w = 1.0
    return p


def pose_stamped(header: Header, xy: Sequence[float]) -> PoseStamped:
    """Make a PoseStamped at ``xy`` with identity orientation (no heading is estimated)."""
    return PoseStamped(header=header, pose=_pose(*xy))


def pose_with_covariance(header: Header, xy: Sequence[float], cov_xy: np.ndarray
                         ) -> PoseWithCovarianceStamped:
    """Make an AMCL-style pose: the x/y block of the 6x6 covariance, a large yaw variance."""
    msg = PoseWithCovarianceStamped(header=header)
    msg.pose.pose = _pose(*xy)
    cov = np.zeros((6, 6))
    cov[:2, :2] = np.nan_to_num(np.asarray(cov_xy, dtype=np.float64), nan=1.0, posinf=1e6)
    cov[5, 5] = YAW_VARIANCE
    msg.pose.covariance = cov.ravel().tolist()
    return msg


def pose_array(header: Header, points: Sequence[Sequence[float]]) -> PoseArray:
    """Make a PoseArray of positions, in order."""
    return PoseArray(header=header, poses=[_pose(p[0], p[1]) for p in points])


def _bytes(a: np.ndarray, typecode: str = 'B') -> array.array:
    """Copy the array's bytes into the array.array a message field holds (no Python loop)."""
    out = array.array(typecode)
    out.frombytes(memoryview(np.ascontiguousarray(a)).cast('B'))
    return out


def message(parts: tuple) -> Image | OccupancyGrid:
    """Fill a message from its parts: (the message, its ``data`` left empty; the data array)."""
    shell, data = parts
    shell.data = _bytes(data, 'b' if isinstance(shell, OccupancyGrid) else 'B')
    return shell


def serialized(parts: tuple) -> bytes | Image | OccupancyGrid:
    """
    Return a message given by its parts as the CDR bytes a publisher sends, or as the message.

    ``data`` is the last field of an Image and of an OccupancyGrid, so the bytes are the
    serialised message with empty data, whose trailing sequence length becomes the array's,
    followed by the array: one copy of a map-sized array, where the message route makes three.
    ``Publisher.publish`` takes either. On a big-endian host this returns the message.
    """
    shell, data = parts
    head = serialize_message(shell)
    if head[:2] != _CDR_LE or head[-4:] != bytes(4):
        return message(parts)
    view = memoryview(np.ascontiguousarray(data)).cast('B')
    return b''.join((head[:-4], struct.pack('<I', view.nbytes), view))


def heatmap_parts(header: Header, heatmap: np.ndarray) -> tuple[Image, np.ndarray]:
    """Return the 32FC1 Image of the belief (peak-normalised floats, row 0 at the top) as parts."""
    h = np.asarray(heatmap, dtype=np.float32)
    return Image(header=header, height=h.shape[0], width=h.shape[1], encoding='32FC1',
                 is_bigendian=0, step=h.shape[1] * 4), h


def heatmap_image(header: Header, heatmap: np.ndarray) -> Image:
    """Make a 32FC1 Image of the belief (peak-normalised floats, row 0 at the top)."""
    return message(heatmap_parts(header, heatmap))


def display_rgb(rgb: np.ndarray, max_side: int) -> np.ndarray:
    """Scale a map image down so that its longest side is at most ``max_side`` px (0: as is)."""
    rows, cols = rgb.shape[:2]
    if max_side <= 0 or max(rows, cols) <= max_side:
        return rgb
    scale = max_side / max(rows, cols)
    size = (max(1, round(cols * scale)), max(1, round(rows * scale)))
    return cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)


def overlay_parts(header: Header, rgb: np.ndarray, heatmap: np.ndarray
                  ) -> tuple[Image, np.ndarray]:
    """Return :func:`overlay_image`'s Image as parts."""
    if heatmap.shape != rgb.shape[:2]:
        heatmap = cv2.resize(np.asarray(heatmap, dtype=np.float32), (rgb.shape[1], rgb.shape[0]),
                             interpolation=cv2.INTER_LINEAR)
    out = overlay_rgb(rgb, heatmap)
    return Image(header=header, height=out.shape[0], width=out.shape[1], encoding='rgb8',
                 is_bigendian=0, step=out.shape[1] * 3), out


def overlay_image(header: Header, rgb: np.ndarray, heatmap: np.ndarray) -> Image:
    """
    Make an rgb8 Image: the map with the belief colour-mapped over it, at ``rgb``'s size.

    A heatmap of another size (the map's pixel grid, ``rgb`` a :func:`display_rgb` of it) is
    resized to ``rgb`` first.
    """
    return message(overlay_parts(header, rgb, heatmap))


def occupancy_parts(header: Header, values: np.ndarray, resolution_m: float,
                    origin: Sequence[float]) -> tuple[OccupancyGrid, np.ndarray]:
    """Return :func:`occupancy_grid`'s message as parts (the data bottom row first)."""
    rows, cols = values.shape
    msg = OccupancyGrid(header=header)
    msg.info.resolution = float(resolution_m)
    msg.info.width, msg.info.height = cols, rows
    msg.info.origin.position.x, msg.info.origin.position.y = float(origin[0]), float(origin[1])
    yaw = float(origin[2])
    msg.info.origin.orientation.z, msg.info.origin.orientation.w = math.sin(yaw / 2), \
        math.cos(yaw / 2)
    return msg, cv2.flip(np.ascontiguousarray(values, dtype=np.int8).view(np.uint8), 0)


def occupancy_grid(header: Header, values: np.ndarray, resolution_m: float,
                   origin: Sequence[float]) -> OccupancyGrid:
    """
    Make an OccupancyGrid of int8 ``values`` [rows, cols] given with row 0 at the top.

    The inverse of :func:`grid_from_occupancy`: the rows flip to the grid's bottom-up order and
    ``origin`` (x, y, yaw) becomes the pose of cell (0, 0).
    """
    return message(occupancy_parts(header, values, resolution_m, origin))


def belief_values(heatmap: np.ndarray, negligible: float = 0.01) -> np.ndarray:
    """Scale a [0, 1] belief to round(1 + 97 h) in 1..98, and 0 where h < ``negligible``."""
    h = np.asarray(heatmap, dtype=np.float32)
    if 1.0 + 97.0 * negligible < 1.5:          # a kept cell may round to 1: mask it directly
        values = np.minimum(cv2.convertScaleAbs(h, alpha=97.0, beta=1.0), 98)
        values[h < negligible] = 0
        return values
    # Cells below ``negligible`` go to 0 first and so come out as 1, which no kept cell does
    # (1 + 97 h >= 1.5): one lookup maps 1 to 0 and caps at 98.
    kept = cv2.threshold(h, float(np.nextafter(np.float32(negligible), np.float32(0))), 0.0,
                         cv2.THRESH_TOZERO)[1]
    return cv2.LUT(cv2.convertScaleAbs(kept, alpha=97.0, beta=1.0), _BELIEF_LUT)


def belief_grid_parts(header: Header, heatmap: np.ndarray, grid: GridMap,
                      negligible: float = 0.01) -> tuple[OccupancyGrid, np.ndarray]:
    """Return :func:`belief_grid`'s message as parts."""
    values = belief_values(heatmap, negligible).view(np.int8)
    return occupancy_parts(header, values, grid.resolution_m, grid.origin)


def belief_grid(header: Header, heatmap: np.ndarray, grid: GridMap,
                negligible: float = 0.01) -> OccupancyGrid:
    """
    Make the belief an OccupancyGrid on the input map's geometry: 1..98, 0 if negligible.

    RViz's "costmap" colour scheme draws it over the map.
    """
    return message(belief_grid_parts(header, heatmap, grid, negligible))


def heatmap_from_belief_grid(msg: OccupancyGrid) -> np.ndarray:
    """Read a :func:`belief_grid` back as a [0, 1] float32 heatmap, row 0 at the top."""
    values = np.frombuffer(bytes(msg.data), np.int8).reshape(msg.info.height, msg.info.width)
    values = values[::-1].astype(np.float32)
    return np.where(values > 0, (values - 1) / 97, 0.0).astype(np.float32)
