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
The synthetic render of every map style of ``dialoc_ros.data.way.MAP_STYLE_TABLE``.

Floor-plan styles are RGBA [700, 1200, 4], occupancy styles L [700, 1200] with map_server codes.
``grey`` is the floor plan's luminance, ``mono`` a black line drawing of the unfilled plan
(walls, door swings and furniture outlines on white), ``outline`` the unfilled plan in colour
with thinner lines, ``boxes`` furniture as plain boxes, ``labelled`` the plan with room names,
``slam`` :mod:`dialoc_ros.data.synth.slam`. Every render is deterministic: the slam seed comes
from the scan's name, itself drawn from the benchmark's seed.
"""

from __future__ import annotations

from typing import Callable
import zlib

from dialoc_ros.data.synth.buildings import Building, Floor
from dialoc_ros.data.synth.graph import NavGraph
from dialoc_ros.data.synth.render import render_floorplan, render_occupancy
from dialoc_ros.data.way import MAP_STYLE_TABLE, MAP_STYLES
import numpy as np

_LUMA = np.array([0.299, 0.587, 0.114], np.float32)


def _grey(building: Building, floor: Floor, graph: NavGraph) -> np.ndarray:
    rgba = render_floorplan(building, floor)
    luma = np.round(rgba[..., :3].astype(np.float32) @ _LUMA).astype(np.uint8)
    return np.dstack([luma, luma, luma, rgba[..., 3]])


def _mono(building: Building, floor: Floor, graph: NavGraph) -> np.ndarray:
    rgba = render_floorplan(building, floor, fills=False)
    ink = (rgba[..., 3] > 0) & (rgba[..., :3].astype(np.float32) @ _LUMA < 250)
    out = np.zeros_like(rgba)
    out[ink] = (0, 0, 0, 255)
    return out


def _slam(building: Building, floor: Floor, graph: NavGraph) -> np.ndarray:
    from dialoc_ros.data.synth.slam import render_slam     # scipy: only when drawn

    return render_slam(building, floor, graph, seed=zlib.crc32(building.scan.encode()))


RENDERS: dict[str, Callable[[Building, Floor, NavGraph], np.ndarray]] = {
    'floorplan': lambda b, f, g: render_floorplan(b, f),
    'occupancy': lambda b, f, g: render_occupancy(b, f),
    'grey': _grey,
    'mono': _mono,
    'outline': lambda b, f, g: render_floorplan(b, f, fills=False, line_scale=0.6),
    'boxes': lambda b, f, g: render_floorplan(b, f, glyphs='boxes'),
    'labelled': lambda b, f, g: render_floorplan(b, f, labels=True),
    'slam': _slam,
}
assert tuple(RENDERS) == MAP_STYLES, 'every map style of the registry has a render'


def render_style(style: str, building: Building, floor: Floor, graph: NavGraph) -> np.ndarray:
    """Render ``floor`` in map style ``style`` (RGBA floor-plan kinds, L occupancy kinds)."""
    if style not in RENDERS:
        raise ValueError(f'map style {style!r}: expected one of {", ".join(MAP_STYLES)}')
    out = RENDERS[style](building, floor, graph)
    assert out.ndim == (3 if MAP_STYLE_TABLE[style].kind == 'floorplan' else 2)
    return out
