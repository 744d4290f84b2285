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

"""The hand-written test dialogs: the bundled file against its benchmark, the control, errors."""

from dataclasses import replace
import json
from pathlib import Path
import subprocess
import sys

from dialoc_ros.cli import main
from dialoc_ros.data.handwritten import (
    BUNDLED, load_dialogs, resolve_dialogs_path, swap_dialogs, swap_pairs)
from dialoc_ros.data.scoring import Prediction, score_predictions
from dialoc_ros.data.synth import dialogs as template
from dialoc_ros.data.synth.generate import generate, PRESETS
from dialoc_ros.data.way import WayDataset, WayFormatError
import pytest

# The benchmark of the bundled file (its README): dialoc synth --seed 17 --preset small
# --val-unseen-buildings 8 --val-unseen-episodes 120.
SEED = 17
CONFIG = replace(PRESETS['small'], val_unseen_buildings=8, val_unseen_episodes=120)


@pytest.fixture(scope='module')
def seed17(tmp_path_factory) -> Path:
    """Generate the seed-17 benchmark the bundled dialogs were written for (a few seconds)."""
    root = tmp_path_factory.mktemp('seed17') / 'synth'
    generate(root, seed=SEED, config=CONFIG, progress=False)
    return root


@pytest.fixture(scope='module')
def episodes(seed17):
    """Load and check the bundled file against the fresh benchmark."""
    return load_dialogs('handwritten', WayDataset(seed17), 'valUnseen')


def test_loader_is_data_layer():
    """Check the loader imports neither torch nor rclpy."""
    code = ('import sys, dialoc_ros.data.handwritten; '
            'print(sorted(m for m in ("torch", "rclpy") if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=Path(__file__).resolve().parents[1])
    assert out.stdout.strip() == '[]'


def test_bundled_file_validates_against_its_benchmark(seed17, episodes):
    """Check the file covers every unseen building of seed 17 with at least 32 varied episodes."""
    dataset = WayDataset(seed17)
    unseen = {e.scan for e in dataset.episodes('valUnseen')}
    assert len(episodes) >= 32
    assert {e.scan for e in episodes} == unseen and len(unseen) == 8
    assert all(e.episode_id.startswith('hw-') for e in episodes)
    generated = {e.episode_id for s in ('train', 'valSeen', 'valUnseen', 'test')
                 for e in dataset.episodes(s)}
    assert not generated & {e.episode_id for e in episodes}
    assert {e.num_turns for e in episodes} == {1, 2, 3, 4, 5}
    assert sum(any(len(steps) > 1 for steps in e.detailed_nav_path) for e in episodes) >= 5
    assert {len(dataset.floors(e.scan)) for e in episodes} == {1, 2}
    assert resolve_dialogs_path('handwritten') == BUNDLED and BUNDLED.is_file()


def test_ground_truth_viewpoints_exist(seed17, episodes):
    """Check every location after every turn is a scored node of its scan, on its floor."""
    dataset = WayDataset(seed17)
    for e in episodes:
        nodes = dataset.scan_nodes(e.scan)
        for t in range(e.num_turns):
            location = e.turn_location(t)
            i = nodes.index[location.viewpoint]
            assert nodes.floors[i] == location.floor
            assert tuple(nodes.pixels_xy[i]) == pytest.approx(location.pixel_xy, abs=1.0)
        assert e.turn_location(e.num_turns - 1).viewpoint == e.final.viewpoint


def test_scored_as_any_split(seed17, episodes):
    """Check the episodes score as usual: the ground truth itself is exact at every turn."""
    truth = {e.episode_id: Prediction(e.final.viewpoint,
                                      [e.turn_location(t).viewpoint for t in range(e.num_turns)])
             for e in episodes}
    metrics = score_predictions(WayDataset(seed17), episodes, truth)
    assert metrics['num_episodes'] == len(episodes)
    assert metrics['final']['le_m'] == 0.0
    assert all(row['le_m'] == 0.0 for row in metrics['per_turn']['by_turn'])


def test_dialogs_avoid_the_template_questions(episodes):
    """Check no message is one of the generator's fixed questions or closings."""
    def norm(text: str) -> str:
        return ''.join(c for c in text.lower() if c.isalpha() or c == ' ').strip()

    fixed = {norm(q) for q in template.OPEN_Q + template.CLOSING}
    fixed |= {norm(q) for questions in template.QUESTIONS.values() for q in questions}
    assert not [m for e in episodes for m in e.dialog if norm(m) in fixed]


def test_swap_is_a_deterministic_derangement_within_buildings(seed17, episodes):
    """Check each dialog comes from another spot of the same building, once, always the same."""
    pairs = swap_pairs(episodes)
    by_id = {e.episode_id: e for e in episodes}
    assert sorted(pairs) == sorted(pairs.values()) == sorted(by_id)
    for recipient, donor in pairs.items():
        assert recipient != donor
        assert by_id[recipient].scan == by_id[donor].scan
        assert by_id[recipient].final.viewpoint != by_id[donor].final.viewpoint
    assert swap_pairs(list(reversed(episodes))) == pairs
    swapped = swap_dialogs(episodes)
    assert swap_dialogs(episodes) == swapped
    for e, s in zip(episodes, swapped):
        donor = by_id[pairs[e.episode_id]]
        assert (s.episode_id, s.scan, s.final) == (e.episode_id, e.scan, e.final)
        assert s.dialog == donor.dialog and s.dialog != e.dialog
        assert len(s.detailed_nav_path) == s.num_turns == donor.num_turns
        assert s.turn_location(s.num_turns - 1) == e.turn_location(e.num_turns - 1)
        assert s.turn_location(0).viewpoint in {e.turn_location(t).viewpoint
                                                for t in range(e.num_turns)}
    truth = {s.episode_id: Prediction(s.final.viewpoint, [s.final.viewpoint] * s.num_turns)
             for s in swapped}
    assert score_predictions(WayDataset(seed17), swapped, truth)['final']['le_m'] == 0.0


def test_swap_needs_two_spots_per_building(episodes):
    """Check a building with a single episode cannot be swapped, and the error names it."""
    lonely = [e for e in episodes if e.scan != episodes[0].scan] + [episodes[0]]
    with pytest.raises(ValueError, match=episodes[0].scan):
        swap_pairs(lonely)


def _corrupt(records: list[dict], case: str) -> str:
    """Break the first episode of ``records`` in one way; return the field the error must name."""
    first = records[0]
    if case == 'scan':
        first['scanName'] = 'notAScan123'
        return 'scanName'
    if case == 'viewpoint':
        first['finalLocation']['viewPoint'] = '0' * 32
        return 'finalLocation'
    if case == 'turns':
        first['detailedNavPath'] = first['detailedNavPath'][:-1]
        return 'detailedNavPath'
    if case == 'floor':
        first['finalLocation']['floor'] = 7
        return 'finalLocation'
    if case == 'missing':
        del first['finalLocation']
        return 'finalLocation'
    if case == 'type':
        first['dialogArray'] = 'hello'
        return 'dialogArray'
    raise ValueError(case)


@pytest.mark.parametrize('case', ['scan', 'viewpoint', 'turns', 'floor', 'missing', 'type'])
def test_malformed_file_gives_one_clear_error_line(seed17, tmp_path, case):
    """Check each kind of broken episode fails with one line naming file, episode and field."""
    records = json.loads(BUNDLED.read_text(encoding='utf-8'))
    field = _corrupt(records, case)
    path = tmp_path / 'broken.json'
    path.write_text(json.dumps(records), encoding='utf-8')
    with pytest.raises(WayFormatError) as error:
        load_dialogs(path, WayDataset(seed17), 'valUnseen')
    message = str(error.value)
    assert '\n' not in message
    assert str(path) in message and records[0]['episodeId'] in message and field in message


def test_a_train_building_is_refused(seed17, tmp_path):
    """Check an episode placed in a building of another split is refused for valUnseen."""
    dataset = WayDataset(seed17)
    train = dataset.episodes('train')[0]
    record = json.loads(BUNDLED.read_text(encoding='utf-8'))[0]
    record['scanName'] = train.scan
    path = tmp_path / 'train_building.json'
    path.write_text(json.dumps([record]), encoding='utf-8')
    with pytest.raises(WayFormatError, match='scanName.*another split'):
        load_dialogs(path, dataset, 'valUnseen')


def test_not_json_gives_one_line(seed17, tmp_path):
    """Check a file that is not JSON names itself and the position."""
    path = tmp_path / 'cut.json'
    path.write_text(BUNDLED.read_text(encoding='utf-8')[:500], encoding='utf-8')
    with pytest.raises(WayFormatError, match='malformed JSON') as error:
        load_dialogs(path, WayDataset(seed17))
    assert '\n' not in str(error.value) and str(path) in str(error.value)


def test_eval_on_the_dialogs_and_the_control(seed17, tiny_checkpoint, tmp_path, capsys):
    """Check dialoc eval --dialogs --swap-dialogs scores the file's episodes, and its errors."""
    # One run (the control): without --swap-dialogs the same path runs on the loaded episodes.
    # --limit keeps it short: the swap is made over the whole file, then the first 6 are run.
    common = ['--checkpoint', str(tiny_checkpoint), '--data', str(seed17), '--split',
              'valUnseen', '--cache', str(tmp_path / 'cache'), '--device', 'cpu', '--quiet']
    ids = [r['episodeId'] for r in json.loads(BUNDLED.read_text(encoding='utf-8'))]
    out = tmp_path / 'swapped'
    assert main(['eval', *common, '--dialogs', 'handwritten', '--swap-dialogs', '--limit', '6',
                 '--out', str(out)]) == 0
    predictions = json.loads((out / 'predictions.json').read_text())
    record = json.loads((out / 'dialogs.json').read_text())
    assert sorted(predictions) == ids[:6]
    assert record['swapped'] and record['num_episodes'] == len(ids)
    assert record['dialog_from'] == swap_pairs(load_dialogs(BUNDLED, WayDataset(seed17)))
    assert json.loads((out / 'metrics.json').read_text())['num_episodes'] == 6
    capsys.readouterr()
    assert main(['eval', *common, '--swap-dialogs', '--out', str(tmp_path / 'x')]) == 2
    assert '--dialogs' in capsys.readouterr().err
    bad = tmp_path / 'bad.json'
    bad.write_text('[{"episodeId": "hw-x", "scanName": "nope", "dialogArray": ["a", "b"]}]')
    assert main(['eval', *common, '--dialogs', str(bad), '--out', str(tmp_path / 'y')]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'hw-x' in err and 'scanName' in err


SEED70 = Path(__file__).resolve().parents[1] / 'dialoc_ros/data/handwritten/seed70'
TRAIN_BUILDINGS_70 = {'0eT059YchVQ', '70OduK9HYZY', 'A3yQnVNMCpp'}


def test_seed70_files_validate_and_keep_their_split(tmp_path):
    """Check the three authors' files against a fresh seed-70 root and the fixed split."""
    root = tmp_path / 'synth70'
    generate(root, seed=70, config=replace(PRESETS['small'], val_unseen_buildings=9,
                                           val_unseen_episodes=300), progress=False)
    dataset = WayDataset(root)
    truth = {e.episode_id: e for e in dataset.episodes('valUnseen')}
    seen: set[str] = set()
    for author in (1, 2, 3):
        for part in ('train', 'test'):
            loaded = load_dialogs(SEED70 / f'author{author}_{part}.json', dataset, 'valUnseen')
            assert len(loaded) == (11 if part == 'train' else 21)
            assert all((e.scan in TRAIN_BUILDINGS_70) == (part == 'train') for e in loaded)
            for e in loaded:          # the generated episode's own spot, the observer stays
                assert e.final == truth[e.episode_id].final
                assert {loc.viewpoint for turn in e.detailed_nav_path for loc in turn} == \
                    {e.final.viewpoint}
            ids = {e.episode_id for e in loaded}
            assert not ids & seen
            seen |= ids
    assert len(seen) == 96
