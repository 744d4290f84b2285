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

"""The benchmark command runs end to end on a tiny model (figures, not timed assertions)."""

import json

from dialoc_ros.bench import bench_model, format_bench
from dialoc_ros.cli import main
import pytest


def test_bench_model_shapes(tiny_checkpoint, text_encoder):
    """Check every dialog length gets an incremental and a recompute timing."""
    from dialoc_ros.model import checkpoint

    model, _, _ = checkpoint.load(tiny_checkpoint)
    figures = bench_model(model, text_encoder, max_turns=3, repeats=1)
    assert [r['turns'] for r in figures['per_length']] == [1, 2, 3]
    assert all(r['incremental']['median_ms'] > 0 and r['ratio'] > 0
               for r in figures['per_length'])
    parts = figures['turn_parts']
    assert parts['text_layers'] == text_encoder.layers == 6
    assert parts['text_encoding']['median_ms'] > 0 and parts['state_update']['median_ms'] > 0


def test_bench_command(tiny_checkpoint, tmp_path, capsys, monkeypatch):
    """Check dialoc bench prints the tables and writes the JSON."""
    import dialoc_ros.bench as bench_module

    real = bench_module.bench_model
    monkeypatch.setattr(bench_module, 'bench_model',
                        lambda m, t, max_turns=12, repeats=5: real(m, t, 2, 1))
    out = tmp_path / 'bench.json'
    assert main(['bench', '--checkpoint', str(tiny_checkpoint), '--node-turns', '5',
                 '--repeats', '1', '--json', str(out)]) == 0
    figures = json.loads(out.read_text())
    assert figures['node']['turns'] == 5 and figures['node']['node_peak_rss_mb'] > 50
    assert figures['first_turn']['first_map_ms'] > 0 and figures['first_turn']['first_turn_ms'] > 0
    steps = figures['training_step']['steps']
    precisions = ['fp32', 'bf16'] if figures['machine']['native_bf16'] else ['fp32']
    assert [(r['encoder'], r['precision']) for r in steps] == [
        (e, p) for e in ('fine-tuned', 'frozen', 'cached') for p in precisions]
    assert all(r['median_ms'] > 0 and r['samples_per_s'] > 0 for r in steps)
    assert figures['training_step']['padding']['ratio'] > 1.0
    printed = capsys.readouterr().out
    assert 'node end to end' in printed and 'map encoder frozen' in printed
    assert 'a fresh process: its first map taken in' in printed
    assert 'a turn: text encoding (6 layers)' in printed
    assert 'incremental' in format_bench(figures)


def test_bench_training_needs_no_weights_file(tmp_path):
    """Check the training-step timing ignores the weight files a checkpoint names."""
    from dataclasses import replace

    from dialoc_ros.bench import bench_training
    from dialoc_ros.model.config import preset

    gone = tmp_path / 'gone'
    config = replace(preset('test').model, vit_weights=str(gone / 'vit.pt'), room_facts=True,
                     room_types=True, room_reader=str(gone / 'reader.pt'), room_objects=True,
                     room_object_reader=str(gone / 'objects.pt'))
    figures = bench_training(config, batch=2, turns=2, tokens=4, repeats=1)
    assert {r['encoder'] for r in figures['steps']} == {'fine-tuned', 'frozen', 'cached'}


def test_turn_padding_against_a_hand_computed_case():
    """Check the expected longest dialog of a batch: one dialog is its mean, two by hand."""
    from dialoc_ros.bench import turn_padding
    from dialoc_ros.data.synth.dialogs import TURN_COUNT_P

    one = turn_padding(1)
    assert one['random_batches'] == pytest.approx(one['bucketed']) and one['ratio'] == 1.0
    two = sum(max(a, b) * pa * pb for a, pa in TURN_COUNT_P.items()
              for b, pb in TURN_COUNT_P.items())
    assert turn_padding(2)['random_batches'] == pytest.approx(two, abs=1e-3)


def test_percentile_is_nearest_rank():
    """Check p95 is an observed value, the largest of a few, never below the median."""
    from dialoc_ros.data.timing import percentile

    assert percentile([3.0, 1.0], 95) == 3.0
    assert percentile(list(range(1, 201)), 95) == 190
    assert percentile([5.0], 50) == 5.0


def test_benchmark_grid_from_a_map_server_yaml(tmp_path):
    """Check --map reads a map_server map: its cells, resolution and origin, row 0 on top."""
    import numpy as np
    from PIL import Image

    from dialoc_ros.bench import benchmark_grid

    grey = np.full((30, 40), 254, np.uint8)
    grey[0, :] = 0                                   # an occupied top row
    grey[-1, :] = 205                                # an unknown bottom row
    Image.fromarray(grey).save(tmp_path / 'map.pgm')
    (tmp_path / 'map.yaml').write_text('image: map.pgm\nresolution: 0.05\n'
                                       'origin: [-1.0, 2.0, 0.0]\nnegate: 0\n')
    values, resolution, origin = benchmark_grid(tmp_path / 'map.yaml')
    assert values.shape == (30, 40) and resolution == 0.05 and origin[:2] == (-1.0, 2.0)
    assert (values[0] == 100).all() and (values[-1] == -1).all() and (values[15] == 0).all()
    synthetic, res, _ = benchmark_grid()
    assert synthetic.shape == (400, 600) and res == 0.05


def test_session_benchmark_and_confidence_calibration(tiny_synth, tiny_checkpoint, tmp_path):
    """Check both map styles with and without free space, and the reliability plot, run."""
    from dialoc_ros.bench import bench_session, calibration_table

    figures = bench_session(str(tiny_checkpoint), tiny_synth, limit=2,
                            out=tmp_path / 'calibration.png')
    assert set(figures['runs']) == {f'{style}/{free}' for style in ('floorplan', 'occupancy')
                                    for free in ('free_space', 'unrestricted')}
    for run in figures['runs'].values():
        assert run['final']['count'] == 2 and run['final']['le_m'] >= 0
        assert 0.0 < run['belief_on_free_space'] <= 1.0
    rows = figures['confidence_calibration']
    assert sum(r['turns'] for r in rows) >= 2 and (tmp_path / 'calibration.png').is_file()
    table = calibration_table([(0.05, True), (0.07, False), (0.95, True), (1.0, True)], bins=10)
    assert table == [{'bin': [0.0, 0.1], 'turns': 2, 'confidence': 0.06, 'acc5_pct': 50.0},
                     {'bin': [0.9, 1.0], 'turns': 2, 'confidence': 0.975, 'acc5_pct': 100.0}]
