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

"""Pictures of the data for a person: a floor plan, its occupancy twin, an episode on the map."""

from __future__ import annotations

import textwrap

from dialoc_ros.data.way import Episode, WayDataset
import numpy as np
from PIL import Image, ImageDraw, ImageFont

PATH_RGB = (220, 30, 120)
START_RGB = (20, 160, 60)
GOAL_RGB = (230, 40, 40)
NODE_RGB = (70, 110, 200)
# The belief's colours from low to high (blue, cyan, yellow, red): the node's overlay, the
# replay strips and the evaluation figures all draw a belief with this ramp.
BELIEF_RAMP_RGB = ((0, 0, 128), (0, 160, 255), (255, 230, 0), (220, 0, 0))


def belief_colour_lut() -> tuple[np.ndarray, np.ndarray]:
    """Colours [256, 3] of the belief ramp and blend weights (of 256) for 256 belief levels."""
    v = np.linspace(0.0, 1.0, 256)[:, None]
    stops = np.array(BELIEF_RAMP_RGB, np.float64)
    pos = v * (len(stops) - 1)
    lo = np.floor(pos).astype(int).clip(0, len(stops) - 2)[:, 0]
    frac = pos - lo[:, None]
    colours = (stops[lo] * (1 - frac) + stops[lo + 1] * frac).round().astype(np.uint16)
    weights = np.round(np.sqrt(v[:, 0]) * 0.75 * 256).astype(np.uint16)
    return colours, weights


def belief_colormap():
    """Return the belief ramp as a matplotlib colormap (for figures drawn with matplotlib)."""
    from matplotlib.colors import ListedColormap

    return ListedColormap(belief_colour_lut()[0] / 255.0, name='dialoc_belief')


def figure_font(size: int) -> ImageFont.ImageFont:
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one fixed-size default font
        return ImageFont.load_default()


def episode_figure(dataset: WayDataset, episode: Episode, scale: float = 0.5,
                   dialog: bool = True) -> Image.Image:
    """
    Draw one episode: floor plan with the observer's path, occupancy twin, dialog.

    The floor plan carries the waypoints and the path, beside it the occupancy-style twin of the
    same floor, below both the dialog turn by turn.

    The path is drawn from detailedNavPath: a green dot at the start, a red dot at the final
    location, and a number at the observer's location after each turn. With ``dialog`` False
    the turns' text is left out (the caption line stays).
    """
    if episode.final is None:
        raise ValueError(f'episode {episode.episode_id} has no ground truth to draw')
    floor = episode.final.floor
    plan = Image.fromarray(dataset.load_map(episode.scan, floor, 'floorplan'))
    canvas = Image.new('RGB', plan.size, (255, 255, 255))
    canvas.paste(plan, mask=plan.getchannel('A'))
    draw = ImageDraw.Draw(canvas)
    nodes = dataset.scan_nodes(episode.scan)
    for x, y in nodes.pixels_xy[nodes.on_floor(floor)]:
        draw.ellipse([x - 3, y - 3, x + 3, y + 3], fill=NODE_RGB)
    steps = [s for turn in episode.detailed_nav_path for s in turn if s.floor == floor]
    points = [s.pixel_xy for s in steps]
    if len(points) > 1:
        draw.line([tuple(p) for p in points], fill=PATH_RGB, width=5)
    if points:
        x, y = points[0]
        draw.ellipse([x - 9, y - 9, x + 9, y + 9], fill=START_RGB)
    x, y = episode.final.pixel_xy
    draw.ellipse([x - 9, y - 9, x + 9, y + 9], fill=GOAL_RGB)
    font = figure_font(20)
    for t in range(episode.num_turns):   # labels beside the dots, so none hides another
        x, y = episode.turn_location(t).pixel_xy
        x, y = x + 16 + 22 * (t % 2), y - 16
        draw.ellipse([x - 12, y - 12, x + 12, y + 12], fill=(255, 255, 255), outline=PATH_RGB,
                     width=3)
        draw.text((x, y), str(t + 1), fill=PATH_RGB, font=font, anchor='mm')
    occupancy = Image.fromarray(dataset.load_map(episode.scan, floor, 'occupancy')).convert('RGB')

    w, h = plan.size
    sw, sh = int(w * scale), int(h * scale)
    text_font = figure_font(15)
    lines = [f'episode {episode.episode_id}, scan {episode.scan}, floor {floor}: green = start, '
             'numbers = location after each turn, red = final']
    for t, (locator, observer) in enumerate(episode.turns if dialog else ()):
        lines += textwrap.wrap(f'{t + 1}. Locator: {locator}', 110)
        lines += textwrap.wrap(f'   Observer: {observer}', 110, subsequent_indent='      ')
    if dialog and len(episode.dialog) % 2:
        lines += textwrap.wrap(f'   Locator: {episode.dialog[-1]}', 110)
    text_h = 20 * len(lines) + 20
    out = Image.new('RGB', (2 * sw + 30, sh + text_h + 30), (255, 255, 255))
    out.paste(canvas.resize((sw, sh), Image.Resampling.LANCZOS), (10, 10))
    out.paste(occupancy.resize((sw, sh), Image.Resampling.LANCZOS), (sw + 20, 10))
    d = ImageDraw.Draw(out)
    for i, line in enumerate(lines):
        d.text((12, sh + 24 + 20 * i), line, fill=(20, 20, 20), font=text_font)
    return out
