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

"""A Bayes model's step in ONNX Runtime: the model's sums, its fallbacks, the session's use."""

from dataclasses import replace

import pytest
import torch


def _bayes_config(**model):
    from dialoc_ros.model.config import preset

    config = preset('test')
    return replace(config, model=replace(config.model, accumulate='bayes', **model))


@pytest.fixture(scope='module')
def bayes():
    """Build an untrained tiny Bayes model and a map's encoding for it."""
    from dialoc_ros.model.factory import build_model

    torch.manual_seed(0)
    config = _bayes_config()
    model = build_model(config.model).eval()
    h, w = model.input_hw
    with torch.no_grad():
        v = model.encode(torch.randn(1, 3, h, w, generator=torch.Generator().manual_seed(1)),
                         None)
    return model, config, v


def _close(a: torch.Tensor, b: torch.Tensor) -> bool:
    return float((a - b).abs().max()) <= 1e-4 * max(float(b.abs().max()), 1.0)


def test_the_graphs_step_as_the_model_does(bayes, tmp_path):
    """Check a dialog of turns of many lengths steps alike in the graphs and in torch."""
    from dialoc_ros.model.step_onnx import onnx_stepped, OnnxStepped

    model, config, v = bayes
    dim = config.model.text_dim
    stepped = onnx_stepped(model, v, dim, tmp_path)
    assert isinstance(stepped, OnnxStepped) and stepped.input_hw == model.input_hw
    g = torch.Generator().manual_seed(2)
    want = got = model.initial_state(v)
    with torch.no_grad():
        for n in (1, 15, 47, 48, 49, 60, config.model.max_turn_tokens):
            text = torch.randn(1, n, dim, generator=g)
            mask = torch.ones(1, n, dtype=torch.bool)
            want, evidence = model.step_evidence(v, want, text, mask)
            got, got_evidence = stepped.step_evidence(v, got, text, mask)
            assert _close(got[0], want[0]) and _close(got[1], want[1]), n
            assert _close(got_evidence, evidence), n
            assert _close(stepped.heatmap(got), model.heatmap(want))


def test_a_model_reading_every_turn_from_the_map_alone_steps_in_the_graphs(tmp_path):
    """Check model.state_input=false: the graph has no state input, and still steps alike."""
    from dialoc_ros.model.factory import build_model
    from dialoc_ros.model.step_onnx import onnx_stepped, OnnxStepped

    torch.manual_seed(0)
    config = _bayes_config(state_input=False)
    model = build_model(config.model).eval()
    h, w = model.input_hw
    with torch.no_grad():
        v = model.encode(torch.randn(1, 3, h, w, generator=torch.Generator().manual_seed(1)),
                         None)
    stepped = onnx_stepped(model, v, config.model.text_dim, tmp_path)
    assert isinstance(stepped, OnnxStepped)
    names = {i.name for graph in stepped._graphs.values() for i in graph.session.get_inputs()}
    assert 's' not in names and {'v', 'belief', 'text', 'mask'} <= names
    g = torch.Generator().manual_seed(2)
    want = got = model.initial_state(v)
    with torch.no_grad():
        for n in (3, 30, 48):
            text = torch.randn(1, n, config.model.text_dim, generator=g)
            mask = torch.ones(1, n, dtype=torch.bool)
            want, evidence = model.step_evidence(v, want, text, mask)
            got, got_evidence = stepped.step_evidence(v, got, text, mask)
            assert _close(got[1], want[1]) and _close(got_evidence, evidence), n


def test_what_the_graphs_do_not_take_runs_in_torch(bayes, tmp_path):
    """Check a batch of two and an over-long turn are the model's own step, exactly."""
    from dialoc_ros.model.step_onnx import onnx_stepped

    model, config, v = bayes
    dim = config.model.text_dim
    stepped = onnx_stepped(model, v, dim, tmp_path)
    g = torch.Generator().manual_seed(3)
    with torch.no_grad():
        for b, n in ((2, 10), (1, config.model.max_turn_tokens + 5)):
            vb = v.expand(b, -1, -1)
            state = model.initial_state(vb)
            text = torch.randn(b, n, dim, generator=g)
            mask = torch.ones(b, n, dtype=torch.bool)
            want = model.step(vb, state, text, mask)
            got = stepped.step(vb, state, text, mask)
            assert torch.equal(got[0], want[0]) and torch.equal(got[1], want[1])


def test_the_graphs_are_cached(bayes, tmp_path):
    """Check a second build reads every graph back from the cache folder."""
    from dialoc_ros.model.step_onnx import onnx_stepped

    model, config, v = bayes
    first = onnx_stepped(model, v, config.model.text_dim, tmp_path)
    second = onnx_stepped(model, v, config.model.text_dim, tmp_path)
    assert all(g.read_from is None for g in first._graphs.values())
    assert all(g.read_from is not None for g in second._graphs.values())
    assert sorted(second._graphs) == [48, config.model.max_turn_tokens]


def test_a_model_the_graphs_do_not_serve_keeps_its_step(bayes, tmp_path, monkeypatch):
    """Check a state model, and graphs that disagree with the model, leave the torch step."""
    from dialoc_ros.model import step_onnx
    from dialoc_ros.model.config import preset
    from dialoc_ros.model.factory import build_model

    state_model = build_model(preset('test').model).eval()
    h, w = state_model.input_hw
    with torch.no_grad():
        v = state_model.encode(torch.zeros(1, 3, h, w), None)
    assert step_onnx.onnx_stepped(state_model, v, 384, tmp_path) is state_model
    model, config, v = bayes
    monkeypatch.setattr(step_onnx, 'AGREEMENT', -1.0)            # nothing agrees
    assert step_onnx.onnx_stepped(model, v, config.model.text_dim, tmp_path) is model


def test_the_session_steps_in_onnxruntime_unless_told(tmp_path):
    """Check a Bayes checkpoint's session steps in the graphs by default, alike to torch's."""
    import numpy as np

    from dialoc_ros.localizer.maps import GridMap
    from dialoc_ros.localizer.session import LocalizerSession
    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.factory import build_model

    torch.manual_seed(0)
    config = _bayes_config()
    path = tmp_path / 'bayes.pt'
    checkpoint.save(path, build_model(config.model), config)
    sessions = [LocalizerSession(str(path), text_precision='fp32'),
                LocalizerSession(str(path), text_precision='fp32', runtime='torch')]
    assert [s.step_runtime for s in sessions] == ['onnxruntime', 'torch']
    assert [s.text.runtime for s in sessions] == ['torch', 'torch']     # fp32 text: torch
    rgb = np.full((80, 120, 3), 255, np.uint8)
    rgb[:, 58:62] = 0
    for s in sessions:
        s.set_map(GridMap(rgb=rgb, resolution_m=0.1))
    for text in ('Observer: a red sofa by the window', 'Locator: and then?\nObserver: a desk'):
        a, b = (s.add_turn(text) for s in sessions)
        assert np.allclose(a.probabilities, b.probabilities, atol=1e-6)
        assert a.pose_xy == b.pose_xy


def test_every_floor_steps_in_the_graphs_alike(tmp_path):
    """Check a two-floor session on the graphs keeps each turn's evidence as torch's does."""
    import numpy as np

    from dialoc_ros.localizer.floors import MultiFloorSession
    from dialoc_ros.localizer.maps import GridMap
    from dialoc_ros.localizer.session import LocalizerSession
    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.factory import build_model
    from dialoc_ros.model.step_onnx import OnnxStepped

    torch.manual_seed(1)
    config = _bayes_config()
    path = tmp_path / 'bayes.pt'
    checkpoint.save(path, build_model(config.model), config)
    ground = np.full((80, 120, 3), 255, np.uint8)
    ground[:, 58:62] = 0
    first = ground.copy()
    first[38:42, :] = 0
    beliefs = []
    for runtime in ('auto', 'torch'):
        building = MultiFloorSession(LocalizerSession(str(path), text_precision='fp32',
                                                      runtime=runtime), ['ground', 'first'])
        building.set_map('ground', GridMap(rgb=ground, resolution_m=0.1))
        building.set_map('first', GridMap(rgb=first, resolution_m=0.1))
        inner = building.sessions['first'].model._model
        assert isinstance(inner, OnnxStepped) == (runtime == 'auto')
        beliefs.append([building.add_turn(text) for text in (
            'Observer: a kitchen', 'Observer: upstairs, by a bed', 'Observer: a window')])
    for a, b in zip(*beliefs):
        assert a.floor == b.floor
        assert all(abs(a.shares[k] - b.shares[k]) < 1e-5 for k in a.shares)
        assert a.picked.pose_xy == b.picked.pose_xy
