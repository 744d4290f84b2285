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

"""
A Bayes DiaLoc model's turn step (fusion, head, evidence, motion) run by ONNX Runtime.

The localizer session runs one step per turn on one map: :func:`onnx_stepped` exports the
model's ``step_evidence`` for a batch of one, with the turn's tokens padded (mask off) to one
of two lengths, since the exporter keeps the attention's key count fixed, and returns the
model with that step in place of its own (everything else is the model's). fp32, the same sums:
at build the graphs and the model step probe turns and must agree, else the torch step stays.
A batch of several (the question chooser's) or a turn longer than the longest length runs in
torch.
"""

from __future__ import annotations

import hashlib
import inspect
from pathlib import Path

from dialoc_ros.model import ort_graphs
import torch
from torch import nn

# The padded lengths of a turn's tokens, one graph each (about 6 MB of memory each); the
# model's limit is the last. 95 % of the benchmark's turns have 48 tokens or fewer (median 29).
TOKEN_LENGTHS = (48,)
# How far the graph's state and belief may be from the torch step's on the probe turn
# (largest difference over the largest magnitude).
AGREEMENT = 1e-4


class _Step(nn.Module):
    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, v, s, belief, text, mask):
        (s, belief), evidence = self.model.step_evidence(v, (s, belief), text, mask)
        return s, belief, evidence


def _weights_key(model) -> str:
    """Hash what the step depends on: the weights and the model's configuration."""
    h = hashlib.sha256(repr(model.config).encode())
    for name, tensor in model.state_dict().items():
        h.update(name.encode())
        h.update(tensor.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()[:20]


class OnnxStepped:
    """
    ``model`` with its step run by ONNX Runtime graphs, one per padded token length.

    Attributes and calls other than :meth:`step` and :meth:`step_evidence` are the model's.
    """

    def __init__(self, model, graphs: dict[int, ort_graphs.Graph]):
        self._model = model
        self._graphs = dict(sorted(graphs.items()))

    def __getattr__(self, name: str):
        return getattr(self._model, name)

    def __call__(self, *args, **kwargs):
        """Run the model itself (its forward)."""
        return self._model(*args, **kwargs)

    def step(self, v, state, text, text_mask):
        """Advance the state by one turn (the model's :meth:`step`)."""
        return self.step_evidence(v, state, text, text_mask)[0]

    def step_evidence(self, v, state, text, text_mask):
        """Run the model's ``step_evidence`` in the graph for the turn's padded length."""
        n = text.shape[1]
        length = next((k for k in self._graphs if k >= n), None)
        if text.shape[0] != 1 or v.shape[0] != 1 or length is None or v.device.type != 'cpu':
            return self._model.step_evidence(v, state, text, text_mask)
        padded = text.new_zeros(1, length, text.shape[2])
        padded[:, :n] = text
        mask = text_mask.new_zeros(1, length)
        mask[:, :n] = text_mask
        s, belief = state
        s, belief, evidence = self._graphs[length].run(v=v, s=s, belief=belief, text=padded,
                                                       mask=mask)
        return (s, belief), evidence


def serves(model) -> bool:
    """Tell whether :func:`onnx_stepped` can step ``model``: a turn-by-turn Bayes model."""
    config = model.config
    return config.accumulate == 'bayes' and config.mode != 'single' and \
        hasattr(model, 'step_evidence')


def onnx_stepped(model, v: torch.Tensor, text_dim: int, cache_dir: Path | None = None):
    """
    Return ``model`` with its step in ONNX Runtime, or ``model`` itself where it cannot be.

    ``v`` is a map's encoding (its shape is the graphs'; its values only probe). Only a Bayes
    turn-by-turn model on the CPU is stepped this way; a graph that fails to export or to agree
    with the model leaves the model as it is. The graphs are read from ``cache_dir`` when it
    holds them.
    """
    config = model.config
    if not serves(model) or v.device.type != 'cpu':
        return model
    lengths = sorted({k for k in TOKEN_LENGTHS if k < config.max_turn_tokens} |
                     {config.max_turn_tokens})
    generator = torch.Generator().manual_seed(0)
    v = v[:1].detach().float()
    state = model.initial_state(v)
    s = state[0] + 0.1 * torch.randn(state[0].shape, generator=generator)
    belief = torch.randn(state[1].shape, generator=generator)
    key = _weights_key(model)
    # The model's code is part of the graphs' name too: every file its modules come from.
    sources = {inspect.getfile(type(m)) for m in model.modules()
               if type(m).__module__.startswith('dialoc_ros.')}
    graphs = {}
    step = _Step(model).eval()
    for length in lengths:
        text = torch.randn(1, length, text_dim, generator=generator)
        mask = torch.ones(1, length, dtype=torch.bool)
        mask[:, length // 2 + 1:] = False

        def build(text=text, mask=mask) -> bytes:
            return ort_graphs.export(step, [v, s, belief, text, mask],
                                     ['v', 's', 'belief', 'text', 'mask'],
                                     ['s_next', 'belief_next', 'evidence'])
        try:
            graphs[length] = ort_graphs.Graph(build, ort_graphs.cache_path(
                cache_dir, f'step_{key}_n{length}', __file__, *sources))
        except Exception:                    # noqa: B902 not exportable: the model's own step
            return model
    stepped = OnnxStepped(model, graphs)
    with torch.no_grad():
        for length in lengths:                # the probe turn, a few tokens of each length
            n = max(1, length - 3)
            text = torch.randn(1, n, text_dim, generator=generator)
            mask = torch.ones(1, n, dtype=torch.bool)
            want = model.step_evidence(v, (s, belief), text, mask)
            got = stepped.step_evidence(v, (s, belief), text, mask)
            for a, b in zip((*want[0], want[1]), (*got[0], got[1])):
                scale = float(a.abs().max()) or 1.0
                if float((a - b).abs().max()) > AGREEMENT * scale:
                    return model
    return stepped
