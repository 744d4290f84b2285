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

"""The localizer session: one map encoding, one state update per turn, the belief's outputs."""

import cv2
from dialoc_ros.localizer.maps import from_occupancy
from dialoc_ros.localizer.session import clean_turn, LocalizerSession, MAX_TURN_CHARS, TurnError
from dialoc_ros.model.data import normalise, resize_map
import numpy as np
import pytest
import torch


def _grid():
    values = np.zeros((60, 100), np.int8)
    values[0, :] = values[-1, :] = values[:, 0] = values[:, -1] = 100
    return from_occupancy(values.ravel(), 100, 60, 0.1, (-1.0, -2.0, 0.0))


@pytest.fixture
def session(tiny_checkpoint):
    """Open a session on the untrained test checkpoint with a small map."""
    s = LocalizerSession(str(tiny_checkpoint), top_k=4, waypoint_spacing_m=1.0,
                         separation_m=1.5)
    s.set_map(_grid())
    return s


def test_the_map_is_encoded_once(session, monkeypatch):
    """Check turns reuse V: encode_map runs only on set_map."""
    calls = []
    original = session.model.encode_map
    monkeypatch.setattr(session.model, 'encode_map', lambda x: calls.append(1) or original(x))
    for t in range(3):
        session.add_turn(f'Observer: turn {t}')
    assert calls == []
    session.set_map(_grid())
    assert calls == [1] and session.turns == 0


def test_a_new_map_releases_the_old_ones_arrays_before_its_own_are_made(session,
                                                                        monkeypatch):
    """Check no old map is held while a new one is resized, parsed and encoded."""
    import gc
    import weakref

    from dialoc_ros.localizer import session as module

    session.add_turn('Observer: a bed by the window')
    old = weakref.ref(session.map)
    held = []

    def resize(rgb, size):
        gc.collect()
        held.append(old() is not None)
        return resize_map(rgb, size)
    monkeypatch.setattr(module, 'resize_map', resize)
    session.set_map(_grid())
    assert held == [False] and session.map is not None


def test_a_map_is_resized_as_one_image(session):
    """Check the channel-by-channel resize equals one area (or bilinear) resize of the image."""
    import torch.nn.functional as F

    rng = np.random.default_rng(2)
    for shape, size in (((1504, 1536, 3), (224, 224)), ((61, 97, 3), (288, 288)),
                        ((400, 600, 3), (160, 240))):
        rgb = rng.integers(0, 256, shape, dtype=np.uint8)
        whole = torch.from_numpy(rgb).permute(2, 0, 1)[None].float()
        mode = 'area' if shape[1] >= size[1] else 'bilinear'
        whole = F.interpolate(whole, size=size, mode=mode)[0].round().clamp(0, 255)
        assert torch.equal(resize_map(rgb, size), whole.to(torch.uint8))
        assert torch.equal(resize_map(rgb[::3, ::2], size)[0],
                           resize_map(np.ascontiguousarray(rgb[::3, ::2]), size)[0])


def test_the_first_map_warms_the_model_once_and_forgets_it(tiny_checkpoint, monkeypatch):
    """Check one warm-up turn on the first map only, the waypoints' table built, no turn kept."""
    calls = []
    original = LocalizerSession._warm_up
    monkeypatch.setattr(LocalizerSession, '_warm_up',
                        lambda self: calls.append(1) or original(self))
    warmed = LocalizerSession(str(tiny_checkpoint), waypoint_spacing_m=1.0)
    warmed.set_map(_grid())
    warmed.set_map(_grid())
    assert calls == [1] and warmed.turns == 0
    decoder, nodes = warmed._decoder
    assert decoder._floors                      # each cell's nearest waypoint, before a turn
    monkeypatch.setattr(LocalizerSession, '_warm_up', lambda self: None)
    cold = LocalizerSession(str(tiny_checkpoint), waypoint_spacing_m=1.0)
    cold.set_map(_grid())
    for text in ('Observer: a bed by the window', 'Observer: a red sofa'):
        a, b = warmed.add_turn(text), cold.add_turn(text)
        assert np.array_equal(a.probabilities, b.probabilities) and a.pose_xy == b.pose_xy


def test_iterative_belief_equals_the_model_over_the_dialog(session):
    """Check three session turns give the model's heatmap after turn 3."""
    turns = ['Locator: hi\nObserver: a bed', 'Observer: a red sofa', 'Observer: by the door']
    for text in turns:
        belief = session.add_turn(text)
    features = [session.text([t], 100) for t in turns]
    n = max(f.shape[1] for f, _ in features)
    texts = torch.zeros(1, 3, n, features[0][0].shape[2])
    masks = torch.zeros(1, 3, n, dtype=torch.bool)
    for i, (f, m) in enumerate(features):
        texts[0, i, :f.shape[1]], masks[0, i, :m.shape[1]] = f[0], m[0]
    image = normalise(resize_map(session.map.rgb, session.model.input_hw)[None])
    with torch.no_grad():
        logits = session.model(image, texts, masks)[0, 2]
    expected = torch.softmax(logits.flatten(), 0).view_as(logits).numpy()
    assert np.allclose(belief.probabilities, expected, atol=1e-5)


def test_belief_outputs(session):
    """Check heatmap geometry, pose on a waypoint, distinct hypotheses, finite covariance."""
    belief = session.add_turn('Observer: a kitchen')
    assert belief.heatmap.shape == (60, 100) and belief.heatmap.max() == pytest.approx(1.0)
    assert list(belief.pose_xy) in session.waypoints_xy.tolist()
    assert len(belief.hypotheses) == 4
    assert belief.hypotheses[0][:2] == pytest.approx(belief.pose_xy)
    for i, a in enumerate(belief.hypotheses):
        for b in belief.hypotheses[i + 1:]:
            assert np.hypot(a[0] - b[0], a[1] - b[1]) >= 1.5
    cov = belief.covariance_xy
    assert np.isfinite(cov).all() and np.all(np.linalg.eigvalsh(cov) > 0)
    x, y = session.waypoints_xy.T
    assert x.min() >= -1.0 and x.max() <= 9.0 and y.min() >= -2.0 and y.max() <= 4.0


def test_waypoints_given_and_dropped(session):
    """Check given waypoints replace the grid and off-map ones are dropped."""
    assert session.set_waypoints(np.array([[0.0, 0.0], [3.0, 1.0], [100.0, 0.0]])) == 1
    assert session.waypoints_xy.tolist() == [[0.0, 0.0], [3.0, 1.0]]
    belief = session.add_turn('Observer: hallway')
    assert list(belief.pose_xy) in ([0.0, 0.0], [3.0, 1.0])
    session.set_waypoints(np.array([[100.0, 100.0]]))
    assert len(session.waypoints_xy) > 10, 'none left on the map: the grid is used'


def test_reset_starts_a_new_belief(session):
    """Check reset forgets the dialog: the first turn after it equals a first turn."""
    first = session.add_turn('Observer: a bathroom')
    session.add_turn('Observer: a bathtub')
    session.reset()
    again = session.add_turn('Observer: a bathroom')
    assert session.turns == 1
    assert np.allclose(first.probabilities, again.probabilities, atol=1e-6)


def test_clean_turn():
    """Check control characters, empty turns and very long turns."""
    text, notes = clean_turn('Locator: hi\x00\nObserver:\t a \x1b[1mred\x1b[0m bed\u200b')
    assert text == 'Locator: hi\nObserver: a [1mred [0m bed' and notes
    with pytest.raises(TurnError):
        clean_turn(' \n\t\x00 ')
    long_text, notes = clean_turn('word ' * 100000)
    assert len(long_text) <= MAX_TURN_CHARS and any('cut' in n for n in notes)


def test_long_turn_warns_once(session):
    """Check a turn past the token limit is truncated with one warning per session."""
    first = session.add_turn('Observer: ' + 'bed ' * 400)
    second = session.add_turn('Observer: ' + 'sofa ' * 400)
    assert any('truncated' in w for w in first.warnings)
    assert not any('truncated' in w for w in second.warnings)


def _grid_with_unknown():
    values = np.zeros((60, 100), np.int8)
    values[:, 50:] = -1                                 # the right half is unknown
    return from_occupancy(values.ravel(), 100, 60, 0.1, (0.0, 0.0, 0.0))


def test_belief_is_restricted_to_free_space(tiny_checkpoint):
    """Check no belief, pose or hypothesis on unknown cells; unrestricted when switched off."""
    s = LocalizerSession(str(tiny_checkpoint), waypoint_spacing_m=1.0)
    s.set_map(_grid_with_unknown())                    # grid waypoints: free cells only
    belief = s.add_turn('Observer: a sofa')
    assert belief.heatmap[:, 50:].max() == 0.0 and belief.heatmap.max() == pytest.approx(1.0)
    peak_row, peak_col = np.unravel_index(np.argmax(belief.heatmap), belief.heatmap.shape)
    assert peak_col < 50 and belief.pose_xy[0] < 5.0
    assert all(x < 5.0 for x, _, _ in belief.hypotheses)
    assert 0.0 < belief.free_mass < 1.0
    s.free_space_only = False
    s.reset()
    unrestricted = s.add_turn('Observer: a sofa')
    assert unrestricted.heatmap[:, 50:].max() > 0.0
    assert unrestricted.free_mass == pytest.approx(belief.free_mass)


def test_the_map_sized_heatmap_is_built_on_first_use(tiny_checkpoint):
    """Check acc5 gives the pose without the heatmap, then builds it once, as upsampled."""
    s = LocalizerSession(str(tiny_checkpoint), waypoint_spacing_m=1.0)
    s.set_map(_grid_with_unknown())
    belief = s.add_turn('Observer: a sofa')
    assert belief._heatmap is None and belief.pose_xy
    heat = belief.heatmap
    assert belief.heatmap is heat                       # built once
    restricted = belief.probabilities * s._free_cells
    up = cv2.resize(restricted, (100, 60), interpolation=cv2.INTER_LINEAR) * s.map.free
    assert np.allclose(heat, up / up.max(), atol=1e-6)
    s.decode = 'argmax'                                 # argmax decodes on the heatmap itself
    s.reset()
    assert s.add_turn('Observer: a sofa')._heatmap is not None


def test_confidence_is_the_belief_mass_near_the_pose(tiny_checkpoint):
    """Check the confidence grows with the radius, to 1 when the radius covers the map."""
    s = LocalizerSession(str(tiny_checkpoint), confidence_radius_m=0.5)
    s.set_map(_grid())
    small = s.add_turn('Observer: a sofa').confidence
    s.confidence_radius_m = 100.0
    s.reset()
    assert 0.0 <= small < s.add_turn('Observer: a sofa').confidence == pytest.approx(1.0)


@pytest.mark.parametrize('rule', ['argmax', 'acc5', 'le', 'capped'])
def test_decode_rules_give_a_waypoint(tiny_checkpoint, rule):
    """Check each of the scoring layer's decoders turns the belief into one of the waypoints."""
    s = LocalizerSession(str(tiny_checkpoint), decode=rule)
    s.set_map(_grid())
    points = np.array([[0.0, -1.0], [3.0, 1.0], [7.0, 2.0], [8.0, 3.0]])
    s.set_waypoints(points)
    belief = s.add_turn('Observer: a sofa')
    assert list(belief.pose_xy) in points.tolist()
    if rule == 'le':                              # least expected straight-line distance
        decoder, nodes = s._waypoint_decoder()
        restricted = belief.probabilities * s._free_cells
        _, mass = decoder.node_belief(nodes, 0, restricted)
        expected = nodes.geodesic_m @ mass
        assert list(belief.pose_xy) == points[int(np.argmin(expected))].tolist()


def test_unknown_decode_rule_is_refused(tiny_checkpoint):
    """Check a decode rule outside DECODERS is refused with the allowed ones named."""
    with pytest.raises(ValueError, match='argmax, acc5, le, capped'):
        LocalizerSession(str(tiny_checkpoint), decode='median')


def test_a_turn_of_speaker_prefixes_only_is_empty():
    """Check a turn of speaker prefixes only is no turn, while one word after a prefix is."""
    with pytest.raises(TurnError, match='no words'):
        clean_turn('Locator:\nObserver:')
    with pytest.raises(TurnError):
        clean_turn('  observer :  ')
    assert clean_turn('Locator:\nObserver: yes')[0] == 'Locator:\nObserver: yes'
