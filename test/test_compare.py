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

"""The paired comparison of two prediction files, on hand-made predictions."""

import json
from pathlib import Path

from dialoc_ros.data.compare import compare_runs, format_comparison
from dialoc_ros.data.way import WayDataset, WayFormatError
import pytest


def _write(path: Path, predictions: dict[str, str]) -> Path:
    path.write_text(json.dumps({k: {'viewpoint': v} for k, v in predictions.items()}))
    return path


def test_compare_pairs_shared_episodes(tiny_synth: Path, tmp_path: Path):
    dataset = WayDataset(tiny_synth)
    episodes = dataset.episodes('valUnseen')
    truth = {e.episode_id: e.final.viewpoint for e in episodes}
    far = {}
    for e in episodes:       # the waypoint farthest from the truth, along the graph
        nodes = dataset.scan_nodes(e.scan)
        i = nodes.viewpoints.index(e.final.viewpoint)
        far[e.episode_id] = nodes.viewpoints[int(nodes.geodesic_m[i].argmax())]
    a = _write(tmp_path / 'a.json', far)
    half = dict(list(truth.items())[: len(truth) // 2])
    b = _write(tmp_path / 'b.json', half)     # b predicted only half, each one exactly
    result = compare_runs(dataset, 'valUnseen', a, b, rounds=200)
    assert result['count'] == len(half)
    assert result['b_acc_pct']['0'] == 100.0
    d = result['b_minus_a']['acc_pct']['0']
    assert d['mean'] == 100.0 and d['low'] == d['high'] == 100.0
    assert result['b_minus_a']['le_m']['mean'] < 0
    text = format_comparison(result)
    assert f'{len(half)} episodes of valUnseen in common' in text
    assert 'b - a: Acc@5' in text


def test_compare_refuses_foreign_or_disjoint(tiny_synth: Path, tmp_path: Path):
    dataset = WayDataset(tiny_synth)
    episodes = dataset.episodes('valUnseen')
    first = {episodes[0].episode_id: episodes[0].final.viewpoint}
    second = {episodes[1].episode_id: episodes[1].final.viewpoint}
    a = _write(tmp_path / 'a.json', first)
    with pytest.raises(WayFormatError, match='no episode of valUnseen in common'):
        compare_runs(dataset, 'valUnseen', a, _write(tmp_path / 'b.json', second))
    with pytest.raises(WayFormatError, match='not in valUnseen'):
        compare_runs(dataset, 'valUnseen', a, _write(tmp_path / 'c.json', {'nope': 'x'}))


def test_compare_command(tiny_synth: Path, tmp_path: Path, capsys):
    """Check ``dialoc compare`` prints the pair and writes JSON; disjoint runs get one line."""
    from dialoc_ros.cli import main

    episodes = WayDataset(tiny_synth).episodes('valUnseen')
    truth = {e.episode_id: e.final.viewpoint for e in episodes}
    a = _write(tmp_path / 'a.json', truth)
    assert main(['compare', '--data', str(tiny_synth), str(a), str(a),
                 '--out', str(tmp_path / 'c.json')]) == 0
    assert f'{len(truth)} episodes of valUnseen in common' in capsys.readouterr().out
    assert json.loads((tmp_path / 'c.json').read_text())['b_minus_a']['acc_pct']['5']['mean'] == 0
    first = _write(tmp_path / 'f.json', {episodes[0].episode_id: episodes[0].final.viewpoint})
    second = _write(tmp_path / 's.json', {episodes[1].episode_id: episodes[1].final.viewpoint})
    assert main(['compare', '--data', str(tiny_synth), str(first), str(second)]) == 2
    assert 'no episode of valUnseen in common' in capsys.readouterr().err
