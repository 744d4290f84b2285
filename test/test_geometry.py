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

"""The conventions with one home: occupancy codes, pixel <-> metres, map styles, the snap rule."""

from dialoc_ros.data import geometry
from dialoc_ros.data.geometry import (
    map_m_to_pixels, OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN, occupancy_grey, occupancy_values,
    pixels_to_map_m)
import numpy as np
import pytest


def test_occupancy_codes_round_trip():
    """Check grey 254/0/205 give 0/100/-1, and every value -1..100 survives grey and back."""
    grey = np.array([[OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN]], np.uint8)
    assert occupancy_values(grey).tolist() == [[0, 100, -1]]
    values = np.arange(-1, 101, dtype=np.int8)
    assert np.array_equal(occupancy_values(occupancy_grey(values)), values)
    assert occupancy_grey(np.array([-1, 0, 100])).tolist() == [OCC_UNKNOWN, OCC_FREE, OCC_OCCUPIED]


def test_pixel_metre_geometry():
    """Check x = col / px_per_m, y = (H - row) / px_per_m, and the inverse."""
    xy = pixels_to_map_m(np.array([[0, 700], [1200, 0], [30, 200]]), 700, 20.0)
    assert xy.tolist() == [[0.0, 0.0], [60.0, 35.0], [1.5, 25.0]]
    px = np.random.default_rng(0).uniform(0, 700, size=(40, 2))
    assert np.allclose(map_m_to_pixels(pixels_to_map_m(px, 700, 17.3), 700, 17.3), px)


def test_every_layer_uses_the_one_home():
    """Check the render, the localizer maps and the bags take their codes from the data layer."""
    from dialoc_ros.data.synth import render
    from dialoc_ros.localizer import maps
    from dialoc_ros.ros import bags

    assert (render.OCC_FREE, render.OCC_OCCUPIED, render.OCC_UNKNOWN) == (
        geometry.OCC_FREE, geometry.OCC_OCCUPIED, geometry.OCC_UNKNOWN)
    assert (maps.OCC_FREE_PX, maps.OCC_UNKNOWN_PX) == (OCC_FREE, OCC_UNKNOWN)
    assert bags.occupancy_values is occupancy_values
    grid = maps.GridMap(np.zeros((700, 1200, 3), np.uint8), 1 / 20.0)
    px = np.array([[30.0, 200.0], [0.5, 699.5]])
    assert np.allclose(grid.pixels_to_metres(px[:, 0], px[:, 1]), pixels_to_map_m(px, 700, 20))


def test_map_styles_have_one_home():
    """Check the map styles of the reader, the model, the config and the bags agree."""
    from dialoc_ros.data.way import MAP_STYLES
    from dialoc_ros.model import data
    from dialoc_ros.model.config import TrainConfig
    from dialoc_ros.ros import bags

    assert data.MAP_STYLES is MAP_STYLES
    assert bags.MAP_STYLES == MAP_STYLES + ('both',)
    for style in MAP_STYLES + ('mixed',):
        assert TrainConfig(map_style=style).map_style == style
    with pytest.raises(ValueError, match='train.map_style'):
        TrainConfig(map_style='both')


def test_argmax_snap_agrees_between_numpy_and_torch(tiny_synth):
    """Check scoring.snap_heatmap (numpy) and evaluate.snap_batch (torch) snap alike."""
    import torch

    from dialoc_ros.data.scoring import snap_heatmap
    from dialoc_ros.data.way import WayDataset
    from dialoc_ros.model.evaluate import snap_batch

    dataset = WayDataset(tiny_synth)
    episodes = dataset.episodes('valSeen')[:4]
    rng = np.random.default_rng(5)
    heat = rng.random((len(episodes), 3, 16, 16)) ** 4        # peaked, as a softmax is
    heat[0, 0] = 0.0
    heat[0, 0, 0, 0] = 1.0                                    # a corner peak: a tied block
    floors = [[e.final.floor] * 3 for e in episodes]
    torch_vps = snap_batch(torch.from_numpy(heat).float(), episodes, floors, dataset)
    for i, e in enumerate(episodes):
        nodes = dataset.scan_nodes(e.scan)
        numpy_vps = [snap_heatmap(nodes, e.final.floor, heat[i, k]) for k in range(3)]
        assert numpy_vps == torch_vps[i], e.episode_id
