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

"""The text encoder's layers in ONNX Runtime: fp32's sums, int8 as close as torch's, the cache."""

import pytest
import torch

TURNS = ['Locator: what do you see around you?\nObserver: i am in a bedroom, there is a red bed '
         'and a plant in the corner, the window is on my left',
         'Observer: kitchen. fridge and a round table',
         'upstairs',
         'Observer: ' + 'a long corridor with doors ' * 30]


def _relative(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).norm() / b.norm())


@pytest.fixture(scope='module')
def encoders():
    """Build fp32 and int8 encoders in both runtimes once for this module."""
    from dialoc_ros.model.text import TextEncoder

    return {(p, r): TextEncoder.shared(precision=p, runtime=r)
            for p in ('fp32', 'int8') for r in ('torch', 'onnxruntime')}


def test_fp32_in_onnxruntime_is_the_lean_pass(encoders):
    """Check ONNX Runtime's fp32 layers give the torch pass's features, to float rounding."""
    exact, ort = encoders['fp32', 'torch'], encoders['fp32', 'onnxruntime']
    assert (exact.runtime, ort.runtime) == ('torch', 'onnxruntime')
    assert ort.fingerprint == exact.fingerprint            # the same features: one text cache
    for text in TURNS:
        a, mask = exact([text], 60)
        b, ort_mask = ort([text], 60)
        assert a.shape == b.shape and torch.equal(mask, ort_mask)
        assert _relative(b, a) < 1e-5, text


def test_int8_in_onnxruntime_is_as_close_as_torchs(encoders):
    """Check the int8 graph stays as near fp32 as torch's int8 pass, and is quantised."""
    exact = encoders['fp32', 'torch']
    for text in TURNS:
        a, _ = exact([text], 60)
        ort, _ = encoders['int8', 'onnxruntime']([text], 60)
        own, _ = encoders['int8', 'torch']([text], 60)
        cosine = torch.nn.functional.cosine_similarity(a[0], ort[0], dim=-1)
        assert cosine.min() > 0.99 and cosine.mean() > 0.995, text
        assert 0.0 < _relative(ort, a) < 1.5 * _relative(own, a) + 0.005, text
    assert encoders['int8', 'onnxruntime'].fingerprint.endswith('_int8_sq0.5_ort')


def test_the_graph_is_cached_and_a_damaged_one_rebuilt(encoders, tmp_path):
    """Check the graph is written once, read back the same, and rebuilt over a damaged file."""
    from dialoc_ros.model.text import _LeanBert, CALIBRATION_TURNS

    fp32 = encoders['fp32', 'torch']
    calibration = [fp32.tokenizer([t], return_tensors='pt')['input_ids']
                   for t in CALIBRATION_TURNS]
    ids = fp32.tokenizer([TURNS[0]], return_tensors='pt')['input_ids']

    def build():
        lean = _LeanBert.of(fp32.model)
        lean.run_on_onnxruntime(calibration, cache_key='minilm', cache_dir=tmp_path)
        return lean

    first = build()
    files = list((tmp_path / 'onnx').iterdir())
    assert first.onnx.read_from is None and len(files) == 1 and files[0].suffix == '.onnx'
    again = build()
    assert again.onnx.read_from == files[0]
    assert torch.equal(again(ids), first(ids))
    files[0].write_bytes(b'not a graph')
    mended = build()
    assert mended.onnx.read_from is None and torch.equal(mended(ids), first(ids))
    assert files[0].stat().st_size > 1000                 # written whole again
    assert [f.name for f in (tmp_path / 'onnx').iterdir()] == [files[0].name]


def test_the_runtime_is_resolved_and_a_bad_one_is_one_line(monkeypatch):
    """Check auto takes ONNX Runtime where it imports; unknown or missing is a clear error."""
    from dialoc_ros.model import ort_graphs
    from dialoc_ros.model.ort_graphs import resolve_runtime

    assert ort_graphs.available()
    assert resolve_runtime('auto') == 'onnxruntime'
    assert resolve_runtime('torch') == 'torch'
    assert resolve_runtime('onnxruntime', 'cuda') == 'torch'
    with pytest.raises(ValueError, match=r"^runtime 'tvm': expected one of auto, "
                                         r'onnxruntime, torch$'):
        resolve_runtime('tvm')
    monkeypatch.setattr(ort_graphs, 'available', lambda: False)
    assert resolve_runtime('auto') == 'torch'
    with pytest.raises(ValueError, match='onnxruntime .* not installed'):
        resolve_runtime('onnxruntime')


def test_the_session_runs_int8_in_onnxruntime_by_default(tiny_checkpoint):
    """Check the localizer session's default text pass is ONNX Runtime's int8 graph."""
    from dialoc_ros.localizer.session import LocalizerSession

    session = LocalizerSession(str(tiny_checkpoint))
    assert (session.text.precision, session.text.runtime) == ('int8', 'onnxruntime')
    assert session.text._lean.onnx is not None and session.text._lean.int8 is None
    assert all(layer == (None, None, None, None) for layer in session.text._lean.layers)
