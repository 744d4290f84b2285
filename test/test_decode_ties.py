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


"""Decode ties on a map smaller than 5 m across, and hypotheses ranked by the decode's score."""

import io

from dialoc_ros.localizer.maps import from_occupancy
from dialoc_ros.localizer.session import HYPOTHESIS_VALUES, LocalizerSession
import numpy as np
import pytest
import torch


def _small_world() -> object:
    """Make a 19 m x 19 m SLAM-like map: unknown but a 3.6 m x 3.6 m free room with walls."""
    values = np.full((380, 380), -1, np.int8)            # 0.05 m cells, rows from the origin
    values[150:230, 150:230] = 100
    values[154:226, 154:226] = 0
    return from_occupancy(values.ravel(), 380, 380, 0.05, (-9.5, -9.5, 0.0), 'small world')


def _peaked(session: LocalizerSession, centres_xy: list[tuple[float, float, float, float]]
            ) -> torch.Tensor:
    """Logits on the model's belief cells: a Gaussian bump (x, y, sigma m, height) each."""
    session.add_turn('Observer: a room')                 # the model's cell grid
    h, w = session.model.heatmap(session.state)[0].shape
    grid = session.map
    cc, rr = np.meshgrid((np.arange(w) + 0.5) * grid.cols / w,
                         (np.arange(h) + 0.5) * grid.rows / h)
    xy = grid.pixels_to_metres(cc.ravel(), rr.ravel())
    p = np.full(len(xy), 1e-12)
    for x, y, sigma, height in centres_xy:
        p += height * np.exp(-((xy - (x, y)) ** 2).sum(1) / (2 * sigma ** 2))
    return torch.from_numpy(np.log(p).reshape(h, w)).float()[None]


def _with_logits(session: LocalizerSession, monkeypatch, logits: torch.Tensor):
    monkeypatch.setattr(session.model, 'heatmap', lambda state: logits)
    return session.add_turn('Observer: a table')


def test_acc5_ties_on_a_small_map_break_toward_the_peak(tiny_checkpoint, monkeypatch):
    """Check every waypoint ties under acc5 there, and the pose is the one nearest the peak."""
    session = LocalizerSession(str(tiny_checkpoint), waypoint_spacing_m=0.8, decode='acc5')
    session.set_map(_small_world())
    wp = session.waypoints_xy
    assert len(wp) >= 9 and np.hypot(*(wp.max(0) - wp.min(0))) < 5.0   # all within 5 m
    target = wp.max(0) - 0.2                               # the far corner from waypoint 0
    belief = _with_logits(session, monkeypatch,
                          _peaked(session, [(target[0], target[1], 0.4, 1.0)]))
    row, col = np.unravel_index(int(np.argmax(belief.heatmap)), belief.heatmap.shape)
    peak = session.map.pixels_to_metres(np.array([col + 0.5]), np.array([row + 0.5]))[0]
    assert np.hypot(*(peak - target)) < 1.5
    nearest = wp[int(np.argmin(((wp - peak) ** 2).sum(1)))]
    assert np.hypot(*(nearest - wp[0])) > 1.5              # the first waypoint is far away
    assert belief.pose_xy == pytest.approx(tuple(nearest))
    # Every hypothesis has all the belief within 5 m: the values tie at 1.
    assert [v for _, _, v in belief.hypotheses] == pytest.approx([1.0] * len(belief.hypotheses))


def _corridor():
    values = np.zeros((100, 600), np.int8)                 # 30 m x 5 m, all free
    values[0, :] = values[-1, :] = values[:, 0] = values[:, -1] = 100
    return from_occupancy(values.ravel(), 600, 100, 0.05, (0.0, 0.0, 0.0), 'corridor')


@pytest.mark.parametrize('decode', ['acc5', 'le', 'argmax'])
def test_hypotheses_are_ranked_by_the_value_they_show(tiny_checkpoint, monkeypatch, decode):
    """Check a wide mode and a tall narrow one give hypothesis values in the ranking's order."""
    session = LocalizerSession(str(tiny_checkpoint), top_k=5, waypoint_spacing_m=1.0,
                               separation_m=2.0, decode=decode)
    session.set_map(_corridor())
    logits = _peaked(session, [(6.0, 2.5, 2.0, 1.0), (24.0, 2.5, 0.8, 3.0)])
    belief = _with_logits(session, monkeypatch, logits)
    values = [v for _, _, v in belief.hypotheses]
    assert belief.hypotheses[0][:2] == pytest.approx(belief.pose_xy)
    if decode == 'le':                                     # expected metres: least first
        assert values == sorted(values)
    elif decode == 'acc5':                                  # mass within 5 m: most first
        assert values == sorted(values, reverse=True) and values[0] <= 1.0
        assert belief.pose_xy[0] < 12.0                    # the wide mode holds more mass
    else:                                                  # the pose, nearest the peak, first
        assert belief.pose_xy[0] > 20.0 and values[1:] == sorted(values[1:], reverse=True)
    assert decode in HYPOTHESIS_VALUES


def test_hypotheses_are_distinct_places_by_default(tiny_checkpoint, monkeypatch):
    """Check the default hypotheses are at least the acc5 radius apart: one broad mode is one."""
    session = LocalizerSession(str(tiny_checkpoint), top_k=5, waypoint_spacing_m=1.0)
    session.set_map(_corridor())
    logits = _peaked(session, [(8.0, 2.5, 3.0, 1.0), (24.0, 2.5, 1.0, 0.3)])
    belief = _with_logits(session, monkeypatch, logits)
    xy = np.array([h[:2] for h in belief.hypotheses])
    gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1))[np.triu_indices(len(xy), 1)]
    assert len(xy) >= 3 and gaps.min() >= 5.0
    assert abs(xy[0, 0] - 8.0) < 2.5 and (np.abs(xy[1:, 0] - 24.0) < 2.5).any()


def test_localize_says_what_the_hypothesis_values_are(tiny_checkpoint, tmp_path):
    """Check dialoc localize names the value its hypotheses are ranked by."""
    from PIL import Image

    from dialoc_ros.localizer.terminal import localize

    image = np.full((60, 120, 3), 255, np.uint8)
    image[0, :] = image[-1, :] = image[:, 0] = image[:, -1] = 0
    Image.fromarray(image).save(tmp_path / 'map.png')
    echo = io.StringIO()
    localize(tmp_path / 'map.png', io.StringIO('Observer: a kitchen\n'), tmp_path / 'out',
             str(tiny_checkpoint), resolution_m=0.1, echo=echo, decode='acc5')
    assert 'ranked by belief mass within 5 m (acc5 decode)' in echo.getvalue()
