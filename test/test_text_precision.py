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

"""The int8 text encoder: features close to fp32's, one line for a bad precision, the flags."""

import io
import json

from dialoc_ros.cli import main
import pytest

TURNS = ['Locator: what do you see around you?\nObserver: i am in a bedroom, there is a red bed '
         'and a plant in the corner, the window is on my left',
         'Observer: i am in a kitchen next to the fridge',
         'Locator: which room are you in?\nObserver: a small bathroom with a blue towel',
         'Observer: a long hallway in front of me and a door on my right',
         'upstairs']


@pytest.fixture(scope='module')
def int8_encoder():
    """Load MiniLM with the int8 one-turn pass once for this module."""
    from dialoc_ros.model.text import TextEncoder

    return TextEncoder(precision='int8')


def test_int8_features_close_to_fp32(text_encoder, int8_encoder):
    """Check each token's int8 feature points where fp32's does (cosine), turn by turn."""
    import torch

    for text in TURNS:
        exact, mask = text_encoder([text], 40)
        rough, rough_mask = int8_encoder([text], 40)
        assert rough.shape == exact.shape and torch.equal(rough_mask, mask)
        cosine = torch.nn.functional.cosine_similarity(exact[0], rough[0], dim=-1)
        assert cosine.min() > 0.99 and cosine.mean() > 0.995, text
        assert not torch.equal(exact, rough)          # it is quantised, not the fp32 pass
    # A batch is encoded turn by turn, as a session does: the same features.
    batch, batch_mask = int8_encoder(TURNS, 40)
    for i, text in enumerate(TURNS):
        one, _ = int8_encoder([text], 40)
        n = one.shape[1]
        assert batch_mask[i].sum() == n and torch.equal(batch[i, :n], one[0])


def test_int8_encoder_is_its_own(text_encoder, int8_encoder):
    """Check the precision is in the fingerprint, gives() and shared()'s key."""
    from dialoc_ros.model.text import TextEncoder

    assert int8_encoder.precision == 'int8' and text_encoder.precision == 'fp32'
    assert int8_encoder.runtime == 'onnxruntime' and text_encoder.runtime == 'torch'
    assert int8_encoder.fingerprint == text_encoder.fingerprint + '_int8_sq0.5_ort'
    torch_int8 = TextEncoder.shared(precision='int8', runtime='torch')
    assert torch_int8.fingerprint == text_encoder.fingerprint + '_int8_sq0.5'
    assert int8_encoder.gives('', 0) and int8_encoder.gives('', 0, 'int8')
    assert not int8_encoder.gives('', 0, 'fp32') and not text_encoder.gives('', 0, 'int8')
    shared = TextEncoder.shared(precision='int8')
    assert shared.precision == 'int8' and TextEncoder.shared(precision='int8') is shared
    assert TextEncoder.shared() is not shared and torch_int8 is not shared


def test_a_bad_precision_is_one_line(tiny_checkpoint, capsys):
    """Check the encoder, the session, the node and the CLI each name the bad precision."""
    from dialoc_ros.localizer.session import LocalizerSession
    from dialoc_ros.model.text import check_text_precision, TextEncoder
    from dialoc_ros.ros.localizer_node import parameter_problem

    for make in (lambda: TextEncoder(precision='fp16'), lambda: check_text_precision('fp16'),
                 lambda: LocalizerSession(str(tiny_checkpoint), text_precision='fp16')):
        with pytest.raises(ValueError) as info:
            make()
        assert str(info.value) == "text precision 'fp16': expected one of fp32, int8"
    assert parameter_problem('text_precision', 'fp16') == \
        "text_precision: 'fp16' is not one of fp32, int8"
    assert parameter_problem('text_precision', 'int8') is None
    assert main(['eval', '--checkpoint', str(tiny_checkpoint), '--data', 'nowhere', '--split',
                 'valUnseen', '--out', 'x', '--text-precision', 'fp16']) == 2
    error = [line for line in capsys.readouterr().err.splitlines() if 'error' in line]
    assert len(error) == 1 and "--text-precision: invalid choice: 'fp16'" in error[0]


def test_session_takes_the_precision(tiny_checkpoint, text_encoder):
    """Check the session encodes at the precision asked for, and swaps a given encoder for it."""
    from dialoc_ros.localizer import DEFAULT_TEXT_PRECISION
    from dialoc_ros.localizer.maps import from_image
    from dialoc_ros.localizer.session import LocalizerSession
    import numpy as np

    assert LocalizerSession(str(tiny_checkpoint)).text.precision == DEFAULT_TEXT_PRECISION
    session = LocalizerSession(str(tiny_checkpoint), text_encoder=text_encoder,
                               text_precision='int8')
    assert session.text is not text_encoder and session.text.precision == 'int8'
    kept = LocalizerSession(str(tiny_checkpoint), text_encoder=text_encoder,
                            text_precision='fp32')
    assert kept.text is text_encoder
    rgb = np.full((120, 160, 3), 255, np.uint8)
    rgb[::40], rgb[:, ::40] = 0, 0
    session.set_map(from_image(rgb, 0.1))
    belief = session.add_turn(TURNS[0])
    assert belief.turn == 1 and np.isfinite(belief.heatmap).all()


def test_eval_and_localize_take_the_flag(tiny_synth, tiny_checkpoint, tmp_path, monkeypatch):
    """Check dialoc eval --text-precision int8 runs, says so and caches apart; localize too."""
    import dialoc_ros.localizer.session as session_module

    runs = {}
    for precision in ('fp32', 'int8'):
        out = tmp_path / precision
        assert main(['eval', '--checkpoint', str(tiny_checkpoint), '--data', str(tiny_synth),
                     '--split', 'valUnseen', '--out', str(out), '--limit', '2', '--quiet',
                     '--cache', str(tmp_path / 'cache'), '--text-precision', precision]) == 0
        runs[precision] = json.loads((out / 'metrics.json').read_text())
    assert runs['int8'].get('text_precision') == 'int8' and 'text_precision' not in runs['fp32']
    assert runs['int8']['final']['count'] == runs['fp32']['final']['count'] == 2
    cached = sorted(p.name for p in (tmp_path / 'cache').glob('text_*_valUnseen.pt'))
    assert len(cached) == 2 and any('_int8_' in name for name in cached)

    made = []
    real = session_module.LocalizerSession

    def recording(*args, **kwargs):
        made.append(kwargs.get('text_precision'))
        return real(*args, **kwargs)
    monkeypatch.setattr(session_module, 'LocalizerSession', recording)
    from dialoc_ros.data.way import WayDataset

    plan = WayDataset(tiny_synth).map_path(WayDataset(tiny_synth).scans[0], 0)
    monkeypatch.setattr('sys.stdin', io.StringIO('Observer: i am in a bedroom\n'))
    assert main(['localize', '--map', str(plan), '--checkpoint', str(tiny_checkpoint),
                 '--out', str(tmp_path / 'localize'), '--text-precision', 'int8']) == 0
    assert made == ['int8']


def test_bench_holds_figures_against_the_targets():
    """Check each figure gets its target's PASS or MISS, the RSS bound strict, the map's own."""
    from dialoc_ros.bench import format_targets, target_rows

    stats = {'median_ms': 10.0, 'p95_ms': 12.0}
    figures = {'text_precisions': {'fp32': {'incremental': {'median_ms': 17.5}},
                                   'int8': {'incremental': stats}},
               'node': {'map': 'synthetic 600 x 400 at 0.05 m', 'median_ms': 15.01,
                        'all_outputs': {'median_ms': 20.0}, 'node_peak_rss_mb': 1000.0,
                        'map_intake': {'median_ms': 480.0}, 'text_precision': 'int8'}}
    verdicts = {(r['target'], r['what'].split('(')[-1]): r['verdict']
                for r in target_rows(figures)}
    assert verdicts == {('incremental_turn', 'fp32 text)'): 'MISS',
                        ('incremental_turn', 'int8 text)'): 'PASS',
                        ('node_pose', 'int8 text)'): 'MISS',
                        ('node_all_outputs', 'int8 text)'): 'PASS',
                        ('node_peak_rss', 'node peak RSS'): 'MISS',
                        ('map_intake', 'synthetic 600 x 400 at 0.05 m)'): 'PASS'}
    large = {'node': {**figures['node'], 'map': 'warehouse/map.yaml',
                      'all_outputs': {'median_ms': 29.0}, 'node_peak_rss_mb': 999.0}}
    rows = {r['target']: r for r in target_rows(large)}
    assert set(rows) == {'node_all_outputs_large_map', 'node_peak_rss', 'map_intake'}
    assert rows['node_all_outputs_large_map']['verdict'] == 'PASS'
    assert rows['node_peak_rss']['verdict'] == 'PASS'
    lines = format_targets(target_rows(large))
    assert lines[0] == 'against the targets of issue #41:'
    assert 'PASS node, turn to every output, median, large map (int8 text, warehouse/map.yaml):' \
        ' 29.0 ms (target <= 30 ms)' in lines[1]
    assert format_targets([]) == []


def test_node_parameter_picks_the_precision(tiny_checkpoint):
    """Check text_precision and runtime reach the session; a bad one is one start-up line."""
    import os

    import rclpy
    from rclpy.parameter import Parameter

    from dialoc_ros.ros.localizer_node import LocalizerNode, StartupError

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=40 + (os.getpid() + 37) % 150)
    try:
        node = LocalizerNode(context=context, parameter_overrides=[
            Parameter('checkpoint', value=str(tiny_checkpoint)),
            Parameter('text_precision', value='int8')])
        try:
            assert node.session.text.precision == 'int8'
            assert node.session.text.runtime == 'onnxruntime'        # runtime auto
        finally:
            node.destroy_node()
        node = LocalizerNode(context=context, parameter_overrides=[
            Parameter('checkpoint', value=str(tiny_checkpoint)),
            Parameter('runtime', value='torch')])
        try:
            assert (node.session.text.precision, node.session.text.runtime) == ('int8', 'torch')
        finally:
            node.destroy_node()
        with pytest.raises(StartupError) as error:
            LocalizerNode(context=context, parameter_overrides=[
                Parameter('checkpoint', value=str(tiny_checkpoint)),
                Parameter('text_precision', value='fp16')])
        assert str(error.value) == "text_precision: 'fp16' is not one of fp32, int8"
    finally:
        context.try_shutdown()


@pytest.mark.parametrize('runtime', ['torch', 'onnxruntime'])
def test_int8_pass_is_built_without_transformers(text_encoder, runtime):
    """Check the int8 pass read from the weights file is the one made from transformers' model."""
    import torch

    from dialoc_ros.model.text import _LeanBert, CALIBRATION_TURNS, TextEncoder

    int8_encoder = TextEncoder.shared(precision='int8', runtime=runtime)
    assert int8_encoder.model is None and int8_encoder.dim == 384
    assert (int8_encoder.layers, int8_encoder.full_layers) == (6, 6)
    reference = _LeanBert.of(text_encoder.model)        # from the fp32 BertModel
    calibration = [text_encoder.tokenizer([t], return_tensors='pt')['input_ids']
                   for t in CALIBRATION_TURNS]
    if runtime == 'torch':
        reference.quantise(calibration)
    else:                                               # exported again, not read back
        reference.run_on_onnxruntime(calibration, cache_key='', cache_dir=None)
    for text in TURNS + ['Observer: ' + 'word ' * 300, 'Café NAÏVE, über-tidy; room #3!']:
        ids = text_encoder.tokenizer([text], truncation=True, max_length=60,
                                     return_tensors='pt')['input_ids']
        own = int8_encoder.tokenizer([text], truncation=True, max_length=60,
                                     return_tensors='pt')['input_ids']
        assert torch.equal(own, ids), text                # the same tokens, truncation too
        assert int8_encoder.count_tokens(text) == text_encoder.count_tokens(text)
        assert torch.equal(int8_encoder([text], 60)[0], reference(ids)), text


def test_the_node_session_imports_neither_transformers_nor_timm(tiny_checkpoint):
    """Check a session (the node's, int8) loads without transformers, timm or torchvision."""
    import subprocess
    import sys

    code = ('import sys\n'
            'from dialoc_ros.localizer.session import LocalizerSession\n'
            f'LocalizerSession({str(tiny_checkpoint)!r}, text_precision="int8")\n'
            'print(sorted(m for m in ("transformers", "timm", "torchvision") '
            'if m in sys.modules))\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().splitlines()[-1] == '[]'
