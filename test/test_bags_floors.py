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

"""Bags of buildings of several floors: every floor's map, and replay on every floor."""

import json
import math
from pathlib import Path

from dialoc_ros.cli import main
from dialoc_ros.data.way import WayDataset
from dialoc_ros.ros.bags import BagError, convert, load_episode_bag, read_bag, write_bag
from dialoc_ros.ros.replay import replay
import numpy as np
import pytest
from test_bags import _without_latency
import yaml

NODE = '/dialoc_localizer'
FLOOR_TOPICS = [f'/floors/floor{f}/{k}' for f in (0, 1)
                for k in ('map', 'map_image', 'waypoints')]


@pytest.fixture(scope='module')
def building_bags(tiny_synth, tmp_path_factory) -> list[Path]:
    """Convert two episodes of the tiny benchmark's two-floor building and a one-floor one."""
    dataset = WayDataset(tiny_synth)
    episodes = dataset.episodes('valUnseen')
    two = [e for e in episodes if len(dataset.floors(e.scan)) == 2]
    one = next(e for e in episodes if len(dataset.floors(e.scan)) == 1)
    # The shortest dialogs, one ending on each floor.
    picked = [min((e for e in two if e.final.floor == f), key=lambda e: e.num_turns)
              for f in (0, 1)]
    return convert(tiny_synth, 'valUnseen', tmp_path_factory.mktemp('floor_bags'),
                   episode_ids=[e.episode_id for e in picked] + [one.episode_id],
                   progress=False)


def test_a_buildings_bag_carries_every_floors_map(building_bags, tiny_synth):
    """Check the floor topics, their latched QoS, geometry and the /episode floors record."""
    dataset = WayDataset(tiny_synth)
    for path in building_bags[:2]:
        topics = [m[0] for m in read_bag(path)]
        assert topics[:10] == ['/map', '/map_image', '/waypoints', '/episode'] + FLOOR_TOPICS
        meta = yaml.safe_load((path / 'metadata.yaml').read_text())
        for entry in meta['rosbag2_bagfile_information']['topics_with_message_count']:
            topic = entry['topic_metadata']
            if topic['name'].startswith('/floors/'):
                assert topic['offered_qos_profiles'][0]['durability'] == 'transient_local'
                assert entry['message_count'] == 1
        bag = load_episode_bag(path)
        record = bag.episode
        assert bag.floors == ['floor0', 'floor1']
        assert record['floor_name'] == f'floor{record["floor"]}'
        nodes = dataset.scan_nodes(record['scanName'])
        for floor in record['floors']:
            level = floor['level']
            waypoints = bag.floor_waypoints(floor['name'])
            assert len(waypoints) == len(floor['waypoint_ids']) == len(nodes.on_floor(level))
            assert len(floor['geodesic_m']) == record['num_turns']
            assert all(len(row) == len(waypoints) for row in floor['geodesic_m'])
            h, w = dataset.load_map(record['scanName'], level, 'floorplan').shape[:2]
            px = floor['px_per_m']
            assert (waypoints >= 0).all() and (waypoints[:, 0] <= w / px).all() and \
                (waypoints[:, 1] <= h / px).all()
        # The episode's own floor in the floors record is the one /waypoints and
        # geodesic_m carry.
        own = next(f for f in record['floors'] if f['name'] == record['floor_name'])
        assert own['waypoint_ids'] == record['waypoint_ids']
        assert own['geodesic_m'] == record['geodesic_m']
        assert np.allclose(bag.floor_waypoints(own['name']), bag.waypoints)
    one = load_episode_bag(building_bags[2])
    assert one.floors == [] and one.floor_maps == []
    assert not any(m[0].startswith('/floors/') for m in read_bag(building_bags[2]))
    assert 'floors' not in one.episode and 'floor_name' not in one.episode


def test_conversion_of_a_building_is_deterministic(building_bags, tiny_synth, tmp_path):
    """Check converting the same episode again gives the same messages, byte for byte."""
    episode_id = load_episode_bag(building_bags[0]).episode['episodeId']
    again, = convert(tiny_synth, 'valUnseen', tmp_path, episode_ids=[episode_id],
                     progress=False)
    assert list(read_bag(again)) == list(read_bag(building_bags[0]))


def test_a_bag_missing_a_floor_fails_clearly(building_bags, tmp_path):
    """Check a bag whose /episode lists a floor it does not carry names it."""
    kept = [(t, ns, raw) for t, _, ns, raw in read_bag(building_bags[0])
            if not t.startswith('/floors/floor1/')]
    types = {t: (msgtype, True) for t, msgtype, _, _ in read_bag(building_bags[0])}
    write_bag(tmp_path / 'cut', types, kept)
    with pytest.raises(BagError, match='lists floor floor1 but the bag has not its map'):
        load_episode_bag(tmp_path / 'cut')


def test_replay_on_every_floor_is_identical_twice(building_bags, tiny_checkpoint, tmp_path):
    """Check a floors replay: the floor per turn, each floor's outputs, the same bytes twice."""
    first = replay(building_bags, tmp_path / 'one', checkpoint=str(tiny_checkpoint),
                   progress=False, floors=True)
    second = replay(building_bags, tmp_path / 'two', checkpoint=str(tiny_checkpoint),
                    progress=False, floors=True)
    assert _without_latency(first) == _without_latency(second)
    assert first['summary']['floors']['episodes_with_floors'] == 2
    for path in building_bags:
        bag = load_episode_bag(path)
        one, two = list(read_bag(tmp_path / 'one' / path.name)), \
            list(read_bag(tmp_path / 'two' / path.name))
        assert one == two, 'identical topics, times and payloads'
        topics = [m[0] for m in one]
        assert topics.count(f'{NODE}/pose') == len(bag.turns)
        episode = first['episodes'][str(bag.episode['episodeId'])]
        if not bag.floors:                         # a one-floor bag: as without floors
            assert f'{NODE}/floor' not in topics
            continue
        assert topics.count(f'{NODE}/floor') == len(bag.turns)
        for name in bag.floors:
            assert topics.count(f'{NODE}/{name}/belief_grid') == len(bag.turns)
            assert topics.count(f'{NODE}/{name}/hypotheses') == len(bag.turns)
        floors = {f['name']: f for f in bag.episode['floors']}
        assert episode['picked'] == [t['floor'] for t in episode['turns']]
        for t, turn in enumerate(episode['turns']):
            floor = floors[turn['floor']]
            i = floor['waypoint_ids'].index(turn['waypoint'])
            assert turn['geodesic_le_m'] == floor['geodesic_m'][t][i]
            if turn['floor'] != bag.episode['floor_name']:
                assert math.isinf(turn['euclidean_error_m'])
    plain = replay(building_bags[:1], tmp_path / 'plain', checkpoint=str(tiny_checkpoint),
                   progress=False)                # without floors: the episode's floor only
    assert {m[0] for m in read_bag(tmp_path / 'plain' / building_bags[0].name)} == {
        f'{NODE}/{t}' for t in ('pose', 'pose_with_covariance', 'hypotheses', 'belief_grid')}
    assert plain['summary']['episodes'] == 1


def test_bag_convert_command_writes_every_floor(tiny_synth, tmp_path):
    """Check dialoc bag convert writes the floor topics for a building of two floors."""
    dataset = WayDataset(tiny_synth)
    episodes = dataset.episodes('valUnseen')
    limit = next(i for i, e in enumerate(episodes) if len(dataset.floors(e.scan)) == 2) + 1
    assert main(['bag', 'convert', '--data', str(tiny_synth), '--split', 'valUnseen',
                 '--out', str(tmp_path / 'b'), '--limit', str(limit), '--map-style',
                 'occupancy', '--quiet']) == 0
    bag = tmp_path / 'b' / f'episode_{episodes[limit - 1].episode_id}'
    topics = {m[0] for m in read_bag(bag)}
    assert {'/floors/floor0/map', '/floors/floor1/map', '/floors/floor1/waypoints'} <= topics
    assert not any(t.endswith('/map_image') for t in topics)


def test_bag_replay_command_takes_floors(building_bags, tiny_checkpoint, tmp_path, capsys):
    """Check ``dialoc bag replay --floors`` replays on every floor, as the library does."""
    assert main(['bag', 'replay', *map(str, building_bags), '--out', str(tmp_path / 'cli'),
                 '--checkpoint', str(tiny_checkpoint), '--floors', '--quiet']) == 0
    results = json.loads((tmp_path / 'cli' / 'results.json').read_text())
    assert results['summary']['floors']['episodes_with_floors'] == 2
    assert 'results.json' in capsys.readouterr().out
