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

"""Facts that no longer fit their dialogs, and dialoc coop's timing line and decode default."""

import inspect
import json
from pathlib import Path
import shutil

from dialoc_ros.cli import build_parser, main
from dialoc_ros.data.ceiling import oracle_predictions
from dialoc_ros.data.facts import BenchmarkFacts
from dialoc_ros.data.way import WayDataset
from dialoc_ros.localizer import DEFAULT_DECODE
from dialoc_ros.localizer.coop import play
import pytest

SPLIT = 'valUnseen'


def _edited_root(tiny_synth: Path, root: Path, how: str) -> str:
    """
    Copy the tiny benchmark and make one multi-turn episode's dialog disagree with its facts.

    ``cut``: the dialog loses its last turn; ``longer``: it gains one; ``missing``: the facts
    lose the episode. The walk (detailedNavPath) follows the dialog, so the WAY reader has
    nothing to say. Returns the episode's id.
    """
    shutil.copytree(tiny_synth, root)
    path = root / 'way_splits' / f'{SPLIT}_data.json'
    records = json.loads(path.read_text())
    record = next(r for r in records if len(r['dialogArray']) >= 6)
    if how == 'cut':
        record['dialogArray'] = record['dialogArray'][:-2]
        record['detailedNavPath'] = record['detailedNavPath'][:-1]
    elif how == 'longer':
        record['dialogArray'] += ['anything else near you?', 'a window on my left']
        record['detailedNavPath'].append([])
    else:
        facts_path = root / 'facts' / f'{SPLIT}_facts.json'
        facts = json.loads(facts_path.read_text())
        del facts['episodes'][record['episodeId']]
        facts_path.write_text(json.dumps(facts))
    path.write_text(json.dumps(records))
    return record['episodeId']


@pytest.mark.parametrize('how', ['cut', 'longer', 'missing'])
def test_eval_skips_the_ceiling_when_the_facts_do_not_fit(how, tiny_synth, tiny_checkpoint,
                                                          tmp_path, capsys):
    """Check eval still scores, and says in one line why there is no ceiling report."""
    # Two rules share the beliefs (and the facts): still one line.
    decodes = ['argmax', 'acc5'] if how == 'longer' else ['acc5']
    root = tmp_path / 'root'
    episode_id = _edited_root(tiny_synth, root, how)
    other = next(e.episode_id for e in WayDataset(tiny_synth).episodes(SPLIT)
                 if e.episode_id != episode_id)
    out = tmp_path / 'out'
    capsys.readouterr()
    assert main(['eval', '--checkpoint', str(tiny_checkpoint), '--data', str(root),
                 '--split', SPLIT, '--out', str(out), '--cache', str(tmp_path / 'cache'),
                 '--episodes', episode_id, other, '--decode', *decodes, '--quiet']) == 0
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    line = lines[0]
    assert 'no ceiling report' in line and f'{SPLIT}_facts.json' in line
    assert f'episode {episode_id} ' in line
    turns = len(BenchmarkFacts(tiny_synth, SPLIT).turns[episode_id])
    if how == 'cut':
        assert f'{turns - 1} turns in its dialog, {turns} in the facts' in line
    elif how == 'longer':
        assert f'{turns + 1} turns in its dialog, {turns} in the facts' in line
    else:
        assert 'is not in it' in line
    for where in ([out] if len(decodes) == 1 else [out / d for d in decodes]):
        metrics = json.loads((where / 'metrics.json').read_text())
        assert 'ceiling' not in metrics and metrics['num_episodes'] == 2
        assert sorted(json.loads((where / 'predictions.json').read_text())) == \
            sorted([episode_id, other])


def test_eval_prints_no_ceiling_block_for_a_cut_dialog(tiny_synth, tiny_checkpoint, tmp_path,
                                                       capsys):
    """Check the printed evaluation has its metrics and no ceiling lines (not --quiet)."""
    root = tmp_path / 'root'
    episode_id = _edited_root(tiny_synth, root, 'cut')
    capsys.readouterr()
    assert main(['eval', '--checkpoint', str(tiny_checkpoint), '--data', str(root),
                 '--split', SPLIT, '--out', str(tmp_path / 'out'), '--cache',
                 str(tmp_path / 'cache'), '--episodes', episode_id]) == 0
    captured = capsys.readouterr()
    assert 'Acc@5' in captured.out and 'LE (m)' in captured.out
    assert 'consistent-set medoid' not in captured.out         # format_ceiling's first line
    assert 'per turn, ceiling' not in captured.out
    assert sum('no ceiling report' in line for line in captured.err.splitlines()) == 1


def test_the_oracle_refuses_facts_that_do_not_fit(tiny_synth, tmp_path):
    """Check the oracle baseline names the episode and both turn counts, no IndexError."""
    root = tmp_path / 'root'
    episode_id = _edited_root(tiny_synth, root, 'longer')
    dataset = WayDataset(root)
    with pytest.raises(ValueError, match=f'episode {episode_id} has') as error:
        oracle_predictions(dataset, dataset.episodes(SPLIT), BenchmarkFacts(root, SPLIT))
    assert type(error.value).__name__ == 'FactsMismatch' and '\n' not in str(error.value)
    assert BenchmarkFacts(tiny_synth, SPLIT).mismatch(WayDataset(tiny_synth).episodes(SPLIT)) \
        is None


def test_coop_decodes_as_the_node_by_default():
    """Check dialoc coop and play() take the node's decode rule unless told otherwise."""
    args = build_parser().parse_args(['coop', '--data', 'd', '--out', 'o'])
    assert args.decode == DEFAULT_DECODE
    assert inspect.signature(play).parameters['decode'].default == DEFAULT_DECODE


def test_coop_without_the_chooser_prints_no_timing(tiny_synth, tiny_checkpoint, tmp_path,
                                                   capsys):
    """Check the dataset and random policies alone print no 'None ms' (nothing was timed)."""
    out = tmp_path / 'coop'
    capsys.readouterr()
    assert main(['coop', '--data', str(tiny_synth), '--split', SPLIT, '--turns', '1',
                 '--limit', '1', '--checkpoint', str(tiny_checkpoint), '--out', str(out),
                 '--policy', 'dataset', 'random', '--quiet']) == 0
    printed = capsys.readouterr().out
    assert 'None' not in printed and ' ms ' not in printed
    assert f'{DEFAULT_DECODE} decode' in printed
    chooser = next(line for line in printed.splitlines() if line.startswith('chooser:'))
    assert 's per map' in chooser
    assert json.loads((out / 'metrics.json').read_text())['decode'] == DEFAULT_DECODE
