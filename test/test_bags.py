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

"""Episode bags: conversion, independent reading, determinism, replay into the node."""

import json
from pathlib import Path

from dialoc_ros.cli import main
from dialoc_ros.data.way import WayDataset
from dialoc_ros.ros.bags import BagError, convert, read_bag
from dialoc_ros.ros.replay import load_episode_bag, replay
import pytest
import yaml


@pytest.fixture(scope='module')
def bags(tiny_synth, tmp_path_factory) -> list[Path]:
    """Convert the first two valSeen episodes of the tiny benchmark."""
    return convert(tiny_synth, 'valSeen', tmp_path_factory.mktemp('bags'), limit=2,
                   progress=False)


def _mcap(bag: Path) -> Path:
    return next(bag.glob('*.mcap'))


def test_bag_layout_and_latched_qos(bags, tiny_synth):
    """Check topics, order, counts, metadata version 9 and transient_local latched topics."""
    episode = WayDataset(tiny_synth).episodes('valSeen')[0]
    messages = list(read_bag(bags[0]))
    topics = [m[0] for m in messages]
    assert topics[:4] == ['/map', '/map_image', '/waypoints', '/episode']
    assert topics.count('/dialog') == topics.count('/ground_truth/pose') == episode.num_turns
    times = [m[2] for m in messages if m[0] == '/dialog']
    assert all(b - a == 4 * 10 ** 9 for a, b in zip(times, times[1:]))
    meta = yaml.safe_load((bags[0] / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9 and meta['storage_identifier'] == 'mcap'
    for entry in meta['topics_with_message_count']:
        topic = entry['topic_metadata']
        qos = topic['offered_qos_profiles'][0]
        latched = topic['name'] in ('/map', '/map_image', '/waypoints', '/episode')
        assert qos['reliability'] == 'reliable'
        assert qos['durability'] == ('transient_local' if latched else 'volatile')


def test_independent_reader_decodes_every_message(bags, tiny_synth):
    """Check mcap + mcap-ros2-support decode the bag (not the project's reader)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    ds = WayDataset(tiny_synth)
    episode = ds.episodes('valSeen')[0]
    seen = {}
    with _mcap(bags[0]).open('rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            seen.setdefault(channel.topic, []).append(decoded)
    grid = seen['/map'][0]
    assert (grid.info.width, grid.info.height) == (1200, 700)
    px_per_m = ds.px_per_m(episode.scan, episode.final.floor)
    assert grid.info.resolution == pytest.approx(1 / px_per_m)
    assert set(grid.data) <= set(range(-1, 101))
    image = seen['/map_image'][0]
    assert (image.encoding, image.width, image.height, image.step) == ('rgb8', 1200, 700, 3600)
    record = json.loads(seen['/episode'][0].data)
    assert record['episodeId'] == episode.episode_id
    assert len(record['waypoint_ids']) == len(seen['/waypoints'][0].poses)
    assert len(record['geodesic_m']) == episode.num_turns
    assert seen['/dialog'][0].data == episode.turn_texts()[0]
    # The ground truth lies on its waypoint: geodesic 0 there.
    gt = seen['/ground_truth/pose'][-1].pose.position
    poses = seen['/waypoints'][0].poses
    i = min(range(len(poses)), key=lambda k: (poses[k].position.x - gt.x) ** 2
            + (poses[k].position.y - gt.y) ** 2)
    assert record['geodesic_m'][-1][i] == 0.0


def test_conversion_is_deterministic(tiny_synth, tmp_path):
    """Check the same episode converts to the same bytes."""
    a = convert(tiny_synth, 'valSeen', tmp_path / 'a', limit=1, progress=False)[0]
    b = convert(tiny_synth, 'valSeen', tmp_path / 'b', limit=1, progress=False)[0]
    assert _mcap(a).read_bytes() == _mcap(b).read_bytes()
    assert (a / 'metadata.yaml').read_text() == (b / 'metadata.yaml').read_text()
    with pytest.raises(BagError, match='exists already'):
        convert(tiny_synth, 'valSeen', tmp_path / 'a', limit=1, progress=False)


def test_bad_bags_fail_clearly(tmp_path, bags):
    """Check a missing bag, a corrupt one and a bag that is no episode are refused."""
    with pytest.raises(BagError, match='bag not found'):
        list(read_bag(tmp_path / 'nothing'))
    corrupt = tmp_path / 'corrupt'
    corrupt.mkdir()
    (corrupt / 'metadata.yaml').write_text('not: [a, bag')
    with pytest.raises(BagError, match='not a readable rosbag2 bag'):
        list(read_bag(corrupt))
    truncated = tmp_path / 'truncated'
    truncated.mkdir()
    (truncated / 'metadata.yaml').write_text((bags[0] / 'metadata.yaml').read_text())
    name = _mcap(bags[0]).name
    (truncated / name).write_bytes(_mcap(bags[0]).read_bytes()[:5000])
    with pytest.raises(BagError):
        load_episode_bag(truncated)


def _without_latency(results: dict) -> dict:
    """Return a copy of replay results without their timings (the rest is deterministic)."""
    results = json.loads(json.dumps(results))
    for episode in results['episodes'].values():
        for turn in episode['turns']:
            turn.pop('latency_ms')
    results['summary'].pop('latency_ms')
    return results


def test_replay_is_deterministic_and_scored(bags, tiny_checkpoint, tmp_path):
    """Check two lock-step replays give the same results and the same output payloads."""
    first = replay(bags, tmp_path / 'one', checkpoint=str(tiny_checkpoint), progress=False)
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    for e in first['episodes'].values():              # the floor plan at the bag's scale
        raw = next(m for m in read_bag(e['bag']) if m[0] == '/episode')[3]
        record = json.loads(deserialize_message(raw, String).data)
        assert e['map']['resolution_m'] == pytest.approx(1 / record['px_per_m'], rel=1e-5)
    second = replay(bags, tmp_path / 'two', checkpoint=str(tiny_checkpoint), progress=False)
    episode = next(iter(first['episodes'].values()))
    turn = episode['turns'][0]
    assert set(turn) == {'turn', 'waypoint', 'pose_xy', 'euclidean_error_m', 'geodesic_le_m',
                         'latency_ms'}
    assert first['summary']['episodes'] == 2
    assert _without_latency(first) == _without_latency(second)
    for bag in bags:
        name = bag.name
        one = list(read_bag(tmp_path / 'one' / name))
        two = list(read_bag(tmp_path / 'two' / name))
        n_turns = sum(1 for m in read_bag(bag) if m[0] == '/dialog')
        assert [m[0] for m in one].count('/dialoc_localizer/pose') == n_turns
        assert one == two, 'identical topics, times and payloads'
        assert (tmp_path / 'one' / 'strips' / f'{name}.png').is_file()
        assert {m[0] for m in one} == {f'/dialoc_localizer/{t}' for t in (
            'pose', 'pose_with_covariance', 'hypotheses', 'belief_grid')}


def test_replay_records_images_on_request(bags, tiny_checkpoint, tmp_path):
    """Check --images records one heatmap and one overlay per turn, and the same poses."""
    from dialoc_ros.ros.replay import OUTPUT_TOPICS

    plain = replay(bags[:1], tmp_path / 'plain', checkpoint=str(tiny_checkpoint),
                   progress=False)
    full = replay(bags[:1], tmp_path / 'full', checkpoint=str(tiny_checkpoint), progress=False,
                  images=True)
    assert _without_latency(plain)['summary'] == _without_latency(full)['summary']
    messages = list(read_bag(tmp_path / 'full' / bags[0].name))
    n_turns = sum(1 for m in read_bag(bags[0]) if m[0] == '/dialog')
    for name in OUTPUT_TOPICS:
        assert [m[0] for m in messages].count(f'/dialoc_localizer/{name}') == n_turns, name


def test_bag_commands(bags, tiny_synth, tiny_checkpoint, tmp_path, capsys):
    """Check dialoc bag convert and replay from the command line, and their errors."""
    assert main(['bag', 'convert', '--data', str(tiny_synth), '--split', 'valUnseen',
                 '--out', str(tmp_path / 'b'), '--limit', '1', '--map-style', 'occupancy',
                 '--quiet']) == 0
    converted = next((tmp_path / 'b').iterdir())
    assert '/map_image' not in {m[0] for m in read_bag(converted)}
    assert main(['bag', 'replay', str(converted), '--out', str(tmp_path / 'r'),
                 '--checkpoint', str(tiny_checkpoint), '--map-source', 'grid', '--quiet']) == 0
    assert 'after turn 1' in capsys.readouterr().out
    assert main(['bag', 'replay', str(tmp_path / 'missing'), '--out', str(tmp_path / 'r2'),
                 '--quiet']) == 1
    assert 'bag not found' in capsys.readouterr().err
    assert main(['bag', 'convert', '--data', str(tiny_synth), '--split', 'test',
                 '--out', str(tmp_path / 't'), '--quiet']) == 2
    assert 'no ground truth' in capsys.readouterr().err


def _write_bag(path: Path, topics: dict) -> Path:
    """Write a bag with one message per topic: {topic: (msgtype, message or raw bytes)}."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    from dialoc_ros.ros.bags import typestore

    store = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for i, (topic, (msgtype, msg)) in enumerate(topics.items()):
            if isinstance(msg, bytes):
                conn = writer.add_connection(topic, msgtype, msgdef='int32 x',
                                             rihs01='RIHS01_' + '0' * 64)
                writer.write(conn, i, msg)
            else:
                conn = writer.add_connection(topic, msgtype, typestore=store)
                writer.write(conn, i, store.serialize_cdr(msg, msgtype))
    return path


def test_broken_bags_are_reported_and_the_rest_replayed(bags, tiny_checkpoint, tmp_path, capsys):
    """Check missing topics and unknown types name the bag; good bags still replay; exit 1."""
    from dialoc_ros.ros.bags import typestore

    string = typestore().types['std_msgs/msg/String']
    no_dialog = _write_bag(tmp_path / 'no_dialog', {
        '/episode': ('std_msgs/msg/String', string(data='{}'))})
    unknown = _write_bag(tmp_path / 'unknown', {'/foo': ('foo_msgs/msg/Bar', b'\x00' * 8)})
    with pytest.raises(BagError, match=r'missing /dialog, .*/map or /map_image'):
        load_episode_bag(no_dialog)
    with pytest.raises(BagError, match='unknown message type foo_msgs/msg/Bar on /foo'):
        load_episode_bag(unknown)
    no_metadata = tmp_path / 'no_metadata'
    no_metadata.mkdir()
    code = main(['bag', 'replay', str(no_dialog), str(bags[0]), str(unknown), str(no_metadata),
                 '--out', str(tmp_path / 'r'), '--checkpoint', str(tiny_checkpoint),
                 '--quiet'])
    assert code == 1
    err = capsys.readouterr().err
    assert str(no_dialog) in err and str(unknown) in err and str(no_metadata) in err
    results = json.loads((tmp_path / 'r' / 'results.json').read_text())
    assert results['summary']['episodes'] == 1 and len(results['errors']) == 3


def test_realtime_play_onto_a_live_graph(bags, tmp_path):
    """Check --realtime publishes the bag's topics and /clock onto the environment's graph."""
    import os
    import subprocess
    import sys
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import String
    from test_node import DOMAIN

    from dialoc_ros.ros.localizer_node import latched_qos
    from nav_msgs.msg import OccupancyGrid

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=DOMAIN)
    node = rclpy.create_node('live_listener', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    dialog, clock, maps = [], [], []
    node.create_subscription(String, '/dialog', dialog.append, 50)
    node.create_subscription(Clock, '/clock', clock.append, 50)
    node.create_subscription(OccupancyGrid, '/map', maps.append, latched_qos())
    proc = subprocess.Popen([sys.executable, '-m', 'dialoc_ros.cli', 'bag', 'replay',
                             str(bags[0]), '--realtime', '--rate', '8', '--quiet'],
                            env={**os.environ, 'ROS_DOMAIN_ID': str(DOMAIN)},
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 90
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for _ in range(20):
            executor.spin_once(timeout_sec=0.05)
        output = proc.communicate(timeout=30)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_node()
        executor.shutdown()
        context.try_shutdown()
    assert proc.returncode == 0, output[-2000:]
    n_turns = sum(1 for m in read_bag(bags[0]) if m[0] == '/dialog')
    assert len(dialog) == n_turns and len(maps) == 1
    stamps = [c.clock.sec + c.clock.nanosec * 1e-9 for c in clock]
    assert stamps == sorted(stamps) and stamps[-1] - stamps[0] >= 4 * (n_turns - 1) - 0.5


def test_bundled_bags_read_independently():
    """Check the demo bags in bags/ decode with mcap-ros2-support and with rosbags alone."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import get_typestore, Stores

    folder = Path(__file__).resolve().parents[1] / 'bags'
    bundled = sorted(folder.glob('episode_*'))
    assert len(bundled) >= 3
    for bag in bundled:
        with next(bag.glob('*.mcap')).open('rb') as f:
            topics = [channel.topic for _, channel, _, _ in
                      make_reader(f, decoder_factories=[DecoderFactory()])
                      .iter_decoded_messages()]
        assert {'/map', '/map_image', '/waypoints', '/episode', '/dialog'} <= set(topics)
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            decoded = {c.topic: reader.deserialize(raw, c.msgtype)
                       for c, _, raw in reader.messages()}
        assert set(decoded) == set(topics)
        assert json.loads(decoded['/episode'].data)['episodeId'] == bag.name.split('_')[1]


def test_replay_scores_as_dialoc_score_and_strips_show_the_truth(bags, tiny_checkpoint,
                                                                 tmp_path):
    """Check the summary is scoring's (Acc@0/3/5/10) and each strip tile marks the truth."""
    from dialoc_ros.data.geometry import map_m_to_pixels
    from dialoc_ros.data.scoring import ACC_THRESHOLDS_M, summarize_errors
    from dialoc_ros.ros.replay_outputs import GAP_PX, TILE_PX
    from PIL import Image

    payload = replay(bags[:1], tmp_path / 'r', checkpoint=str(tiny_checkpoint), progress=False)
    (episode_id, episode), = payload['episodes'].items()
    les = [t['geodesic_le_m'] for t in episode['turns']]
    assert payload['summary']['final'] == summarize_errors(les[-1:])
    assert set(payload['summary']['final']['acc_pct']) == {str(k) for k in ACC_THRESHOLDS_M}
    bag = load_episode_bag(bags[0])
    with Image.open(tmp_path / 'r' / 'strips' / f'episode_{episode_id}.png') as strip:
        rgb = strip.convert('RGB')
    scale = TILE_PX / episode['map']['cols']
    tile_h = int(episode['map']['rows'] * scale)
    assert rgb.width == len(les) * (TILE_PX + GAP_PX) and rgb.height > tile_h + 30
    for t, truth in enumerate(bag.ground_truth):
        gx, gy = map_m_to_pixels([truth], episode['map']['rows'],
                                 1 / episode['map']['resolution_m'])[0] * scale
        assert rgb.getpixel((int(t * (TILE_PX + GAP_PX) + gx), int(gy))) == (255, 255, 255)
