"""The ``dialoc`` command: help, synth, baseline, score, show, demo, and its errors."""

import json
from pathlib import Path
import subprocess
import sys

from dialoc_ros.cli import build_parser, main
import pytest

SUBCOMMANDS = ('synth', 'score', 'baseline', 'show', 'train', 'pretrain', 'eval', 'tables',
               'localize', 'bag', 'demo')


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
