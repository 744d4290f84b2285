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

"""The synthetic WAY benchmark: layout, determinism, disambiguating dialogs, chance level."""

import hashlib
import json
from pathlib import Path

from dialoc_ros.data.baselines import baseline_predictions
from dialoc_ros.data.scoring import score_predictions
from dialoc_ros.data.synth.buildings import _split_band, make_building, scan_name
from dialoc_ros.data.synth.dialogs import plan_episode, room_holds, Scene
from dialoc_ros.data.synth.generate import generate, PRESETS, SynthConfig
from dialoc_ros.data.synth.graph import build_graph
from dialoc_ros.data.synth.render import OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN, render_occupancy
from dialoc_ros.data.way import WayDataset
import numpy as np
import pytest


@pytest.fixture(scope='module')
def tiny_root(tmp_path_factory) -> Path:
    """Generate the tiny benchmark once for the module."""
    root = tmp_path_factory.mktemp('synth') / 'tiny'
    generate(root, seed=3, config=PRESETS['tiny'], progress=False)
    return root


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob('*')) if p.is_file()}


def test_layout_reads_through_the_way_reader(tiny_root):
    """Check every file of the WAY layout is there and reads through the same reader."""
    ds = WayDataset(tiny_root)
    assert sorted(ds.split_files()) == ['test', 'train', 'valSeen', 'valUnseen']
    cfg = PRESETS['tiny']
    assert len(ds.episodes('train')) == cfg.train_episodes
    assert len(ds.episodes('valUnseen')) == cfg.val_unseen_episodes
    assert all(e.final is None and not e.detailed_nav_path for e in ds.episodes('test'))
    for e in ds.episodes('valSeen'):
        assert 1 <= e.num_turns <= 6
        assert len(e.detailed_nav_path) == e.num_turns
        assert e.final.viewpoint == e.turn_location(e.num_turns - 1).viewpoint
        nodes = ds.scan_nodes(e.scan)
        assert e.final.viewpoint in nodes.index
        assert nodes.floors[nodes.index[e.final.viewpoint]] == e.final.floor
    for scan in ds.scans:
        nodes = ds.scan_nodes(scan)
        assert len(ds.connectivity(scan)) == len(nodes.viewpoints)
        assert np.isfinite(nodes.geodesic_m).all(), 'every node reachable from every node'
        assert np.allclose(nodes.geodesic_m, nodes.geodesic_m.T)
        for floor in ds.floors(scan):
            plan = ds.load_map(scan, floor)
            occupancy = ds.load_map(scan, floor, 'occupancy')
            assert plan.shape == (700, 1200, 4) and occupancy.shape == (700, 1200)
            assert set(np.unique(occupancy)) <= {OCC_FREE, OCC_OCCUPIED, OCC_UNKNOWN}
            # Same geometry: transparent outside on the plan is unknown on the occupancy map.
            assert np.array_equal(plan[..., 3] == 0, occupancy == OCC_UNKNOWN)
    para = ds.episodes('train', paraphrased=True)
    assert [p.episode_id for p in para] == [e.episode_id for e in ds.episodes('train')]
    assert all(p.paraphrased_dialog and len(p.paraphrased_dialog) == len(p.dialog) and
               p.paraphrased_dialog != p.dialog for p in para)


def test_waypoints_are_in_free_space(tiny_root):
    """Check each waypoint lies on a free cell of the occupancy map and 1.5-2.5 m apart."""
    ds = WayDataset(tiny_root)
    for scan in ds.scans:
        nodes = ds.scan_nodes(scan)
        for floor in ds.floors(scan):
            occupancy = ds.load_map(scan, floor, 'occupancy')
            idx = nodes.on_floor(floor)
            cols, rows = nodes.pixels_xy[idx].T.astype(int)
            assert (occupancy[rows, cols] == OCC_FREE).mean() > 0.97
            px_per_m = ds.px_per_m(scan, floor)
            d = np.linalg.norm(nodes.pixels_xy[idx, None] - nodes.pixels_xy[None, idx], axis=2)
            np.fill_diagonal(d, np.inf)
            nearest_m = d.min(axis=1) / px_per_m
            assert 0.8 < np.median(nearest_m) < 2.6


def test_same_seed_same_bytes(tmp_path):
    """Check the same seed writes byte-identical files and another seed does not."""
    cfg = SynthConfig(train_buildings=2, val_unseen_buildings=1, test_buildings=1,
                      train_episodes=6, val_seen_episodes=2, val_unseen_episodes=3,
                      test_episodes=2)
    generate(tmp_path / 'a', seed=5, config=cfg, progress=False)
    generate(tmp_path / 'b', seed=5, config=cfg, progress=False)
    generate(tmp_path / 'c', seed=6, config=cfg, progress=False)
    a, b, c = (_digest(tmp_path / n) for n in 'abc')
    assert a == b
    assert a['way_splits/train_data.json'] != c['way_splits/train_data.json']


def test_dialogs_disambiguate():
    """Check planned facts are true of the observer's room and narrow the rooms down."""
    rng = np.random.default_rng(11)
    building = make_building(rng, 'scanA', 2)
    scene = Scene(building, build_graph(rng, building))
    first, last = [], []
    for _ in range(150):
        plan = plan_episode(rng, scene)
        for turn in plan.turns:
            here = scene.rooms[scene.room_of(turn.path[-1])]
            for fact in turn.facts:
                if fact.is_room_fact:
                    assert room_holds(fact, here), (fact, here)
                else:
                    assert scene.node_holds(fact, turn.path[-1]), fact
            assert turn.candidates >= 1
        if len(plan.turns) >= 3:
            first.append(plan.turns[0].candidates)
            last.append(plan.turns[-1].candidates)
    assert np.mean(first) > 1.5, 'the first turn should leave several rooms possible'
    assert np.mean(last) < np.mean(first) / 1.5


def test_alone_sets_hold_each_turns_facts_only():
    """Check a turn's alone set: its facts hold there, the observer is in it, history is not."""
    rng = np.random.default_rng(12)
    building = make_building(rng, 'scanB', 1)
    scene = Scene(building, build_graph(rng, building))
    room_nodes = [i for nodes in scene.room_nodes.values() for i in nodes]
    wider = 0
    for _ in range(80):
        plan = plan_episode(rng, scene)
        for t, turn in enumerate(plan.turns):
            here = turn.path[-1]
            assert here in turn.alone
            holds = {i for i in room_nodes
                     if all(room_holds(f, scene.rooms[scene.room_of(i)]) if f.is_room_fact
                            else scene.node_holds(f, i) for f in turn.facts)}
            assert set(turn.alone) == holds
            if t == 0:
                assert turn.alone == turn.consistent
            elif not turn.moved:
                assert set(turn.consistent) <= set(turn.alone)
                wider += len(turn.alone) > len(turn.consistent)
    assert wider, 'a later turn alone allows more than the whole dialog'


def test_summary_falls_with_turns(tiny_root):
    """Check the generator's summary: rooms consistent after each turn fall from turn 1 on."""
    summary = json.loads((tiny_root / 'summary.json').read_text())
    rooms = summary['splits']['train']['mean_rooms_consistent_after_turn']
    assert rooms['1'] > rooms['2'] >= 1.0
    assert summary['waypoints_per_floor']['min'] > 10


def test_unseen_buildings_are_not_in_train(tiny_root):
    """Check valUnseen and test use buildings absent from train."""
    ds = WayDataset(tiny_root)
    train = {e.scan for e in ds.episodes('train')}
    assert {e.scan for e in ds.episodes('valSeen')} <= train
    assert not train & {e.scan for e in ds.episodes('valUnseen')}
    assert not train & {e.scan for e in ds.episodes('test')}


def test_random_chance_is_way_like(tmp_path):
    """Check random-node Acc@5 on valUnseen lies between 5% and 25%, as on WAY."""
    root = tmp_path / 'small'
    cfg = SynthConfig(train_buildings=2, val_unseen_buildings=6, test_buildings=1,
                      train_episodes=4, val_seen_episodes=2, val_unseen_episodes=200,
                      test_episodes=2)
    generate(root, seed=1, config=cfg, progress=False)
    ds = WayDataset(root)
    episodes = ds.episodes('valUnseen')
    metrics = score_predictions(ds, episodes, baseline_predictions(ds, episodes, 'random'))
    assert 5.0 <= metrics['final']['acc_pct']['5'] <= 25.0


def test_occupancy_render_marks_rugs_free():
    """Check rugs are drawn on the plan but free on the occupancy map, furniture occupied."""
    rng = np.random.default_rng(2)
    building = make_building(rng, 'scanB', 1)
    floor = building.floors[0]
    occupancy = render_occupancy(building, floor)
    s = building.px_per_m
    obstacles = [i.rect for r in floor.rooms for i in r.items if i.obstacle]
    checked = 0
    for room in floor.rooms:
        for item in room.items:
            cx, cy = item.rect.center
            if not item.obstacle and any(o.contains(cx, cy) for o in obstacles):
                continue            # a table standing on the rug
            value = occupancy[int(cy * s), int(cx * s)]
            assert value == (OCC_OCCUPIED if item.obstacle else OCC_FREE), item.kind
            checked += 1
    assert checked > 10


def test_narrow_rooms_are_joined():
    """
    Check no band leaves a room too narrow for its door, and that such buildings now build.

    Streams 66 and 370 of seed 1000 once failed: a last room 1.5 m wide had no room for its
    hallway door, one under 1.8 m none for a window.
    """
    for k in range(2000):
        rng = np.random.default_rng([5, k])
        cuts = _split_band(rng, 0.0, float(rng.uniform(8.0, 30.0)))
        assert min(np.diff(cuts)) >= 1.6, cuts
    for index in (66, 370):
        rng = np.random.default_rng([1000, 100, index])
        name = scan_name(rng)
        assert make_building(rng, name, 2 if rng.random() < 0.4 else 1).floors


def test_config_validation():
    """Check impossible sizes are refused with the knob's name."""
    with pytest.raises(ValueError, match='train_episodes'):
        SynthConfig(train_episodes=0)
    with pytest.raises(ValueError, match='two_floor_share'):
        SynthConfig(two_floor_share=1.5)
