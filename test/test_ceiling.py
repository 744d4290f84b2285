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

"""The benchmark's facts, the oracle ceiling and the figures read against it."""

import json
from pathlib import Path
import shutil

from dialoc_ros.cli import main
from dialoc_ros.data.ceiling import (
    ceiling_report, format_ceiling, found_then_lost, medoid, oracle_predictions)
from dialoc_ros.data.facts import BenchmarkFacts, FactsMissing
from dialoc_ros.data.scoring import EpisodeScore, score_episodes
from dialoc_ros.data.way import WayDataset
import numpy as np
import pytest


def test_every_turns_consistent_set_holds_the_observer(tiny_synth):
    """Check the generator's facts: the true spot is in each turn's consistent set."""
    dataset = WayDataset(tiny_synth)
    for split in ('train', 'valSeen', 'valUnseen'):
        facts = BenchmarkFacts(tiny_synth, split)
        episodes = dataset.episodes(split)
        assert {e.episode_id for e in episodes} == set(facts.turns)
        for e in episodes:
            turns = facts.turns[e.episode_id]
            assert len(turns) == e.num_turns
            for t, turn in enumerate(turns):
                truth = e.turn_location(t)
                assert truth.viewpoint in turn.consistent
                assert truth.viewpoint in facts.consistent_on_floor(e.episode_id, t,
                                                                    truth.floor)
                assert turn.facts and all(isinstance(f[0], str) for f in turn.facts)


def test_medoid_is_the_least_total_distance(tiny_synth):
    """Check the medoid against a brute-force sum of geodesic distances."""
    dataset = WayDataset(tiny_synth)
    scan = dataset.scans[0]
    nodes = dataset.scan_nodes(scan)
    vps = [nodes.viewpoints[i] for i in nodes.on_floor(int(nodes.floors[0]))][:7]
    totals = [sum(nodes.geodesic_m[nodes.index[a], nodes.index[b]] for b in vps) for a in vps]
    assert medoid(nodes, vps) == vps[int(np.argmin(totals))]


def test_oracle_beats_chance_and_reads_only_facts(tiny_synth, tmp_path):
    """Check the oracle baseline's command, its per-turn output and its refusal without facts."""
    out = tmp_path / 'oracle'
    assert main(['baseline', 'oracle', '--data', str(tiny_synth), '--split', 'valUnseen',
                 '--out', str(out)]) == 0
    oracle = json.loads((out / 'metrics.json').read_text())
    assert main(['baseline', 'random', '--data', str(tiny_synth), '--split', 'valUnseen',
                 '--out', str(tmp_path / 'random')]) == 0
    chance = json.loads((tmp_path / 'random' / 'metrics.json').read_text())
    assert oracle['final']['acc_pct']['5'] > chance['final']['acc_pct']['5']
    assert oracle['per_turn']['by_turn'][0]['count'] == oracle['num_episodes']
    bare = tmp_path / 'bare'
    shutil.copytree(tiny_synth, bare, ignore=shutil.ignore_patterns('facts'))
    assert main(['baseline', 'oracle', '--data', str(bare), '--split', 'valUnseen',
                 '--out', str(tmp_path / 'x')]) == 2
    with pytest.raises(FactsMissing, match='no facts/valUnseen_facts.json'):
        BenchmarkFacts(bare, 'valUnseen')


def test_the_oracle_scores_its_own_ceiling(tiny_synth):
    """Check the report: the oracle's own predictions reach 100 % of the ceiling."""
    dataset = WayDataset(tiny_synth)
    facts = BenchmarkFacts(tiny_synth, 'valUnseen')
    episodes = dataset.episodes('valUnseen')
    report = ceiling_report(dataset, episodes, oracle_predictions(dataset, episodes, facts),
                            facts)
    assert report['share_of_ceiling'] == 1.0
    assert report['per_turn']['acc5_pct'] == report['per_turn']['ceiling_acc5_pct']
    rooms = report['by_location']
    assert rooms['room']['episodes'] + rooms['hallway']['episodes'] == len(episodes)
    assert 0 <= report['right_room_pct'] <= report['right_room_type_pct'] <= 100
    assert all(v['turns'] > 0 for v in report['acc5_change_by_fact'].values())


def test_found_then_lost_by_hand(tiny_synth):
    """Check the count on hand-made errors: found at turn 1, lost at turn 3 without a walk."""
    facts = BenchmarkFacts(tiny_synth, 'valUnseen')
    ids = [k for k, v in facts.turns.items() if len(v) >= 3 and not v[2].moved][:1]
    assert ids, 'the tiny benchmark has a three-turn episode without a walk at turn 3'
    scores = [EpisodeScore(ids[0], 3, 9.0, [2.0, 4.0, 9.0], [0, 0, 0]),
              EpisodeScore('never found', 2, 9.0, [8.0, 9.0], [0, 0])]
    result = found_then_lost(scores, facts)
    assert result == {'found': 1, 'lost': 1, 'lost_without_move': 1, 'lost_pct': 100.0}


def test_predictions_do_not_depend_on_the_facts(tiny_synth, tiny_checkpoint, tmp_path):
    """Check eval writes the same predictions with and without facts/, and the report with."""
    bare = tmp_path / 'bare'
    shutil.copytree(tiny_synth, bare, ignore=shutil.ignore_patterns('facts'))
    outs = []
    for root, name in ((tiny_synth, 'with'), (bare, 'without')):
        out = tmp_path / name
        assert main(['eval', '--checkpoint', str(tiny_checkpoint), '--data', str(root),
                     '--split', 'valUnseen', '--out', str(out), '--quiet',
                     '--cache', str(tmp_path / 'cache'), '--decode', 'acc5']) == 0
        outs.append(out)
    assert (outs[0] / 'predictions.json').read_text() == \
        (outs[1] / 'predictions.json').read_text()
    with_facts = json.loads((outs[0] / 'metrics.json').read_text())
    assert 'ceiling' in with_facts and 0 <= with_facts['ceiling']['share_of_ceiling']
    assert (outs[0] / 'ceiling_per_turn.png').stat().st_size > 1000
    assert 'ceiling' not in json.loads((outs[1] / 'metrics.json').read_text())


def test_facts_of_another_format_are_refused(tiny_synth, tmp_path):
    """Check a facts file of another format names the file and the expected format."""
    root = tmp_path / 'root'
    shutil.copytree(tiny_synth, root)
    path = Path(root) / 'facts' / 'valUnseen_facts.json'
    path.write_text(json.dumps({'format': 'other', 'episodes': {}}))
    with pytest.raises(ValueError, match='valUnseen_facts.json: expected "format"'):
        BenchmarkFacts(root, 'valUnseen')


def test_several_decodes_share_one_pass(tiny_synth, tiny_checkpoint, tmp_path):
    """Check evaluate with several rules writes one folder each, argmax as a lone run would."""
    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.evaluate import evaluate

    model, config, _ = checkpoint.load(tiny_checkpoint)
    both = evaluate(model, config, tiny_synth, 'valUnseen', tmp_path / 'all', figures=False,
                    cache_dir=tmp_path, progress=False, decode=['argmax', 'acc5'])
    alone = evaluate(model, config, tiny_synth, 'valUnseen', tmp_path / 'one', figures=False,
                     cache_dir=tmp_path, progress=False, decode='acc5')
    assert set(both) == {'argmax', 'acc5'}
    assert (tmp_path / 'all' / 'acc5' / 'predictions.json').read_text() == \
        (tmp_path / 'one' / 'predictions.json').read_text()
    assert both['acc5']['final'] == alone['final']


def test_the_ceiling_with_the_floor_unknown(tiny_synth, tiny_checkpoint, tmp_path):
    """Check the all-floors oracle answers the whole set's medoid and eval --floors all uses it."""
    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.evaluate import evaluate

    dataset = WayDataset(tiny_synth)
    facts = BenchmarkFacts(tiny_synth, 'valUnseen')
    episodes = dataset.episodes('valUnseen')
    given = oracle_predictions(dataset, episodes, facts)
    every = oracle_predictions(dataset, episodes, facts, 'all')
    spans = 0
    for e in episodes:
        nodes = dataset.scan_nodes(e.scan)
        for t, turn in enumerate(facts.turns[e.episode_id]):
            levels = {facts.rooms[e.scan][vp].floor for vp in turn.consistent}
            spans += len(levels) > 1
            answer = every[e.episode_id].turns[t]
            assert answer == medoid(nodes, [v for v in turn.consistent if v in nodes.index])
            if levels == {e.turn_location(t).floor}:
                assert answer == given[e.episode_id].turns[t]
    assert spans, 'the tiny benchmark has a turn whose consistent set spans two floors'
    with pytest.raises(ValueError, match="floors 'some': expected given or all"):
        oracle_predictions(dataset, episodes, facts, 'some')
    model, config, _ = checkpoint.load(tiny_checkpoint)
    metrics = evaluate(model, config, tiny_synth, 'valUnseen', tmp_path / 'all', figures=False,
                       cache_dir=tmp_path, progress=False, decode='acc5', floors='all')
    oracle = score_episodes(dataset, episodes, every, 'oracle')
    acc = round(100.0 * float(np.mean([s.error_m <= 5.0 for s in oracle])), 2)
    assert metrics['ceiling']['floors'] == 'all'
    assert metrics['ceiling']['ceiling_acc5_pct'] == acc
    assert 'floor unknown' in format_ceiling(metrics['ceiling'])
