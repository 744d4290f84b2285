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

"""The ``dialoc`` command: help, synth, baseline, score, show, demo, and its errors."""

import json
from pathlib import Path
import subprocess
import sys

from dialoc_ros.cli import build_parser, main
import pytest

SUBCOMMANDS = ('synth', 'score', 'baseline', 'show', 'train', 'pretrain', 'room-reader', 'eval',
               'tables', 'localize', 'bag', 'demo')


def _dialoc() -> list[str]:
    script = Path(sys.executable).parent / 'dialoc'
    return [str(script)] if script.exists() else [sys.executable, '-m', 'dialoc_ros.cli']


@pytest.fixture(scope='module')
def tiny(tmp_path_factory) -> Path:
    """Generate a tiny benchmark through the command line."""
    root = tmp_path_factory.mktemp('cli') / 'synth'
    assert main(['synth', '--out', str(root), '--preset', 'tiny', '--seed', '4', '--quiet']) == 0
    return root


def test_help_of_every_subcommand():
    """Check the console script and each subcommand answer --help."""
    out = subprocess.run(_dialoc() + ['--help'], capture_output=True, text=True, check=True)
    for name in SUBCOMMANDS:
        assert name in out.stdout
        sub = subprocess.run(_dialoc() + [name, '--help'], capture_output=True, text=True,
                             check=True)
        assert 'usage: dialoc ' + name in sub.stdout
    assert set(SUBCOMMANDS) <= set(build_parser()._subparsers._group_actions[0].choices)


def test_synth_refuses_a_non_empty_folder(tiny, capsys):
    """Check synth does not write over an existing dataset without --force."""
    assert main(['synth', '--out', str(tiny), '--preset', 'tiny', '--quiet']) == 2
    assert 'not empty' in capsys.readouterr().err


def test_synth_overrides_the_preset(tmp_path, capsys):
    """Check a size knob overrides the preset and a bad one is refused."""
    root = tmp_path / 'd'
    assert main(['synth', '--out', str(root), '--preset', 'tiny', '--test-episodes', '3',
                 '--quiet']) == 0
    assert len(json.loads((root / 'way_splits' / 'test_data.json').read_text())) == 3
    assert main(['synth', '--out', str(tmp_path / 'e'), '--preset', 'tiny',
                 '--train-episodes', '0', '--quiet']) == 2
    assert 'train_episodes' in capsys.readouterr().err


def test_baseline_then_score_agree(tiny, tmp_path, capsys):
    """Check the baseline writes both files and scoring its predictions gives its metrics."""
    out = tmp_path / 'rand'
    assert main(['baseline', 'random', '--data', str(tiny), '--split', 'valUnseen',
                 '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'Acc@5' in printed and 'after turn 1' in printed
    metrics = json.loads((out / 'metrics.json').read_text())
    assert main(['score', '--data', str(tiny), '--split', 'valUnseen', '--predictions',
                 str(out / 'predictions.json'), '--out', str(tmp_path / 'scored')]) == 0
    rescored = json.loads((tmp_path / 'scored' / 'metrics.json').read_text())
    assert rescored['final'] == metrics['final']
    assert rescored['per_turn'] == metrics['per_turn']
    assert len(rescored['cmc']['acc_pct']) == 21


def test_baseline_on_test_split_writes_predictions_only(tiny, tmp_path):
    """Check the test split (no ground truth) still gets a submission file."""
    out = tmp_path / 'center_test'
    assert main(['baseline', 'center', '--data', str(tiny), '--split', 'test',
                 '--out', str(out)]) == 0
    assert (out / 'predictions.json').is_file() and not (out / 'metrics.json').exists()


def test_score_errors_name_the_input(tiny, tmp_path, capsys):
    """Check bad predictions, splits and roots fail with a message, not a traceback."""
    bad = tmp_path / 'bad.json'
    bad.write_text('{"1": {"viewpoint": ')
    args = ['score', '--data', str(tiny), '--split', 'valSeen', '--out', str(tmp_path / 'o')]
    assert main(args + ['--predictions', str(bad)]) == 2
    assert str(bad) in capsys.readouterr().err
    assert main(args + ['--predictions', str(tmp_path / 'missing.json')]) == 2
    assert 'not found' in capsys.readouterr().err
    bad.write_text('{"no-such-episode": {"viewpoint": "x"}}')
    assert main(args + ['--predictions', str(bad)]) == 2
    assert 'no prediction for' in capsys.readouterr().err
    assert main(['score', '--data', str(tiny), '--split', 'nosplit', '--predictions', str(bad),
                 '--out', str(tmp_path / 'o')]) == 2
    assert main(['baseline', 'random', '--data', str(tmp_path / 'nowhere'), '--split',
                 'valSeen', '--out', str(tmp_path / 'o')]) == 2
    assert 'dataset root not found' in capsys.readouterr().err


def test_show_draws_an_episode(tiny, tmp_path):
    """Check the episode figure is written as a PNG."""
    from PIL import Image

    out = tmp_path / 'fig.png'
    assert main(['show', '--data', str(tiny), '--split', 'valSeen', '--out', str(out)]) == 0
    with Image.open(out) as image:
        assert image.width > 1000 and image.height > 350


def test_demo_replays_bags(tiny, tmp_path, tiny_checkpoint, capsys):
    """Check the main job replays a folder of bags and refuses an empty one."""
    from dialoc_ros.ros.bags import convert

    convert(tiny, 'valSeen', tmp_path / 'bags', limit=1, progress=False)
    assert main(['demo', '--bags', str(tmp_path / 'bags'), '--checkpoint', str(tiny_checkpoint),
                 '--out', str(tmp_path / 'demo'), '--quiet']) == 0
    assert 'after turn 1' in capsys.readouterr().out
    assert (tmp_path / 'demo' / 'results.json').is_file()
    (tmp_path / 'empty').mkdir()
    assert main(['demo', '--bags', str(tmp_path / 'empty'), '--quiet']) == 2
    assert 'no episode bags' in capsys.readouterr().err


def test_localize_reads_turns_from_stdin(tiny, tmp_path, tiny_checkpoint):
    """Check dialoc localize on a WAY floor plan and on a map_server YAML, turns on stdin."""
    from dialoc_ros.data.way import WayDataset

    ds = WayDataset(tiny)
    scan = ds.scans[0]
    plan = ds.map_path(scan, 0)
    yaml_map = ds.map_path(scan, 0, 'occupancy').with_suffix('.yaml')
    outputs = {}
    for map_path in (plan, yaml_map):
        out = tmp_path / map_path.suffix[1:]
        result = subprocess.run(
            _dialoc() + ['localize', '--map', str(map_path), '--checkpoint',
                         str(tiny_checkpoint), '--out', str(out)],
            input='Locator: hi\\nObserver: a bedroom\n\n   \nObserver: next to the bed\n',
            capture_output=True, text=True, timeout=120)
        assert result.returncode == 0, result.stderr[-2000:]
        assert 'turn 1: pose x=' in result.stdout and 'turn 2: pose' in result.stdout
        assert 'skipped: empty turn' in result.stdout and '2 turns applied' in result.stdout
        assert sorted(p.name for p in out.glob('*.png')) == ['turn_01.png', 'turn_02.png']
        outputs[map_path.suffix] = result.stdout
    # A WAY floor plan brings its scale and its navigation nodes as waypoints.
    assert f'{len(ds.scan_nodes(scan).on_floor(0))} waypoints' in outputs['.png']
    bad = subprocess.run(_dialoc() + ['localize', '--map', str(tmp_path / 'none.yaml'),
                                      '--checkpoint', str(tiny_checkpoint)],
                         input='', capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and 'map file not found' in bad.stderr


def test_split_choices_and_usage_errors_exit_2(tiny, capsys):
    """Check a split outside the choices is a usage error (exit 2) that lists the splits."""
    assert main(['score', '--data', str(tiny), '--split', 'nosplit', '--predictions', 'p.json',
                 '--out', 'o']) == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'nosplit'" in err and 'valUnseen' in err
    assert main(['--help']) == 0


def test_shared_options_have_one_default():
    """Check --device, --checkpoint and --quiet read the same on every command that has them."""
    parser = build_parser()
    cases = [['eval', '--data', 'd', '--split', 'valSeen', '--out', 'o'],
             ['train', '--data', 'd', '--out', 'o'],
             ['tables', '--data', 'd', '--runs', 'r', '--out', 'o'],
             ['localize', '--map', 'm.yaml']]
    for argv in cases:
        args = parser.parse_args(argv)
        assert args.device == 'auto', argv
        assert getattr(args, 'checkpoint', 'default') == 'default'
    assert parser.parse_args(['bag', 'replay', 'b', '--quiet']).quiet


def test_show_without_dialog(tiny, tmp_path):
    """Check --no-dialog draws the same maps with the dialog text left out (a shorter picture)."""
    from PIL import Image

    args = ['show', '--data', str(tiny), '--split', 'valSeen', '--out']
    assert main(args + [str(tmp_path / 'with.png')]) == 0
    assert main(args + [str(tmp_path / 'without.png'), '--no-dialog']) == 0
    with Image.open(tmp_path / 'with.png') as a, Image.open(tmp_path / 'without.png') as b:
        assert a.width == b.width and b.height < a.height


def test_baseline_random_mean_over_seeds(tiny, tmp_path, capsys):
    """Check --seeds N runs N seeds and writes their mean; center refuses --seeds."""
    out = tmp_path / 'seeds'
    assert main(['baseline', 'random', '--data', str(tiny), '--split', 'valUnseen',
                 '--out', str(out), '--seed', '3', '--seeds', '3']) == 0
    assert 'mean of 3 seeds (3..5)' in capsys.readouterr().out
    runs = [json.loads((out / f'seed_{s}' / 'metrics.json').read_text()) for s in (3, 4, 5)]
    mean = json.loads((out / 'metrics.json').read_text())
    assert mean['seeds'] == [3, 4, 5]
    expected = sum(r['final']['le_m'] for r in runs) / 3
    assert mean['final']['le_m'] == pytest.approx(expected, abs=1e-4)
    assert mean['final']['count'] == runs[0]['final']['count']
    assert len(mean['per_turn']['by_turn']) == len(runs[0]['per_turn']['by_turn'])
    assert main(['baseline', 'center', '--data', str(tiny), '--split', 'valUnseen',
                 '--out', str(tmp_path / 'c'), '--seeds', '2']) == 2
    assert 'only random takes --seeds' in capsys.readouterr().err


def test_eval_episodes_selects_and_refuses_unknown_ids(tiny, tmp_path, tiny_checkpoint, capsys):
    """Check dialoc eval --episodes scores just those episodes and names an unknown id."""
    from dialoc_ros.data.way import WayDataset

    ids = [e.episode_id for e in WayDataset(tiny).episodes('valSeen')][1:3]
    out = tmp_path / 'ev'
    base = ['eval', '--checkpoint', str(tiny_checkpoint), '--data', str(tiny), '--split',
            'valSeen', '--device', 'cpu', '--cache', str(tmp_path / 'cache'), '--quiet']
    assert main(base + ['--out', str(out), '--episodes', *ids]) == 0
    assert sorted(json.loads((out / 'predictions.json').read_text())) == sorted(ids)
    assert json.loads((out / 'metrics.json').read_text())['num_episodes'] == 2
    assert main(base + ['--out', str(tmp_path / 'ev2'), '--episodes', ids[0], 'nope']) == 2
    assert '--episodes: nope not in valSeen' in capsys.readouterr().err


def test_text_cache_dir_is_documented_not_the_working_folder(monkeypatch, tmp_path):
    """Check the text cache resolves to the argument, $DIALOC_CACHE_DIR, XDG, then ~/.cache."""
    from dialoc_ros.model.text import text_cache_dir

    monkeypatch.delenv('DIALOC_CACHE_DIR', raising=False)
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'xdg'))
    assert text_cache_dir() == tmp_path / 'xdg' / 'dialoc_ros'
    monkeypatch.delenv('XDG_CACHE_HOME')
    monkeypatch.setenv('HOME', str(tmp_path / 'home'))
    assert text_cache_dir() == tmp_path / 'home' / '.cache' / 'dialoc_ros'
    monkeypatch.setenv('DIALOC_CACHE_DIR', str(tmp_path / 'env'))
    assert text_cache_dir() == tmp_path / 'env'
    assert text_cache_dir(tmp_path / 'arg') == tmp_path / 'arg'
    assert build_parser().parse_args(['train', '--data', 'd', '--out', 'o']).cache is None


def test_building_the_parser_stays_light():
    """Check dialoc --help imports neither torch, rclpy nor scipy (heavy imports are lazy)."""
    code = ('import sys; from dialoc_ros.cli import build_parser; build_parser(); '
            'print(sorted(m for m in ("torch", "rclpy", "scipy") if m in sys.modules))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=300)
    assert out.stdout.strip() == '[]'
