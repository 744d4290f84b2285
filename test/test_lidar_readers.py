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

"""Tests of lidar maps told apart and read with the readers a model learnt on lidar maps."""

from dataclasses import replace
from pathlib import Path
import subprocess
import sys

from dialoc_ros.data.geometry import OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN
from dialoc_ros.data.rooms import is_lidar_map
from dialoc_ros.data.synth.generate import make_synth_building
from dialoc_ros.data.synth.render import render_floorplan, render_occupancy
from dialoc_ros.data.synth.slam import render_slam
from dialoc_ros.data.synth.styles import render_style
from dialoc_ros.data.way import map_to_rgb
from dialoc_ros.model import checkpoint
from dialoc_ros.model.config import preset
from dialoc_ros.model.factory import build_model
from dialoc_ros.model.room_reader import model_room_input, OBJECT_KINDS, readers_of, room_input
import numpy as np
import pytest
import torch

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope='module')
def renders():
    """Return a building's scale and its floor drawn as a lidar sees it and as plans draw it."""
    sb = make_synth_building(1, 0, 0.0, set())
    b, floor, graph = sb.building, sb.building.floors[0], sb.scene.graph
    return b.px_per_m, {
        'slam': map_to_rgb(render_slam(b, floor, graph, seed=3)),
        'occupancy': map_to_rgb(render_occupancy(b, floor)),
        'floorplan': map_to_rgb(render_floorplan(b, floor)),
        'grey': map_to_rgb(render_style('grey', b, floor, graph)),
        'mono': map_to_rgb(render_style('mono', b, floor, graph))}


def test_a_lidar_map_is_told_from_maps_drawn_from_plans(renders):
    """Check the SLAM render and a hand-made scan count as lidar maps, and nothing else does."""
    px_per_m, maps = renders
    assert is_lidar_map(maps['slam'], px_per_m)
    for style in ('occupancy', 'floorplan', 'grey', 'mono'):
        assert not is_lidar_map(maps[style], px_per_m), style
    # A room scanned at 5 cm: walls one cell thick, unknown outside; the same room with walls
    # 0.15 m thick, as a map made from a plan draws them.
    grey = np.full((120, 160), OCC_UNKNOWN, np.uint8)
    grey[10:110, 10:150] = OCC_FREE
    thin = grey.copy()
    thin[10, 10:150] = thin[109, 10:150] = thin[10:110, 10] = thin[10:110, 149] = OCC_OCCUPIED
    thick = grey.copy()
    thick[10:13, 10:150] = thick[107:110, 10:150] = OCC_OCCUPIED
    thick[10:110, 10:13] = thick[10:110, 147:150] = OCC_OCCUPIED
    assert is_lidar_map(map_to_rgb(thin), 20.0)
    assert not is_lidar_map(map_to_rgb(thick), 20.0)
    assert not is_lidar_map(map_to_rgb(grey), 20.0), 'no occupied cell: nothing to tell'


def test_the_thick_pixels_are_counted_as_the_opening_does():
    """Check the sparse count of pixels in a fitting square equals the opening's, edges too."""
    from dialoc_ros.data.rooms import _in_squares, _opened

    rng = np.random.default_rng(4)
    for _ in range(100):
        mask = rng.random((int(rng.integers(3, 40)), int(rng.integers(3, 40)))) < \
            rng.uniform(0.3, 0.95)
        size = int(rng.integers(1, 7))
        rows, cols = np.nonzero(mask)
        assert _in_squares(mask, rows, cols, size) == int(_opened(mask, size).sum())


def _models():
    config = preset('test')
    base = replace(config.model, room_facts=True, room_types=True, room_objects=True)
    torch.manual_seed(0)
    plain = build_model(base).eval()
    torch.manual_seed(1)
    lidar = build_model(replace(base, lidar_readers=True)).eval()
    return config, base, plain, lidar


def test_lidar_readers_read_lidar_maps_only(renders):
    """Check a model with lidar readers reads a lidar map with them and any other map as before."""
    px_per_m, maps = renders
    config, base, plain, lidar = _models()
    with pytest.raises(ValueError, match='model.lidar_readers=true needs model.room_types'):
        replace(config.model, lidar_readers=True)
    with pytest.raises(ValueError, match='need model.lidar_readers=true'):
        replace(base, lidar_room_reader='reader.pt')
    assert readers_of(plain, maps['slam'], px_per_m)['reader'] is plain.room_reader
    picked = readers_of(lidar, maps['slam'], px_per_m)
    assert picked == {'reader': lidar.lidar_room_reader,
                      'object_reader': lidar.lidar_object_reader}
    assert readers_of(lidar, maps['occupancy'], px_per_m)['reader'] is lidar.room_reader
    assert readers_of(lidar)['reader'] is lidar.room_reader
    cell_hw = lidar.config.cell_hw
    with torch.no_grad():
        for style, readers in (('slam', picked), ('occupancy', readers_of(lidar))):
            want = room_input(maps[style], px_per_m, cell_hw, **readers)
            assert torch.equal(model_room_input(lidar, maps[style], px_per_m), want), style
        other = room_input(maps['slam'], px_per_m, cell_hw, **readers_of(lidar))
        assert not torch.equal(model_room_input(lidar, maps['slam'], px_per_m), other)


def test_a_checkpoint_takes_lidar_readers_and_keeps_everything_else(tmp_path, renders):
    """Check scripts/add_lidar_readers.py: the readers' weights in, every other weight kept."""
    px_per_m, maps = renders
    config, base, plain, lidar = _models()
    source = tmp_path / 'plain.pt'
    checkpoint.save(source, plain, replace(config, model=base))
    files = []
    for name, reader in (('type', lidar.lidar_room_reader),
                         ('objects', lidar.lidar_object_reader)):
        files.append(tmp_path / f'{name}.pt')
        torch.save(reader.state_dict(), files[-1])
    out = tmp_path / 'lidar.pt'
    script = ROOT / 'scripts' / 'add_lidar_readers.py'
    run = subprocess.run([sys.executable, str(script), str(source), *map(str, files), str(out)],
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    model, saved, _ = checkpoint.load(out)
    assert saved.model.lidar_readers and saved.model.lidar_room_reader == str(files[0])
    state, before = model.state_dict(), plain.state_dict()
    assert set(state) - set(before) == {k for k in state if k.startswith('lidar_')} != set()
    assert all(torch.equal(state[k], v) for k, v in before.items())
    assert all(torch.equal(state[k], v) for k, v in lidar.state_dict().items()
               if k.startswith('lidar_'))
    assert model.lidar_object_reader.head.out_features == len(OBJECT_KINDS)
    with torch.no_grad():
        rgb = maps['occupancy']
        assert torch.equal(model_room_input(model, rgb, px_per_m),
                           model_room_input(plain, rgb, px_per_m))
    again = subprocess.run([sys.executable, str(script), str(out), *map(str, files),
                            str(tmp_path / 'twice.pt')], capture_output=True, text=True)
    assert again.returncode == 1 and 'has lidar readers already' in again.stderr


def test_the_session_reads_a_lidar_map_with_the_lidar_readers(tmp_path, renders):
    """Check the node's session reads an occupancy grid from a lidar with the lidar readers."""
    from dialoc_ros.data.geometry import occupancy_values
    from dialoc_ros.data.rooms import parse_rooms
    from dialoc_ros.localizer.maps import from_occupancy
    from dialoc_ros.localizer.session import LocalizerSession
    from dialoc_ros.model.room_reader import room_type_probabilities

    px_per_m, maps = renders
    config, base, plain, lidar = _models()
    path = tmp_path / 'lidar.pt'
    checkpoint.save(path, lidar, replace(config, model=replace(base, lidar_readers=True)))
    session = LocalizerSession(str(path), top_k=2, waypoint_spacing_m=1.0)
    for style, reader in (('slam', session.model.lidar_room_reader),
                          ('occupancy', session.model.room_reader)):
        grey = maps[style][..., 0]
        grid = from_occupancy(occupancy_values(grey)[::-1].ravel(), grey.shape[1], grey.shape[0],
                              1 / px_per_m, (0.0, 0.0, 0.0))
        session.set_map(grid)
        rooms = parse_rooms(grid.rgb, px_per_m)
        with torch.no_grad():
            want = room_type_probabilities(reader, grid.rgb, rooms, px_per_m)
        assert np.allclose(session.room_reading['types'], want), style
