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
Property-based tests: the WAY reader, the message conversions and turn text.

Random inputs must give a correct result or the module's own clear error (``WayFormatError``,
``MapError``, ``TurnError``), never another exception. Hypothesis runs derandomised, so the
examples are the same on every run.
"""

import copy
import json
from pathlib import Path
import tempfile

from dialoc_ros.data.way import parse_episode, read_episodes, WayFormatError
from dialoc_ros.localizer.maps import MapError
from dialoc_ros.localizer.session import clean_turn, MAX_TURN_CHARS, TurnError
from dialoc_ros.ros.conversions import (
    belief_grid, grid_from_image, grid_from_occupancy, IMAGE_CHANNELS, image_to_array)
from hypothesis import example, given, HealthCheck, settings, strategies as st
from nav_msgs.msg import OccupancyGrid
import numpy as np
import pytest
from sensor_msgs.msg import Image
from std_msgs.msg import Header

settings.register_profile('dialoc', derandomize=True, deadline=None, max_examples=150,
                          suppress_health_check=[HealthCheck.too_slow])
settings.load_profile('dialoc')

VALID_EPISODE = {
    'episodeId': 7, 'scanName': 'scanA', 'socketId': 's',
    'dialogArray': ['where are you?', 'in a kitchen', 'anything else?', 'a red fridge'],
    'paraphrasedDialogArray': ['where?', 'kitchen', 'more?', 'fridge'],
    'finalLocation': {'viewPoint': 'n1', 'floor': 0, 'pixel_coord': [10, 20],
                      'mesh_coord': [1.0, 2.0]},
    'navPath': ['n0', 'n1'],
    'detailedNavPath': [[['n0', [5, 5], 0]], [['n0', [5, 5], 0], ['n1', [10, 20], '0']]],
}

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-10**6, 10**6) |
    st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=12),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner,
                                                                max_size=4),
    max_leaves=12)


def _paths(obj, prefix=()):
    """Every key path of a nested JSON object, as tuples of keys and indices."""
    yield prefix
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield from _paths(v, prefix + (i,))


EPISODE_PATHS = [p for p in _paths(VALID_EPISODE) if p]


def _mutate(obj, path, value, delete):
    out = copy.deepcopy(obj)
    node = out
    for key in path[:-1]:
        node = node[key]
    if delete:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return out


@given(path=st.sampled_from(EPISODE_PATHS), value=json_values, delete=st.booleans())
def test_reader_takes_any_mutation_of_an_episode(path, value, delete):
    record = _mutate(VALID_EPISODE, path, value, delete)
    try:
        episode = parse_episode(record, 'file.json: [0]')
    except WayFormatError as e:
        assert str(e).startswith('file.json: [0]')
        return
    assert episode.scan and len(episode.dialog) >= 2
    if episode.final is not None:          # a test-split record has no ground truth
        for turn in range(episode.num_turns):
            assert episode.turn_location(turn).pixel_xy


@example(floor='--1')
@example(floor='\u00b2')
@example(floor='\u0661')
@given(floor=st.text(max_size=6))
def test_reader_floor_strings(floor):
    record = _mutate(VALID_EPISODE, ('finalLocation', 'floor'), floor, False)
    try:
        episode = parse_episode(record, 'f')
    except WayFormatError as e:
        assert 'floor' in str(e)
        return
    assert floor.lstrip('-').isascii() and episode.final.floor == int(floor)


@given(raw=st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_reader_takes_any_file_content(raw):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'valUnseen_data.json'
        path.write_bytes(raw)
        try:
            episodes = read_episodes(path)
        except WayFormatError as e:
            assert str(path) in str(e)
            return
        assert isinstance(episodes, list)


mutation = st.tuples(st.sampled_from(EPISODE_PATHS), json_values, st.booleans())


@given(mutations=st.lists(mutation, max_size=3))
def test_reader_file_of_mutated_episodes(mutations):
    data = []
    for i, (path, value, delete) in enumerate(mutations):
        record = {**VALID_EPISODE, 'episodeId': i}
        data.append(_mutate(record, path, value, delete))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'train_data.json'
        path.write_text(json.dumps(data, allow_nan=True))
        try:
            episodes = read_episodes(path)
        except WayFormatError as e:
            assert str(path) in str(e)
            return
        assert len(episodes) == len(data)


def _grid_msg(width, height, data, resolution):
    msg = OccupancyGrid()
    msg.info.width, msg.info.height = width, height
    msg.info.resolution = resolution
    msg.data = data
    return msg


@given(width=st.integers(0, 40), height=st.integers(0, 40), extra=st.integers(-3, 3),
       resolution=st.floats(-1, 1, allow_nan=False) | st.just(float('nan')),
       seed=st.integers(0, 2**32 - 1))
def test_occupancy_grid_any_size_and_values(width, height, extra, resolution, seed):
    rng = np.random.default_rng(seed)
    n = max(width * height + extra, 0)
    values = rng.choice(np.array([-1, 0, 50, 100, 101, 127, -128, -2]), size=n)
    msg = _grid_msg(width, height, values.astype(np.int8).tolist(), resolution)
    try:
        grid = grid_from_occupancy(msg, source='map')
    except MapError as e:
        assert str(e).startswith('map:')
        assert (min(width, height) < 2 or extra != 0 or
                ((values < -1) | (values > 100)).any() or not resolution > 0)
        return
    assert extra == 0 and min(width, height) >= 2 and resolution > 0
    assert grid.rgb.shape == (height, width, 3)
    assert grid.rgb.dtype == np.uint8
    # Row 0 of the image is the grid's top row (the last one in the message).
    top = values.reshape(height, width)[-1]
    expected = np.where(top < 0, 205, np.round(254 - top * 2.54)).astype(np.uint8)
    assert (grid.rgb[0, :, 0] == expected).all()
    # The belief goes back onto the same geometry, bottom-up, within 0..98.
    heat = rng.random((height, width)).astype(np.float32)
    out = belief_grid(Header(frame_id='map'), heat / heat.max(), grid)
    assert (out.info.width, out.info.height) == (width, height)
    back = np.asarray(out.data, dtype=np.int8)
    assert back.size == width * height and back.min() >= 0 and back.max() <= 100


@given(encoding=st.sampled_from(sorted(IMAGE_CHANNELS) + ['32FC1', 'rgb16', 'RGB8', '']),
       width=st.integers(0, 24), height=st.integers(0, 24), pad=st.integers(-4, 8),
       short=st.integers(0, 3), seed=st.integers(0, 2**32 - 1))
def test_image_any_encoding_size_and_step(encoding, width, height, pad, short, seed):
    rng = np.random.default_rng(seed)
    channels = IMAGE_CHANNELS.get(encoding.lower(), 3)
    step = max(width * channels + pad, 0)
    pixels = rng.integers(0, 256, size=(height, step), dtype=np.uint8)
    data = pixels.tobytes()[:max(len(pixels.tobytes()) - short, 0)]
    msg = Image(height=height, width=width, encoding=encoding, step=step, data=data)
    try:
        array = image_to_array(msg, source='map_image')
    except MapError as e:
        assert str(e).startswith('map_image:')
        assert (encoding.lower() not in IMAGE_CHANNELS or width * height == 0 or pad < 0 or
                short > 0)
        return
    assert encoding.lower() in IMAGE_CHANNELS and pad >= 0 and short == 0
    expected = pixels[:, :width * channels].reshape(height, width, channels)
    if encoding.lower().startswith('bgr'):
        expected = expected[..., [2, 1, 0] + ([3] if channels == 4 else [])]
    assert array.shape[:2] == (height, width)
    assert (array.reshape(height, width, -1) == expected).all()
    if min(width, height) < 2:
        with pytest.raises(MapError, match='too small'):
            grid_from_image(msg, 0.05, (0.0, 0.0, 0.0))
    else:
        assert grid_from_image(msg, 0.05, (0.0, 0.0, 0.0)).rgb.shape == (height, width, 3)


@given(origin=st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
       resolution=st.floats(allow_nan=True, allow_infinity=True))
def test_image_map_resolution_and_origin(origin, resolution):
    msg = Image(height=2, width=3, encoding='mono8', step=3, data=bytes(6))
    try:
        grid = grid_from_image(msg, resolution, origin)
    except MapError as e:
        assert str(e).startswith('map_image:')
        return
    assert len(origin) == 3 and np.isfinite(origin).all()
    assert np.isfinite(resolution) and resolution > 0
    assert grid.rgb.shape == (2, 3, 3)


turn_text = st.text(st.characters(codec='utf-8'), max_size=60) | st.text(
    st.characters(codec='utf-8'), min_size=MAX_TURN_CHARS - 5, max_size=MAX_TURN_CHARS + 40)


@settings(max_examples=300)
@given(text=turn_text)
def test_clean_turn_any_unicode(text):
    try:
        cleaned, notes = clean_turn(text)
    except TurnError:
        assert all(ch.isspace() or not ch.isprintable() for ch in text)
        return
    assert cleaned and cleaned == cleaned.strip()
    assert len(cleaned) <= MAX_TURN_CHARS
    assert not any(ch in cleaned for ch in '\x00\x07\x1b\x7f\u200b\ufeff\u2028')
    assert '  ' not in cleaned
    if len(text) > MAX_TURN_CHARS:
        assert any('cut' in n for n in notes)


@pytest.fixture(scope='module')
def session(tiny_checkpoint):
    from dialoc_ros.localizer.maps import from_occupancy
    from dialoc_ros.localizer.session import LocalizerSession

    s = LocalizerSession(str(tiny_checkpoint))
    s.set_map(from_occupancy(np.zeros(30 * 40, dtype=np.int8), 40, 30, 0.1, (0.0, 0.0, 0.0)))
    return s


@settings(max_examples=40)
@given(text=turn_text)
def test_session_takes_any_turn(session, text):
    """A real model consumes any text: a belief, or the clear error for an empty turn."""
    session.reset()
    try:
        belief = session.add_turn(text)
    except TurnError as e:
        assert 'empty' in str(e)
        return
    assert belief.turn == 1
    assert np.isfinite(belief.heatmap).all() and belief.heatmap.shape == (30, 40)
    assert np.isfinite(belief.pose_xy).all()
