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

"""Tests of the map styles: the registry, each render, the slam map, the command line."""

import json
from pathlib import Path
import shutil

from dialoc_ros.cli import main
from dialoc_ros.data.geometry import OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN
from dialoc_ros.data.synth.generate import make_synth_building
from dialoc_ros.data.synth.render import render_floorplan, render_occupancy
from dialoc_ros.data.synth.slam import render_slam, SlamConfig
from dialoc_ros.data.synth.styles import render_style
from dialoc_ros.data.way import (
    DEFAULT_MAP_STYLES, MAP_STYLE_TABLE, MAP_STYLES, style_mix, WayDataset)
import numpy as np
import pytest
from scipy import ndimage

QUIET = SlamConfig(skip_room_p=0.0, speckle_p=0.0)     # every room entered, no speckle


@pytest.fixture(scope='module')
def building():
    """Make the first building of seed 1 with its graph, as the generator does."""
    return make_synth_building(1, 0, 0.0, set())


def _pixels(b, rect):
    s = b.building.px_per_m
    return slice(int(np.ceil(rect.y0 * s)), int(rect.y1 * s)), \
        slice(int(np.ceil(rect.x0 * s)), int(rect.x1 * s))


def _items(b, *kinds):
    return [(room, i) for f in b.building.floors for room in f.rooms for i in room.items
            if i.kind in kinds]


def test_registry_kinds_and_mixtures():
    """Check each style has a kind and a folder of its own, and the mixtures parse."""
    assert MAP_STYLES[:2] == DEFAULT_MAP_STYLES == ('floorplan', 'occupancy')
    assert {s.kind for s in MAP_STYLE_TABLE.values()} == {'floorplan', 'occupancy'}
    assert len({s.folder for s in MAP_STYLE_TABLE.values()}) == len(MAP_STYLES)
    assert MAP_STYLE_TABLE['slam'].kind == 'occupancy'
    assert style_mix('mixed') == ('floorplan', 'occupancy')
    assert style_mix('mixed:floorplan,slam,grey') == ('floorplan', 'slam', 'grey')
    assert style_mix('slam') == ('slam',)
    with pytest.raises(ValueError, match="'paper'"):
        style_mix('mixed:floorplan,paper')
    from dialoc_ros.model.config import TrainConfig

    assert TrainConfig(map_style='mixed:slam,mono').map_style == 'mixed:slam,mono'
    with pytest.raises(ValueError, match='train.map_style'):
        TrainConfig(map_style='mixed:slam,both')


def test_every_style_renders_deterministically(building):
    """Check each style's render: its kind's shape, the same twice, the defaults unchanged."""
    b, floor, graph = building.building, building.building.floors[0], building.scene.graph
    renders = {}
    for style in MAP_STYLES:
        a = render_style(style, b, floor, graph)
        assert np.array_equal(a, render_style(style, b, floor, graph)), style
        kind = MAP_STYLE_TABLE[style].kind
        assert a.shape == ((700, 1200, 4) if kind == 'floorplan' else (700, 1200)), style
        renders[style] = a
    assert np.array_equal(renders['floorplan'], render_floorplan(b, floor))
    assert np.array_equal(renders['occupancy'], render_occupancy(b, floor))
    grey = renders['grey']
    assert (grey[..., 0] == grey[..., 1]).all() and (grey[..., 1] == grey[..., 2]).all()
    assert set(np.unique(renders['mono'][..., :3])) == {0} and \
        set(np.unique(renders['mono'][..., 3])) == {0, 255}
    for style in ('outline', 'boxes', 'labelled', 'grey', 'mono'):
        assert not np.array_equal(renders[style][..., :3], renders['floorplan'][..., :3]), style
    # Outline-only: no room fills, so a room's centre is as transparent as the outside.
    room = floor.rooms[0].rect
    s = b.px_per_m
    assert renders['floorplan'][int(room.y0 * s) + 4, int(room.x0 * s) + 4, 3] == 255
    assert renders['outline'][int(room.y0 * s) + 4, int(room.x0 * s) + 4, 3] == 0
    assert set(np.unique(renders['slam'])) <= {OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN}


def test_slam_leaves_unseen_space_unknown(building):
    """Check no cell is known beyond the lidar's reach from the walk; the outside is unknown."""
    from dialoc_ros.data.synth.slam import exploration_walk, scan_raster, walk_poses_m

    b, floor, graph = building.building, building.building.floors[0], building.scene.graph
    cfg = SlamConfig(max_range_m=3.0, missing_ray_m=2.0, skip_room_p=0.5)
    slam = render_slam(b, floor, graph, seed=5, cfg=cfg)
    # The walk render_slam took: the same draws in the same order.
    rng = np.random.default_rng([5, floor.level, 0x51A])
    scan_raster(rng, b, floor, cfg)
    walk, skipped = exploration_walk(rng, floor, graph, cfg.skip_room_p)
    assert skipped, 'this seed skips a room'
    s = b.px_per_m
    stood = np.zeros(slam.shape, bool)
    for x, y in walk_poses_m(graph, walk, cfg.pose_step_m):
        stood[int(y * s), int(x * s)] = True
    far = ndimage.distance_transform_edt(~stood) > (cfg.max_range_m + 0.3) * s
    assert far.any()
    assert (slam[far] == OCC_UNKNOWN).all()
    assert slam[0, 0] == slam[-1, -1] == OCC_UNKNOWN
    assert (slam == OCC_FREE).mean() > 0.1 and (slam == OCC_UNKNOWN).mean() > 0.2


def test_slam_sees_legs_not_rugs(building):
    """Check a rug is free, and a table shows as small leg blobs with free space beneath."""
    b, graph = building.building, building.scene.graph
    maps = {f.level: render_slam(b, f, graph, seed=3, cfg=QUIET) for f in b.floors}
    clean = {f.level: render_occupancy(b, f) for f in b.floors}
    level_of = {id(r): f.level for f in b.floors for r in f.rooms}
    rugs = _items(building, 'rug', 'exercise mat')
    tables = _items(building, 'dining table', 'kitchen table', 'desk')
    assert rugs and tables, 'the building has a rug and a table'
    for room, rug in rugs:
        cells = maps[level_of[id(room)]][_pixels(building, rug.rect.grow(-0.1))]
        assert (cells == OCC_FREE).mean() > 0.9 and (cells == OCC_OCCUPIED).mean() < 0.02
    for room, table in tables:
        region = _pixels(building, table.rect)
        assert (clean[level_of[id(room)]][region] == OCC_OCCUPIED).all()   # the footprint
        cells = maps[level_of[id(room)]][region]
        blobs, n = ndimage.label(cells == OCC_OCCUPIED)
        sizes = np.bincount(blobs.ravel())[1:]
        assert n >= 2, table.kind
        assert sizes.max() <= (0.2 * b.px_per_m) ** 2, table.kind      # legs, not a top
        c = table.rect.center
        assert maps[level_of[id(room)]][int(c[1] * b.px_per_m), int(c[0] * b.px_per_m)] \
            == OCC_FREE, 'the beams pass beneath the table'


def test_slam_waypoints_are_not_occupied(building):
    """Check every waypoint of every floor lies on a free or unknown cell of the slam map."""
    b, graph = building.building, building.scene.graph
    s = b.px_per_m
    for floor in b.floors:
        slam = render_style('slam', b, floor, graph)
        for n in graph.nodes:
            if n.floor == floor.level:
                assert slam[int(round(n.xy[1] * s)), int(round(n.xy[0] * s))] != OCC_OCCUPIED


def test_cli_round_trip_of_styles(tiny_synth, tiny_checkpoint, tmp_path, capsys):
    """Check `synth --only-maps` adds styles to a root, and eval and bag convert read them."""
    root = tmp_path / 'tiny'
    shutil.copytree(tiny_synth, root)
    assert main(['synth', '--out', str(root), '--only-maps', '--map-styles', 'slam,mono',
                 '--quiet']) == 0
    assert 'slam, mono written' in capsys.readouterr().out
    dataset = WayDataset(root)
    scan = json.loads((root / 'summary.json').read_text())['buildings']['train'][0]
    floor = dataset.floors(scan)[0]
    sb = make_synth_building(1, 0, 0.5, set())
    assert sb.building.scan == scan
    level = next(f for f in sb.building.floors if f.level == floor)
    assert np.array_equal(dataset.load_map(scan, floor, 'slam'),
                          render_style('slam', sb.building, level, sb.scene.graph))
    assert dataset.load_map(scan, floor, 'mono').shape == (700, 1200, 4)
    assert (root / 'occupancy_slam' / f'floor_{floor}' / f'{scan}_{floor}.yaml').is_file()
    assert not (root / 'floorplans_grey').exists()
    from dialoc_ros.localizer.terminal import load_any_map

    grid, waypoints = load_any_map(dataset.map_path(scan, floor, 'slam'), None)
    assert waypoints is not None
    assert len(waypoints) == len(dataset.scan_nodes(scan).on_floor(floor))
    assert main(['eval', '--checkpoint', str(tiny_checkpoint), '--data', str(root),
                 '--split', 'valUnseen', '--map-style', 'slam', '--limit', '2',
                 '--out', str(tmp_path / 'eval'), '--quiet']) == 0
    assert main(['bag', 'convert', '--data', str(root), '--split', 'valUnseen', '--limit', '1',
                 '--map-style', 'slam', '--out', str(tmp_path / 'bags'), '--quiet']) == 0
    from dialoc_ros.ros.bags import read_bag

    bag = next((tmp_path / 'bags').iterdir())
    topics = {topic for topic, *_ in read_bag(bag)}
    assert '/map' in topics and '/map_image' not in topics


def test_cli_refuses_bad_styles_and_roots(tmp_path, capsys):
    """Check a bad style name and a root without a summary give one line naming them, exit 2."""
    assert main(['synth', '--out', str(tmp_path / 'x'), '--map-styles', 'floorplan,sketch',
                 '--quiet']) == 2
    err = capsys.readouterr().err
    assert '--map-styles' in err and "'sketch'" in err and len(err.strip().splitlines()) == 1
    (tmp_path / 'empty').mkdir()
    assert main(['synth', '--out', str(tmp_path / 'empty'), '--only-maps', '--map-styles',
                 'slam', '--quiet']) == 2
    err = capsys.readouterr().err
    assert str(Path(tmp_path / 'empty' / 'summary.json')) in err
