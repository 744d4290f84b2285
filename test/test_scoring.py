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

"""Tests of WAY scoring and the chance baselines, against hand-computed values."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from dialoc_ros.data.baselines import baseline_predictions
from dialoc_ros.data.scoring import (
    BeliefDecoder, cmc_curve, format_metrics, heatmap_argmax, nearest_on_grid,
    paired_difference, Prediction, probability_at_pixel, read_predictions,
    score_predictions, snap_heatmap, snap_to_node, summarize_errors, upsample_heatmap,
    write_metrics, write_predictions)
from dialoc_ros.data.way import ScanNodes, WayDataset, WayFormatError
import numpy as np
import pytest


@pytest.fixture
def ds(way: dict[str, Any]) -> WayDataset:
    """Open the fixture dataset."""
    return WayDataset(way['root'])


def _peak(rows: int, cols: int, row: int, col: int) -> np.ndarray:
    heatmap = np.zeros((rows, cols))
    heatmap[row, col] = 1.0
    return heatmap


def _val_seen_predictions(vp: dict[str, str]) -> dict[str, Prediction]:
    """Hand-made valSeen predictions; the expected errors are worked out in the tests."""
    return {
        # gt final A2 (6 m), turns gt A1, A2.
        '201': Prediction(vp['A4'], [vp['A0'], vp['A2']]),
        # gt final B1, turn gt B1.
        '202': Prediction(vp['B0'], [vp['B1']]),
        # gt final B4, turns gt B0, B4 (the trailing Locator message is no turn).
        '203': Prediction(vp['B4'], [vp['B1'], vp['B3']]),
    }


# -- heatmap helpers ------------------------------------------------------------------------

def test_upsample_heatmap_default_shape_is_the_native_map() -> None:
    """Resize to (700, 1200) by default and to any (rows, cols) asked."""
    heatmap = np.random.default_rng(0).random((56, 56))
    assert upsample_heatmap(heatmap).shape == (700, 1200)
    assert upsample_heatmap(heatmap, (455, 780)).shape == (455, 780)


def test_upsample_heatmap_constant_stays_constant() -> None:
    """Keep a constant heatmap constant."""
    out = upsample_heatmap(np.full((7, 5), 0.25))
    np.testing.assert_allclose(out, 0.25)


def test_upsample_heatmap_same_shape_is_identity() -> None:
    """Return the input unchanged when the shape does not change."""
    heatmap = np.arange(12.0).reshape(3, 4)
    np.testing.assert_allclose(upsample_heatmap(heatmap, (3, 4)), heatmap)


def test_upsample_heatmap_2x2_to_4x4_half_pixel() -> None:
    """
    Match the hand-computed half-pixel bilinear result.

    For 2 -> 4 the source positions of the output centres are (i + 0.5) / 2 - 0.5 =
    -0.25, 0.25, 0.75, 1.25, clipped to 0, 0.25, 0.75, 1. With v = [[0, 1], [2, 3]] = 2 r + c
    the output is 2 r' + c' over those positions.
    """
    out = upsample_heatmap(np.array([[0.0, 1.0], [2.0, 3.0]]), (4, 4))
    expected = np.array([[0.0, 0.25, 0.75, 1.0],
                         [0.5, 0.75, 1.25, 1.5],
                         [1.5, 1.75, 2.25, 2.5],
                         [2.0, 2.25, 2.75, 3.0]])
    np.testing.assert_allclose(out, expected)


def test_upsample_heatmap_anisotropic_1d_case() -> None:
    """Resize rows and columns by different factors (1x2 to 1x4 and 2x1 to 4x1)."""
    np.testing.assert_allclose(upsample_heatmap(np.array([[0.0, 4.0]]), (1, 4)),
                               [[0.0, 1.0, 3.0, 4.0]])
    np.testing.assert_allclose(upsample_heatmap(np.array([[0.0], [4.0]]), (4, 1)),
                               [[0.0], [1.0], [3.0], [4.0]])


def test_upsample_heatmap_rejects_bad_input() -> None:
    """Raise on a heatmap that is not a non-empty 2-D array."""
    with pytest.raises(ValueError):
        upsample_heatmap(np.zeros((2, 2, 2)))
    with pytest.raises(ValueError):
        upsample_heatmap(np.zeros((0, 3)))


def test_upsampled_peak_lands_in_its_cell_of_the_native_map() -> None:
    """
    Map a peak in cell (2, 9) of a 7x12 heatmap to rows 200-299, cols 900-999.

    Each cell spans 100 x 100 native pixels; the cell centre is at 249.5, 949.5.
    """
    row, col = heatmap_argmax(upsample_heatmap(_peak(7, 12, 2, 9)))
    assert 200 <= row < 300 and 900 <= col < 1000
    assert row in (249, 250) and col in (949, 950)


def test_heatmap_argmax_is_row_col_and_first_on_ties() -> None:
    """Return (row, col), the first maximum in row-major order on ties."""
    heatmap = np.zeros((3, 4))
    heatmap[2, 1] = 5.0
    assert heatmap_argmax(heatmap) == (2, 1)
    heatmap[1, 3] = 5.0
    heatmap[2, 0] = 5.0
    assert heatmap_argmax(heatmap) == (1, 3)
    assert heatmap_argmax(np.ones((2, 2))) == (0, 0)


def test_snap_to_node_uses_the_requested_floor_only(way: dict[str, Any],
                                                    ds: WayDataset) -> None:
    """Snap to the nearest node of the floor asked, not the nearest overall."""
    vp = way['vp']
    nodes = ds.scan_nodes(way['scan_two'])
    # (340, 300) is 10 px from B1 (floor 0); on floor 1, B3 is 140 px away and B4 220 px.
    assert snap_to_node(nodes, 0, (340, 300)) == vp['B1']
    assert snap_to_node(nodes, 1, (340, 300)) == vp['B3']
    # (200, 300) is the pixel of both B0 (floor 0) and B3 (floor 1).
    assert snap_to_node(nodes, 0, (200, 300)) == vp['B0']
    assert snap_to_node(nodes, 1, (200, 300)) == vp['B3']
    assert snap_to_node(nodes, 1, (390, 0)) == vp['B4']  # 190 px to B3 vs 170 px to B4


def _two_nodes(q_xy: tuple[float, float]) -> ScanNodes:
    """Nodes 'p' at (10, 0) and 'q' at ``q_xy``, both on floor 0."""
    return ScanNodes(scan='hand', viewpoints=('p', 'q'),
                     pixels_xy=np.array([[10.0, 0.0], list(q_xy)]), floors=np.array([0, 0]),
                     geodesic_m=np.array([[0.0, 1.0], [1.0, 0.0]]))


def test_snap_to_node_is_euclidean_in_pixels() -> None:
    """Rank nodes by the Euclidean pixel distance, not the L1 or the max-norm one."""
    # From (0, 0): p is 10 px away; q = (7, 7.5) is 10.26 px (L1 14.5, max-norm 7.5).
    assert snap_to_node(_two_nodes((7.0, 7.5)), 0, (0, 0)) == 'p'
    # q = (6, 6) is 8.49 px away (L1 12, max-norm 6).
    assert snap_to_node(_two_nodes((6.0, 6.0)), 0, (0, 0)) == 'q'
    # A tie goes to the first node.
    assert snap_to_node(_two_nodes((6.0, 8.0)), 0, (0, 0)) == 'p'


def test_snap_to_node_on_the_fixture_line(way: dict[str, Any], ds: WayDataset) -> None:
    """Snap to the nearest node of the line of scan one, x and y together."""
    vp = way['vp']
    nodes = ds.scan_nodes(way['scan_one'])
    # A1 (160, 350) is sqrt(40^2 + 100^2) = 107.7 px away, A2 (220, 350) 102.0 px.
    assert snap_to_node(nodes, 0, (200, 250)) == vp['A2']
    assert snap_to_node(nodes, 0, (189, 350)) == vp['A1']  # 29 px vs 31 px
    assert snap_to_node(nodes, 0, (0, 0)) == vp['A0']


def test_snap_to_node_skips_nodes_without_geodesic_distances(way: dict[str, Any],
                                                             ds: WayDataset) -> None:
    """Never snap to a node missing from geodistance_nodes.json, even on top of it."""
    nodes = ds.scan_nodes(way['scan_one'])
    assert snap_to_node(nodes, 0, way['pixel'][way['unscored']]) == way['vp']['A4']


def test_snap_to_node_raises_for_a_floor_without_nodes(way: dict[str, Any],
                                                       ds: WayDataset) -> None:
    """Raise when the floor has no node with geodesic distances."""
    with pytest.raises(WayFormatError, match='floor 3'):
        snap_to_node(ds.scan_nodes(way['scan_one']), 3, (10, 10))


def test_snap_heatmap_end_to_end(way: dict[str, Any], ds: WayDataset) -> None:
    """
    Upsample, take the argmax and snap on the floor given.

    A 70x120 heatmap has 10 px cells; a peak in cell (30, 35) lands near pixel (355, 305),
    next to B1 on floor 0 and nearest to B3 on floor 1 (about 155 px vs 205 px to B4).
    """
    vp = way['vp']
    nodes = ds.scan_nodes(way['scan_two'])
    heatmap = _peak(70, 120, 30, 35)
    assert snap_heatmap(nodes, 0, heatmap) == vp['B1']
    assert snap_heatmap(nodes, 1, heatmap) == vp['B3']
    # Near A5 (500, 350), which has no geodesic distances: A4 (400, 350) is chosen.
    assert snap_heatmap(ds.scan_nodes(way['scan_one']), 0, _peak(70, 120, 35, 50)) == vp['A4']
    # The same at the LingUNet resolution, with a peak at native pixel ~(560, 300): B4.
    lingunet = _peak(455, 780, int(300 * 455 / 700), int(560 * 780 / 1200))
    assert snap_heatmap(nodes, 1, lingunet) == vp['B4']


def _line_of_nodes() -> ScanNodes:
    """Four nodes on floor 0 along y = 350 at x = 100, 600, 700, 800; 1 m per 100 px."""
    x = np.array([100.0, 600.0, 700.0, 800.0])
    return ScanNodes('line', ('A', 'B', 'C', 'D'), np.stack([x, np.full(4, 350.0)], 1),
                     np.zeros(4, dtype=int), np.abs(x[:, None] - x[None, :]) / 100)


def test_belief_decoders_on_hand_computed_beliefs() -> None:
    """
    Decide by the paper's argmax, the most belief within 5 m, or the least expected error.

    Beliefs A 0.36, B 0.10, C 0.34, D 0.20 (A-B 5 m, B-C 1 m, C-D 1 m). The argmax is A. Within
    5 m: A 0.46, B 1.0, C 0.64, D 0.64, so B. Expected error: A 3.94, B 2.54, C 2.46, D 3.06 m,
    so C.
    """
    nodes = _line_of_nodes()
    heatmap = np.zeros((70, 120))
    for (x, _), p in zip(nodes.pixels_xy, (0.36, 0.10, 0.34, 0.20)):
        heatmap[35, int(x) // 10] = p
    assert BeliefDecoder('argmax')(nodes, 0, heatmap) == 'A'
    assert BeliefDecoder('acc5')(nodes, 0, heatmap) == 'B'
    assert BeliefDecoder('le')(nodes, 0, heatmap) == 'C'
    decoder = BeliefDecoder('le')
    candidates, mass = decoder.node_belief(nodes, 0, heatmap)
    assert list(candidates) == [0, 1, 2, 3]
    assert mass == pytest.approx([0.36, 0.10, 0.34, 0.20])
    # An empty belief is uniform; a node cut off from the rest is a far choice, not a crash.
    assert decoder.node_belief(nodes, 0, np.zeros((70, 120)))[1] == pytest.approx([0.25] * 4)
    cut = ScanNodes('cut', nodes.viewpoints, nodes.pixels_xy, nodes.floors,
                    np.where(np.eye(4, dtype=bool) | (np.arange(4) < 3)[:, None]
                             & (np.arange(4) < 3)[None], nodes.geodesic_m, np.inf))
    assert decoder(cut, 0, heatmap) == 'B'       # D is 12 m (twice the longest) from all
    with pytest.raises(WayFormatError, match='floor 2'):
        decoder(nodes, 2, heatmap)
    with pytest.raises(ValueError, match='mode'):
        BeliefDecoder('mode')


def test_capped_decoder_lies_between_the_mode_and_the_least_expected_error() -> None:
    """
    Decide by the least expected error capped at a distance.

    The beliefs of the test above. Capped at 1 m: A 0.64, B 0.90, C 0.66, D 0.80, so A (the
    mode). At 3 m: A 1.92, B 1.82, C 1.38, D 1.62, so C. Past the longest distance (7 m) the
    cap changes nothing and the rule is le's.
    """
    nodes = _line_of_nodes()
    heatmap = np.zeros((70, 120))
    for (x, _), p in zip(nodes.pixels_xy, (0.36, 0.10, 0.34, 0.20)):
        heatmap[35, int(x) // 10] = p
    assert BeliefDecoder('capped', cap_m=1.0)(nodes, 0, heatmap) == 'A'
    assert BeliefDecoder('capped', cap_m=3.0)(nodes, 0, heatmap) == 'C'
    assert BeliefDecoder('capped', cap_m=7.0)(nodes, 0, heatmap) == 'C'
    assert BeliefDecoder('capped', cap_m=7.0).node_belief(nodes, 0, heatmap)[1] == \
        pytest.approx([0.36, 0.10, 0.34, 0.20])
    with pytest.raises(ValueError, match='cap 0'):
        BeliefDecoder('capped', cap_m=0)


def test_probability_at_pixel() -> None:
    """Read the heatmap cell that holds a native pixel, clamped to the map."""
    probabilities = np.arange(56 * 56, dtype=float).reshape(56, 56) / (56 * 56)
    cell = probabilities.__getitem__
    assert probability_at_pixel(probabilities, (600, 350)) == cell((28, 28))
    # Cells are 1200 / 56 = 21.43 px wide and 700 / 56 = 12.5 px high.
    assert probability_at_pixel(probabilities, (21, 12)) == cell((0, 0))
    assert probability_at_pixel(probabilities, (22, 13)) == cell((1, 1))
    assert probability_at_pixel(probabilities, (21.9, 12.5)) == cell((1, 1))
    assert probability_at_pixel(probabilities, (1199, 699)) == cell((55, 55))
    assert probability_at_pixel(probabilities, (1200, 700)) == cell((55, 55))
    assert probability_at_pixel(probabilities, (-5, -5)) == cell((0, 0))
    small = np.array([[0.1, 0.2], [0.3, 0.4]])
    assert probability_at_pixel(small, (900, 100)) == 0.2
    assert probability_at_pixel(small, (10, 20), shape=(40, 40)) == 0.3


# -- metrics --------------------------------------------------------------------------------

def test_summarize_errors_on_a_hand_list() -> None:
    """Give mean LE 4.8 and Acc@0/3/5/10 of 20/40/60/80 percent for [0, 2, 4, 6, 12]."""
    summary = summarize_errors([0, 2, 4, 6, 12])
    assert summary == {'count': 5, 'le_m': 4.8,
                       'acc_pct': {'0': 20.0, '3': 40.0, '5': 60.0, '10': 80.0}}


def test_summarize_errors_thresholds_are_inclusive() -> None:
    """Count an error equal to k as within k metres."""
    summary = summarize_errors([3.0, 5.0, 10.0])
    assert summary['acc_pct'] == {'0': 0.0, '3': 33.3333, '5': 66.6667, '10': 100.0}
    assert summary['le_m'] == 6.0


def test_summarize_errors_empty() -> None:
    """Report no LE and no accuracy for no errors."""
    assert summarize_errors([]) == {'count': 0, 'le_m': None,
                                    'acc_pct': {'0': None, '3': None, '5': None, '10': None}}


def test_cmc_curve_has_21_monotone_thresholds() -> None:
    """Give Acc@k for k = 0..20, non-decreasing, matching the hand list."""
    curve = cmc_curve([0, 2, 4, 6, 12])
    assert curve['k_m'] == list(range(21))
    assert len(curve['acc_pct']) == 21
    assert all(a <= b for a, b in zip(curve['acc_pct'], curve['acc_pct'][1:]))
    assert curve['acc_pct'][:7] == [20.0, 20.0, 40.0, 40.0, 60.0, 60.0, 80.0]
    assert curve['acc_pct'][11] == 80.0 and curve['acc_pct'][12:] == [100.0] * 9
    for k in (0, 3, 5, 10):
        assert curve['acc_pct'][k] == summarize_errors([0, 2, 4, 6, 12])['acc_pct'][str(k)]
    assert cmc_curve([])['acc_pct'] == [0.0] * 21


def test_paired_difference_on_hand_lists() -> None:
    """Give b minus a per measure; a constant per-episode shift has a zero-width interval."""
    same = paired_difference([3, 6, 8, 11], [3, 6, 8, 11])
    assert same['le_m'] == {'mean': 0.0, 'low': 0.0, 'high': 0.0}
    shifted = paired_difference([3, 6, 8, 11], [1, 4, 6, 9])
    assert shifted['count'] == 4
    assert shifted['le_m'] == {'mean': -2.0, 'low': -2.0, 'high': -2.0}
    assert shifted['acc_pct']['5']['mean'] == 25.0          # 1 of 4 within 5 m, then 2 of 4
    assert shifted['acc_pct']['10']['mean'] == 25.0         # 3 of 4, then 4 of 4
    assert shifted['acc_pct']['0']['mean'] == 0.0


def test_paired_difference_interval_is_seeded_and_excludes_a_real_gain() -> None:
    """Cover the mean, repeat under a seed, and leave out 0 when b gains on half the episodes."""
    a = np.random.default_rng(1).uniform(0, 20, 200)
    b = a - np.tile([1.0, 0.0], 100)
    d = paired_difference(a, b)
    assert d['le_m']['mean'] == -0.5
    assert d['le_m']['low'] < -0.5 < d['le_m']['high'] < 0.0
    assert paired_difference(a, b) == d


@pytest.mark.parametrize('a, b', [([1.0, 2.0], [1.0]), ([], [])])
def test_paired_difference_rejects_unpaired_lists(a: list[float], b: list[float]) -> None:
    """Refuse lists of different lengths, or empty ones."""
    with pytest.raises(ValueError, match='paired errors'):
        paired_difference(a, b)


# -- predictions files ----------------------------------------------------------------------

def test_predictions_round_trip(way: dict[str, Any], tmp_path: Path) -> None:
    """Write and read back predictions, with and without turns, in order."""
    predictions = _val_seen_predictions(way['vp'])
    predictions['202'] = Prediction(way['vp']['B0'])
    path = tmp_path / 'predictions.json'
    write_predictions(path, predictions)
    raw = json.loads(path.read_text(encoding='utf-8'))
    assert list(raw) == ['201', '202', '203']
    assert raw['202'] == {'viewpoint': way['vp']['B0']}
    assert read_predictions(path) == predictions


@pytest.mark.parametrize('text, message', [
    ('{"201": {"viewpoint": "ab"', 'malformed JSON'),
    ('[{"viewpoint": "ab"}]', 'expected an object keyed by episodeId'),
    ('{"201": "ab"}', 'episode 201: expected'),
    ('{"201": {"vp": "ab"}}', 'episode 201: expected'),
    ('{"201": {"viewpoint": 3}}', 'episode 201: expected'),
    ('{"201": {"viewpoint": "ab", "turns": "ab"}}', "episode 201: field 'turns'"),
    ('{"201": {"viewpoint": "ab", "turns": ["ab", 1]}}', "episode 201: field 'turns'"),
])
def test_malformed_predictions(tmp_path: Path, text: str, message: str) -> None:
    """Raise on a malformed predictions file, naming the file and the episode."""
    path = tmp_path / 'predictions.json'
    path.write_text(text, encoding='utf-8')
    with pytest.raises(WayFormatError, match=message) as info:
        read_predictions(path)
    assert 'predictions.json' in str(info.value)


def test_missing_predictions_file(tmp_path: Path) -> None:
    """Raise on a predictions file that does not exist."""
    with pytest.raises(WayFormatError, match='predictions file not found'):
        read_predictions(tmp_path / 'nothing.json')


# -- scoring --------------------------------------------------------------------------------

def test_score_predictions_final_only(way: dict[str, Any], ds: WayDataset) -> None:
    """
    Score final predictions: errors 9, 10, 0 m give LE 6.3333 and Acc@10 100.

    201: A4 vs A2 = 15 - 6 = 9 m; 202: B0 vs B1 = 10 m; 203: B4 vs B4 = 0 m.
    """
    vp = way['vp']
    predictions = {k: Prediction(p.viewpoint) for k, p in _val_seen_predictions(vp).items()}
    metrics = score_predictions(ds, ds.episodes('valSeen'), predictions)
    assert metrics['num_episodes'] == 3
    assert metrics['final'] == {'count': 3, 'le_m': 6.3333,
                                'acc_pct': {'0': 33.3333, '3': 33.3333, '5': 33.3333,
                                            '10': 100.0}}
    assert metrics['cmc']['acc_pct'] == [33.3333] * 9 + [66.6667] + [100.0] * 11
    assert 'per_turn' not in metrics


def test_score_predictions_per_turn(way: dict[str, Any], ds: WayDataset) -> None:
    """
    Score per turn, by dialog length and by turn, against turn and final locations.

    201 (T=2): A0 vs A1 = 3, A2 vs A2 = 0; vs final A2: 6, 0.
    202 (T=1): B1 vs B1 = 0; vs final B1: 0.
    203 (T=2, five messages): B1 vs B0 = 10, B3 vs B4 = 12; vs final B4: 27, 12.
    """
    predictions = _val_seen_predictions(way['vp'])
    confidences = {'201': [0.1, 0.2], '202': [0.5], '203': [0.3, 0.4]}
    metrics = score_predictions(ds, ds.episodes('valSeen'), predictions,
                                confidences=confidences)
    by_length = metrics['per_turn']['by_dialog_length']
    assert list(by_length) == ['1', '2']
    assert by_length['1'] == {'num_episodes': 1, 'le_m': [0.0], 'le_m_vs_final': [0.0],
                              'confidence': [0.5]}
    assert by_length['2'] == {'num_episodes': 2, 'le_m': [6.5, 6.0],
                              'le_m_vs_final': [16.5, 6.0], 'confidence': [0.2, 0.3]}
    by_turn = metrics['per_turn']['by_turn']
    assert [r['turn'] for r in by_turn] == [1, 2]
    # Turn 1 over all three dialogs: [3, 0, 10]; turn 2 over the two with T=2: [0, 12].
    assert by_turn[0]['count'] == 3 and by_turn[0]['le_m'] == 4.3333
    assert by_turn[0]['acc_pct'] == {'0': 33.3333, '3': 66.6667, '5': 66.6667, '10': 100.0}
    assert by_turn[0]['confidence'] == pytest.approx(0.3)
    assert by_turn[1]['count'] == 2 and by_turn[1]['le_m'] == 6.0
    assert by_turn[1]['acc_pct'] == {'0': 50.0, '3': 50.0, '5': 50.0, '10': 50.0}
    assert by_turn[1]['confidence'] == pytest.approx(0.3)
    assert metrics['final']['le_m'] == 6.3333


def test_score_predictions_turn_past_the_recorded_path(way: dict[str, Any],
                                                       ds: WayDataset) -> None:
    """Score a turn without a recorded path against the final location (train 103)."""
    vp = way['vp']
    episodes = [e for e in ds.episodes('train') if e.episode_id == '103']
    # Turn gts A3, A2, then the final A2; predicting A0 each time gives 9, 6, 6 m.
    metrics = score_predictions(ds, episodes, {'103': Prediction(vp['A0'], [vp['A0']] * 3)})
    assert metrics['per_turn']['by_dialog_length']['3']['le_m'] == [9.0, 6.0, 6.0]
    assert metrics['per_turn']['by_dialog_length']['3']['le_m_vs_final'] == [6.0, 6.0, 6.0]


def test_score_predictions_needs_every_episode(way: dict[str, Any], ds: WayDataset) -> None:
    """Raise when an episode of the split has no prediction."""
    predictions = _val_seen_predictions(way['vp'])
    del predictions['202']
    with pytest.raises(WayFormatError, match=r'no prediction for 1 of 3 episodes \(first: 202\)'):
        score_predictions(ds, ds.episodes('valSeen'), predictions)


def test_score_predictions_rejects_extra_episodes(way: dict[str, Any], ds: WayDataset) -> None:
    """Raise on predictions for episodes not in the split."""
    predictions = _val_seen_predictions(way['vp'])
    predictions['301'] = Prediction(way['vp']['B3'])
    with pytest.raises(WayFormatError, match=r'1 predictions for episodes not in the split'):
        score_predictions(ds, ds.episodes('valSeen'), predictions)


@pytest.mark.parametrize('name', ['unscored', 'other_scan', 'unknown'])
def test_score_predictions_rejects_unknown_viewpoints(way: dict[str, Any], ds: WayDataset,
                                                      name: str) -> None:
    """Raise on a viewpoint that is no scored node of the episode's scan."""
    vp = way['vp']
    bad = {'unscored': vp[way['unscored']], 'other_scan': vp['B0'], 'unknown': 'f' * 32}[name]
    predictions = _val_seen_predictions(vp)
    predictions['201'] = Prediction(bad)
    with pytest.raises(WayFormatError, match=rf"episode 201: viewpoint '{bad}' is not a node"):
        score_predictions(ds, ds.episodes('valSeen'), predictions)
    predictions['201'] = Prediction(vp['A0'], [vp['A0'], bad])
    with pytest.raises(WayFormatError, match=rf"episode 201: viewpoint '{bad}'"):
        score_predictions(ds, ds.episodes('valSeen'), predictions)


def test_score_predictions_rejects_wrong_number_of_turns(way: dict[str, Any],
                                                         ds: WayDataset) -> None:
    """Raise when 'turns' does not have one entry per complete dialog turn."""
    vp = way['vp']
    predictions = _val_seen_predictions(vp)
    # 203 has five messages: two turns, not three.
    predictions['203'] = Prediction(vp['B4'], [vp['B1'], vp['B3'], vp['B4']])
    with pytest.raises(WayFormatError,
                       match=r"episode 203: 'turns' has 3 entries, the dialog has 2 turns"):
        score_predictions(ds, ds.episodes('valSeen'), predictions)


def test_score_predictions_refuses_the_test_split(way: dict[str, Any], ds: WayDataset) -> None:
    """Raise when scoring episodes without ground truth."""
    vp = way['vp']
    predictions = {'401': Prediction(vp['A0']), '402': Prediction(vp['B0'])}
    with pytest.raises(WayFormatError, match='episode 401 has no finalLocation'):
        score_predictions(ds, ds.episodes('test'), predictions)


def test_score_predictions_missing_geodesic_pair(way: dict[str, Any]) -> None:
    """Raise when the two nodes have no geodesic distance between them."""
    vp = way['vp']
    path = way['root'] / 'geodistance_nodes.json'
    table = json.loads(path.read_text(encoding='utf-8'))
    del table[way['scan_one']][vp['A2']][vp['A4']]
    path.write_text(json.dumps(table), encoding='utf-8')
    ds = WayDataset(way['root'])
    with pytest.raises(WayFormatError, match='no geodesic distance between'):
        score_predictions(ds, ds.episodes('valSeen'), _val_seen_predictions(vp))


def test_score_predictions_from_a_file(way: dict[str, Any], ds: WayDataset,
                                       tmp_path: Path) -> None:
    """Score predictions read back from a file the same as in memory."""
    path = tmp_path / 'predictions.json'
    write_predictions(path, _val_seen_predictions(way['vp']))
    from_file = score_predictions(ds, ds.episodes('valSeen'), read_predictions(path))
    in_memory = score_predictions(ds, ds.episodes('valSeen'), _val_seen_predictions(way['vp']))
    assert from_file == in_memory


def test_format_and_write_metrics(way: dict[str, Any], ds: WayDataset, tmp_path: Path) -> None:
    """Format metrics as a table with Acc@5 and write metrics.json."""
    metrics = score_predictions(ds, ds.episodes('valSeen'), _val_seen_predictions(way['vp']))
    text = format_metrics(metrics, title='valSeen')
    assert isinstance(text, str)
    assert text.splitlines()[0] == 'valSeen'
    assert 'Acc@5' in text and 'Acc@0' in text and 'LE (m)' in text
    assert '6.33' in text and 'after turn 2' in text and 'T=2' in text
    assert 'Acc@5' in format_metrics({'final': summarize_errors([])})
    path = write_metrics(tmp_path / 'run' / 'eval', metrics)
    assert path == tmp_path / 'run' / 'eval' / 'metrics.json'
    assert json.loads(path.read_text(encoding='utf-8')) == metrics


# -- baselines ------------------------------------------------------------------------------

def _all_ground_truth_episodes(ds: WayDataset) -> list[Any]:
    return (ds.episodes('train', expanded=True) + ds.episodes('valSeen')
            + ds.episodes('valUnseen'))


def test_random_baseline_is_seeded(ds: WayDataset) -> None:
    """Repeat the same draws for a seed and different ones for another seed."""
    episodes = _all_ground_truth_episodes(ds)
    first = baseline_predictions(ds, episodes, 'random', seed=0)
    assert baseline_predictions(ds, episodes, 'random', seed=0) == first
    assert baseline_predictions(ds, episodes, 'random', seed=1) != first


def test_random_baseline_picks_scored_nodes_on_the_true_floor(way: dict[str, Any],
                                                              ds: WayDataset) -> None:
    """Draw every prediction among the scored nodes of the floor given at that turn."""
    episodes = _all_ground_truth_episodes(ds)
    for seed in range(5):
        predictions = baseline_predictions(ds, episodes, 'random', seed=seed)
        assert list(predictions) == [e.episode_id for e in episodes]
        for e in episodes:
            p = predictions[e.episode_id]
            assert len(p.turns) == e.num_turns
            nodes = ds.scan_nodes(e.scan)
            assert nodes.floors[nodes.index[p.viewpoint]] == e.final.floor
            for t, v in enumerate(p.turns):
                assert v in nodes.index
                assert nodes.floors[nodes.index[v]] == e.turn_location(t).floor
        metrics = score_predictions(ds, episodes, predictions)
        assert metrics['num_episodes'] == len(episodes)


def test_center_baseline_snaps_the_map_centre(way: dict[str, Any], ds: WayDataset) -> None:
    """Snap (600, 350) on the true floor: A4 (A5 is unscored), B2 on floor 0, B4 on floor 1."""
    vp = way['vp']
    predictions = baseline_predictions(ds, ds.episodes('valSeen'), 'center')
    assert predictions['201'] == Prediction(vp['A4'], [vp['A4'], vp['A4']])
    assert predictions['202'] == Prediction(vp['B2'], [vp['B2']])
    # Turn 1 of 203 is on floor 0, its final location on floor 1.
    assert predictions['203'] == Prediction(vp['B4'], [vp['B2'], vp['B4']])
    # Final errors: A4 vs A2 = 9, B2 vs B1 = 10, B4 vs B4 = 0.
    metrics = score_predictions(ds, ds.episodes('valSeen'), predictions)
    assert metrics['final']['le_m'] == 6.3333


def test_baselines_on_the_test_split(way: dict[str, Any], ds: WayDataset) -> None:
    """Predict for the test split too, drawing a floor that has scored nodes."""
    episodes = ds.episodes('test')
    for name in ('random', 'center'):
        predictions = baseline_predictions(ds, episodes, name, seed=3)
        assert list(predictions) == ['401', '402']
        for e in episodes:
            p = predictions[e.episode_id]
            assert len(p.turns) == e.num_turns
            assert p.viewpoint in ds.scan_nodes(e.scan).index
    assert baseline_predictions(ds, episodes, 'center')['401'].viewpoint == way['vp']['A4']


def test_unknown_baseline(ds: WayDataset) -> None:
    """Raise on a baseline name that does not exist."""
    with pytest.raises(ValueError, match='baseline'):
        baseline_predictions(ds, ds.episodes('valSeen'), 'oracle')


def test_confidences_must_have_one_value_per_turn(ds: WayDataset) -> None:
    """Refuse per-turn confidences whose length is not the dialog's number of turns."""
    episodes = ds.episodes('valSeen')
    predictions = baseline_predictions(ds, episodes, 'center')
    good = {e.episode_id: [0.5] * e.num_turns for e in episodes}
    metrics = score_predictions(ds, episodes, predictions, confidences=good)
    assert all(row['confidence'] == 0.5 for row in metrics['per_turn']['by_turn'])
    bad = dict(good)
    bad[episodes[0].episode_id] = [0.5] * (episodes[0].num_turns + 1)
    with pytest.raises(WayFormatError, match='confidences'):
        score_predictions(ds, episodes, predictions, confidences=bad)


@pytest.mark.parametrize('grid,shape,count', [((200, 300), (400, 600), 150),
                                              ((7, 9), (30, 41), 5), ((130, 61), (853, 401), 40)])
def test_nearest_on_grid_is_the_nearest_point_first_on_ties(grid, shape, count) -> None:
    """Check each cell's nearest point against the distance per cell and point, ties included."""
    rng = np.random.default_rng(count)
    points = rng.integers(0, min(shape), size=(count, 2)).astype(float)
    points = np.concatenate([points, points[:3]])        # exact twins: the first one wins
    rows, cols = grid
    y, x = np.mgrid[0:rows, 0:cols]
    centres = np.stack([(x.ravel() + 0.5) * shape[1] / cols,
                        (y.ravel() + 0.5) * shape[0] / rows], 1)
    expected = ((centres[:, None] - points[None]) ** 2).sum(-1).argmin(1)
    assert np.array_equal(nearest_on_grid(points, grid, shape), expected)
