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

"""The belief over every floor: floor words, floor mass, and evaluation with the floor unknown."""

from dataclasses import replace
import json
import math

from dialoc_ros.data.floors import (
    floor_log_likelihood, floor_mentions, FloorMass, observer_text,
    RULED_OUT_LIKELIHOOD)
import numpy as np
import pytest
import torch


@pytest.mark.parametrize('turn, levels, allowed', [
    ("Observer: i'm upstairs", [0, 1], {1}),
    ('I am on the ground floor.', [0, 1], {0}),
    ('Observer: I am downstairs. The room contains a pink bed.', [0, 1], {0}),
    ('upper floor', [0, 1], {1}),
    ("I'm not upstairs", [0, 1], {0}),
    ('i am on the second floor', [0, 1], {1}),
    ('level 2, by the lifts', [0, 1, 2, 3], {1, 2}),   # British or American count
    ('the top floor', [0, 1, 2], {2}),
    ('down in the basement', [-1, 0, 1], {-1}),
])
def test_floor_words_allow_the_floors_they_name(turn, levels, allowed):
    """Check the words people use for floors, numbered ones allowing both counts."""
    assert floor_mentions(turn, levels) == allowed


@pytest.mark.parametrize('turn, levels', [
    ('Locator: are you upstairs or downstairs?\nObserver: I see a sofa.', [0, 1]),
    ('there is a rug on the ground', [0, 1]),
    ('the floor is wooden', [0, 1]),
    ('first floor', [0, 1]),                  # ground or the one above: says nothing here
    ('the basement door', [0, 1]),            # no basement in this building
    ("i'm upstairs", [0]),                    # one floor: nothing to choose
])
def test_floor_words_that_say_nothing_here(turn, levels):
    """Check that questions, other senses of the words and impossible floors give nothing."""
    assert floor_mentions(turn, levels) is None
    assert not floor_log_likelihood(turn, levels).any()


def test_observer_text_keeps_only_the_observers_lines():
    """Check that the locator's question is not read as the observer's answer."""
    turn = 'Locator: upstairs?\nObserver: no, a kitchen\nwith a sink'
    assert observer_text(turn) == 'no, a kitchen\nwith a sink'
    assert observer_text('just words') == 'just words'


def test_floor_mass_sums_evidence_and_words():
    """Check that the map's evidence accumulates and a named floor moves the mass."""
    mass = FloorMass([0, 1])
    assert mass.probabilities.tolist() == [0.5, 0.5]
    p = mass.add_turn([0.0, math.log(3.0)], 'Observer: a bedroom')
    assert p == pytest.approx([0.25, 0.75]) and mass.picked == 1 and not mass.named
    p = mass.add_turn([0.0, 0.0], 'Observer: I am on the ground floor.')
    expected = np.array([1.0, 3.0 * RULED_OUT_LIKELIHOOD])
    assert p == pytest.approx(expected / expected.sum()) and mass.picked == 0 and mass.named
    mass.add_turn([float('nan'), 0.0])          # a floor whose map gave nothing keeps its mass
    assert mass.probabilities == pytest.approx(expected / expected.sum())
    mass.reset()
    assert mass.probabilities.tolist() == [0.5, 0.5] and not mass.named
    with pytest.raises(ValueError, match='the 2 floors'):
        mass.add_turn([0.0])
    with pytest.raises(ValueError, match='repeat'):
        FloorMass([0, 0])


def log_marginal(belief_log: np.ndarray, evidence_log: np.ndarray) -> float:
    """Return log Z = logsumexp(B_t) - logsumexp(B_t - E_t) in numpy, the reference."""
    b = np.asarray(belief_log, dtype=np.float64).ravel()
    prior = b - np.asarray(evidence_log, dtype=np.float64).ravel()
    return float(np.logaddexp.reduce(b) - np.logaddexp.reduce(prior))


def test_static_filter_marginals_sum_to_the_dialogs_marginal_likelihood():
    """With no motion the turns' log Z sum to log mean_x exp(sum_t E_t(x)), as Bayes says."""
    from dialoc_ros.model.floors import turn_log_evidence

    torch.manual_seed(0)
    evidence = torch.randn(2, 3, 4, 5) * 2
    beliefs = evidence.cumsum(1)                 # B_t = B_{t-1} + E_t, B_0 = 0
    per_turn = turn_log_evidence(beliefs, evidence)
    total = beliefs[:, -1].flatten(1).logsumexp(-1) - math.log(20)
    assert per_turn.sum(1) == pytest.approx(total, abs=1e-5)
    assert per_turn[0, 1].item() == pytest.approx(
        log_marginal(beliefs[0, 1].numpy(), evidence[0, 1].numpy()), abs=1e-5)
    # Without evidence the heatmap's level is the floor's log mass: its changes sum to it.
    assert turn_log_evidence(beliefs, None).sum(1) == pytest.approx(
        beliefs[:, -1].flatten(1).logsumexp(-1), abs=1e-5)


@pytest.fixture(scope='module')
def bayes_checkpoint(tmp_path_factory):
    """Save an untrained Bayes-filter model of the test preset (its evidence is what is read)."""
    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.config import preset
    from dialoc_ros.model.factory import build_model

    torch.manual_seed(0)
    config = preset('test')
    config = replace(config, model=replace(config.model, accumulate='bayes', motion_kernel=3))
    path = tmp_path_factory.mktemp('ckpt') / 'bayes.pt'
    checkpoint.save(path, build_model(config.model), config)
    return path


def test_eval_with_the_floor_unknown(bayes_checkpoint, tiny_synth, tmp_path):
    """Check --floors all: a floor report, every picked floor the building's, one-floor same."""
    from dialoc_ros.cli import main
    from dialoc_ros.data.way import WayDataset

    runs = {}
    for floors in ('given', 'all'):
        out = tmp_path / floors
        assert main(['eval', '--checkpoint', str(bayes_checkpoint), '--data', str(tiny_synth),
                     '--split', 'valUnseen', '--out', str(out), '--cache', str(tmp_path / 'c'),
                     '--decode', 'acc5', '--floors', floors, '--quiet', '--device', 'cpu']) == 0
        runs[floors] = (json.loads((out / 'metrics.json').read_text()),
                        json.loads((out / 'predictions.json').read_text()))
    dataset = WayDataset(tiny_synth)
    episodes = dataset.episodes('valUnseen')
    several = [e for e in episodes if len(dataset.floors(e.scan)) > 1]
    assert several and len(several) < len(episodes)     # the tiny preset has both kinds
    report = runs['all'][0]['floors']
    assert report['multi_floor']['episodes'] == len(several)
    assert report['named']['episodes'] + report['not_named']['episodes'] == len(several)
    assert 0 <= report['multi_floor']['picked_floor_pct'] <= 100
    assert 'floors' not in runs['given'][0]
    nodes = {e.scan: dataset.node_pixels(e.scan) for e in episodes}
    for e in episodes:
        given, unknown = runs['given'][1][e.episode_id], runs['all'][1][e.episode_id]
        assert all(nodes[e.scan][vp].floor in dataset.floors(e.scan) for vp in unknown['turns'])
        if len(dataset.floors(e.scan)) == 1:            # nothing to choose: the same answers
            assert unknown == given


def test_joint_floor_pick_weighs_each_floors_share_by_its_score():
    """Check pick_floor: the likeliest floor, or the most belief within 5 m over the building."""
    from dialoc_ros.data.floors import pick_floor

    shares, scores = [0.55, 0.45], [0.2, 0.9]     # a likelier floor whose belief is spread out
    assert pick_floor(shares, scores, 'likeliest') == 0
    assert pick_floor(shares, scores, 'joint') == 1
    assert pick_floor([0.5, 0.5], [0.3, 0.3], 'joint') == 0       # a tie: the lower floor
    with pytest.raises(ValueError, match='floor pick'):
        pick_floor(shares, scores, 'peak')


def test_eval_with_the_joint_floor_pick(bayes_checkpoint, tiny_synth, tmp_path, capsys):
    """Check --floor-pick joint: the report names it; without acc5 it ends in one line."""
    from dialoc_ros.cli import main

    args = ['eval', '--checkpoint', str(bayes_checkpoint), '--data', str(tiny_synth),
            '--split', 'valUnseen', '--cache', str(tmp_path / 'c'), '--floors', 'all',
            '--floor-pick', 'joint', '--quiet', '--device', 'cpu']
    assert main(args + ['--out', str(tmp_path / 'j'), '--decode', 'acc5']) == 0
    report = json.loads((tmp_path / 'j' / 'metrics.json').read_text())['floors']
    assert report['pick'] == 'joint' and 0 <= report['multi_floor']['picked_floor_pct'] <= 100
    assert main(args + ['--out', str(tmp_path / 'a'), '--decode', 'argmax']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and '--floor-pick joint' in err[0]


def _floor_map(wall_col: int):
    from dialoc_ros.localizer.maps import from_occupancy

    values = np.zeros((60, 100), np.int8)
    values[0, :] = values[-1, :] = values[:, 0] = values[:, -1] = 100
    values[10:50, wall_col] = 100                  # floors differ by an inner wall
    return from_occupancy(values.ravel(), 100, 60, 0.1, (0.0, 0.0, 0.0))


@pytest.fixture
def building(bayes_checkpoint):
    """Open a two-floor session on the untrained Bayes checkpoint, floors ground and first."""
    from dialoc_ros.localizer.floors import MultiFloorSession
    from dialoc_ros.localizer.session import LocalizerSession

    session = LocalizerSession(str(bayes_checkpoint), waypoint_spacing_m=1.0)
    floors = MultiFloorSession(session, ['ground', 'first'])
    floors.set_map('ground', _floor_map(30))
    floors.set_map('first', _floor_map(70))
    return floors


def test_building_belief_matches_the_evaluations_floor_mass(building):
    """Check the session's floor shares equal those of the model run over each floor's map."""
    from dialoc_ros.model.data import normalise, resize_map
    from dialoc_ros.model.floors import turn_log_evidence

    turns = ['Locator: hi\nObserver: a bed by the window', 'Observer: a red sofa']
    for text in turns:
        belief = building.add_turn(text)
    assert belief.turn == 2 and set(belief.shares) == {'ground', 'first'}
    assert sum(belief.shares.values()) == pytest.approx(1.0)
    ground = building['ground']
    features = [ground.text([t], 100) for t in turns]
    n = max(f.shape[1] for f, _ in features)
    texts = torch.zeros(2, 2, n, features[0][0].shape[2])
    masks = torch.zeros(2, 2, n, dtype=torch.bool)
    for i, (f, m) in enumerate(features):
        texts[:, i, :f.shape[1]], masks[:, i, :m.shape[1]] = f[0], m[0]
    size = ground.model.input_hw
    images = torch.cat([normalise(resize_map(building[name].map.rgb, size)[None])
                        for name in ('ground', 'first')])
    with torch.no_grad():
        logits, evidence = ground.model(images, texts, masks, with_evidence=True)
    total = turn_log_evidence(logits, evidence).sum(1).numpy()
    expected = np.exp(total - total.max()) / np.exp(total - total.max()).sum()
    assert [belief.shares['ground'], belief.shares['first']] == pytest.approx(expected, abs=1e-4)
    assert belief.floor == ('ground' if expected[0] >= expected[1] else 'first')
    assert belief.picked is belief.beliefs[belief.floor]
    assert np.allclose(belief.beliefs['first'].probabilities,
                       torch.softmax(logits[1, -1].flatten(), 0).view_as(logits[1, -1]).numpy(),
                       atol=1e-5)


def test_building_joint_pick_answers_where_share_times_confidence_is_highest(bayes_checkpoint):
    """Check MultiFloorSession(pick='joint'): the floor of the largest share x confidence."""
    from dialoc_ros.localizer.floors import MultiFloorSession
    from dialoc_ros.localizer.session import LocalizerSession

    session = LocalizerSession(str(bayes_checkpoint), waypoint_spacing_m=1.0)
    with pytest.raises(ValueError, match='floor pick'):
        MultiFloorSession(session, ['ground', 'first'], pick='peak')
    floors = MultiFloorSession(session, ['ground', 'first'], pick='joint')
    floors.set_map('ground', _floor_map(30))
    floors.set_map('first', _floor_map(70))
    for text in ('Observer: a bed by the window', 'Observer: a red sofa'):
        belief = floors.add_turn(text)
        joint = {n: belief.shares[n] * belief.beliefs[n].confidence for n in belief.shares}
        assert belief.floor == max(joint, key=lambda n: (joint[n], n == 'ground'))


def test_a_turn_naming_the_floor_moves_the_belief(building):
    """Check that 'upstairs' and then 'ground floor' move the picked floor each time."""
    building.add_turn('Observer: a bed')
    before = building.last.shares['first']
    up = building.add_turn("Locator: which floor?\nObserver: i'm upstairs")
    assert up.floor == 'first' and up.shares['first'] > before and up.named
    assert up.picked.pose_xy[0] > 0 and building.turns == 2
    for _ in range(2):
        down = building.add_turn('Observer: sorry, I am on the ground floor.')
    assert down.floor == 'ground' and down.shares['ground'] > 0.9
    building.reset()
    assert building.turns == 0 and building.last is None and not building.mass.named


def test_building_needs_every_floors_map(bayes_checkpoint):
    """Check a turn before a floor's map names that floor, and an unknown floor is refused."""
    from dialoc_ros.localizer.floors import MultiFloorSession
    from dialoc_ros.localizer.maps import MapError
    from dialoc_ros.localizer.session import LocalizerSession

    floors = MultiFloorSession(LocalizerSession(str(bayes_checkpoint)), ['ground', 'first'])
    floors.set_map('ground', _floor_map(30))
    with pytest.raises(MapError, match='missing: first'):
        floors.add_turn('Observer: a bed')
    with pytest.raises(KeyError, match='the floors are ground, first'):
        floors.set_map('roof', _floor_map(30))
    with pytest.raises(ValueError, match='distinct'):
        MultiFloorSession(LocalizerSession(str(bayes_checkpoint)), ['a', 'a'])
