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
What a replay writes beside its results: the node's outputs as a bag, and one strip a bag.

The output bag ``OUT/episode_<id>/`` (MCAP, through :func:`dialoc_ros.ros.bags.write_bag`)
holds what the node published, with the node's QoS (latched outputs transient_local). The strip
``OUT/strips/episode_<id>.png`` has one tile per turn: the belief over the map (the node's
overlay, or its belief grid drawn over the map), the ground truth after that turn as a white dot
with a black ring, the node's pose as a black cross, and below it the turn's LE and text, so a
person sees what each answer was given.
"""

from __future__ import annotations

from pathlib import Path
import textwrap
from typing import Sequence

from dialoc_ros.ros.bags import write_bag
from dialoc_ros.ros.lockstep import IMAGE_OUTPUTS, NODE, OUTPUT_TOPICS
from dialoc_ros.ros.replay_results import TurnResult
import numpy as np

TILE_PX = 360
GAP_PX = 6
WRAP_CHARS = 52


def write_outputs(messages: Sequence[tuple[str, int, bytes]], out: Path) -> Path:
    """Write the node's recorded outputs (topic, time ns, CDR) as an MCAP bag at ``out``."""
    topics = {f'{NODE}/{name}': (msgtype, name not in IMAGE_OUTPUTS)
              for name, msgtype in OUTPUT_TOPICS.items()}
    return write_bag(out, topics, messages)


def _frames(messages: Sequence[tuple[str, int, bytes]], map_rgb: np.ndarray
            ) -> list[np.ndarray]:
    """Return the belief over the map after each turn: the overlays, else the belief grids."""
    from rclpy.serialization import deserialize_message

    from dialoc_ros.localizer.maps import overlay_rgb
    from dialoc_ros.ros.conversions import heatmap_from_belief_grid
    from nav_msgs.msg import OccupancyGrid
    from sensor_msgs.msg import Image

    overlays = [raw for topic, _, raw in messages if topic.endswith('/heatmap_overlay')]
    frames = []
    for raw in overlays:
        m = deserialize_message(raw, Image)
        frames.append(np.frombuffer(bytes(m.data), np.uint8).reshape(m.height, m.width, 3))
    if not overlays:
        for topic, _, raw in messages:
            if topic.endswith('/belief_grid'):
                heat = heatmap_from_belief_grid(deserialize_message(raw, OccupancyGrid))
                frames.append(overlay_rgb(map_rgb, heat))
    return frames


def write_strip(messages: Sequence[tuple[str, int, bytes]], path: Path, grid_map,
                truth_xy: Sequence[tuple[float, float]], texts: Sequence[str],
                results: Sequence[TurnResult]) -> Path | None:
    """
    Write the strip of one episode; ``grid_map`` is the :class:`GridMap` the node used.

    ``truth_xy`` (map frame, metres), ``texts`` and ``results`` are per turn, in order.
    Nothing is written when the node published no belief.
    """
    from PIL import Image as PILImage, ImageDraw

    from dialoc_ros.data.figures import figure_font

    frames = _frames(messages, grid_map.rgb)
    if not frames:
        return None
    font = figure_font(13)
    captions = []
    for t in range(len(frames)):
        lines = [f'turn {t + 1}: LE {results[t].geodesic_le_m:.1f} m (dot: truth, x: pose)'
                 if t < len(results) else f'turn {t + 1}']
        for line in (texts[t] if t < len(texts) else '').splitlines():
            lines += textwrap.wrap(line, WRAP_CHARS, subsequent_indent='  ') or ['']
        captions.append(lines)
    scale = TILE_PX / max(frames[0].shape[1], 1)
    tile_h = max(1, int(frames[0].shape[0] * scale))
    text_h = 16 * max(len(c) for c in captions) + 8
    strip = PILImage.new('RGB', (len(frames) * (TILE_PX + GAP_PX), tile_h + text_h),
                         (255, 255, 255))
    draw = ImageDraw.Draw(strip)
    for t, rgb in enumerate(frames):
        x0 = t * (TILE_PX + GAP_PX)
        strip.paste(PILImage.fromarray(rgb).resize((TILE_PX, tile_h)), (x0, 0))
        s = TILE_PX / max(rgb.shape[1], 1)
        if t < len(results):
            px, py = grid_map.metres_to_pixels(np.asarray([results[t].pose_xy]))[0] * s
            draw.line([x0 + px - 6, py - 6, x0 + px + 6, py + 6], fill=(0, 0, 0), width=3)
            draw.line([x0 + px - 6, py + 6, x0 + px + 6, py - 6], fill=(0, 0, 0), width=3)
        if t < len(truth_xy):          # over the cross, so a right answer still shows
            gx, gy = grid_map.metres_to_pixels(np.asarray([truth_xy[t]]))[0] * s
            draw.ellipse([x0 + gx - 6, gy - 6, x0 + gx + 6, gy + 6], fill=(255, 255, 255),
                         outline=(0, 0, 0), width=2)
        for i, line in enumerate(captions[t]):
            draw.text((x0 + 4, tile_h + 4 + 16 * i), line, fill=(20, 20, 20), font=font)
    strip.save(path)
    return path
