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
The text encoder's one-turn layers run by ONNX Runtime, in fp32 or in smoothed int8.

The lean pass (:class:`dialoc_ros.model.text._LeanBert`) keeps its word embeddings in torch, a
memory-mapped file of which only the looked-up rows are resident; its transformer layers are
exported here once to an ONNX graph and run by ONNX Runtime's CPU provider
(:mod:`dialoc_ros.model.ort_graphs`: the export, the cache folder, the session's threads). fp32
computes the lean pass's sums (features within 1e-5 relative); int8 is the recipe of the torch
int8 pass (SmoothQuant factors from the same calibration turns, the query/key/value, attention
output and first feed-forward projections int8 with per-channel weights, the second
feed-forward projection fp32), quantised by ONNX Runtime's dynamic quantiser, which scales each
call's input to unsigned 8 bits. The graph is built at load (about a second) and kept in the
text cache folder, so that a later start reads it.
"""

from __future__ import annotations

import logging
from pathlib import Path
import tempfile
from typing import Callable, Sequence

from dialoc_ros.model import ort_graphs
import torch
from torch import nn
import torch.nn.functional as F


class _Layers(nn.Module):
    """The lean pass's layers as a module to export: x [N, D] after the embeddings' norm."""

    def __init__(self, layers: Sequence[tuple], norms: Sequence[tuple], heads: int, dim: int,
                 eps: float, smoothing: Sequence[tuple] | None):
        super().__init__()
        self.heads, self.dim, self.eps, self.count = heads, dim, eps, len(layers)
        self.smoothed = smoothing is not None
        for i, ((qkv, attn_out, inter, out), (norm1, norm2)) in enumerate(zip(layers, norms)):
            w_qkv, w_inter = qkv[0], inter[0]
            if smoothing is not None:
                s_qkv, s_inter = smoothing[i]
                w_qkv, w_inter = w_qkv * s_qkv[:, None], w_inter * s_inter[:, None]
                self.register_buffer(f'inv_qkv{i}', 1.0 / s_qkv)
                self.register_buffer(f'inv_inter{i}', 1.0 / s_inter)
            for key, value in (('w_qkv', w_qkv), ('b_qkv', qkv[1]), ('w_attn', attn_out[0]),
                               ('b_attn', attn_out[1]), ('w_inter', w_inter),
                               ('b_inter', inter[1]), ('w_out', out[0]), ('b_out', out[1]),
                               ('ln1_w', norm1[0]), ('ln1_b', norm1[1]), ('ln2_w', norm2[0]),
                               ('ln2_b', norm2[1])):
                self.register_buffer(f'{key}{i}', value.detach().clone().contiguous())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        n, d = x.shape[0], self.dim
        for i in range(self.count):
            def w(key: str) -> torch.Tensor:
                return getattr(self, f'{key}{i}')
            y = torch.matmul(x * w('inv_qkv') if self.smoothed else x, w('w_qkv')) + w('b_qkv')
            qkv = y.view(n, 3, self.heads, d // self.heads).permute(1, 2, 0, 3)
            a = F.scaled_dot_product_attention(qkv[0], qkv[1], qkv[2])
            a = torch.matmul(a.transpose(0, 1).reshape(n, d), w('w_attn')) + w('b_attn')
            x = F.layer_norm(a + x, (d,), w('ln1_w'), w('ln1_b'), self.eps)
            y = torch.matmul(x * w('inv_inter') if self.smoothed else x, w('w_inter')) + \
                w('b_inter')
            h = torch.matmul(F.gelu(y), w('w_out')) + w('b_out')
            x = F.layer_norm(h + x, (d,), w('ln2_w'), w('ln2_b'), self.eps)
        return x


def _quantise(graph: bytes, inter_shape: tuple[int, int]) -> bytes:
    """Make the graph's constant-weight MatMuls int8 but the second feed-forward ones."""
    import onnx
    from onnxruntime.quantization import QuantType, quantize_dynamic

    model = onnx.load_from_string(graph)
    constants = {t.name: tuple(t.dims) for t in model.graph.initializer}
    # The second feed-forward projection reads the GELU's output, whose outliers one 8-bit
    # scale per call loses (as in the torch pass): its [inter, dim] weight marks it.
    keep = [node.name for node in model.graph.node if node.op_type == 'MatMul' and
            any(constants.get(name) == inter_shape for name in node.input)]
    root = logging.getLogger()
    level = root.level
    with tempfile.TemporaryDirectory() as folder:
        out = Path(folder) / 'int8.onnx'
        root.setLevel(logging.ERROR)        # its advice to pre-process, printed every time
        try:
            quantize_dynamic(model, out, per_channel=True, reduce_range=False,
                             weight_type=QuantType.QInt8, nodes_to_exclude=keep,
                             extra_options={'MatMulConstBOnly': True})
        finally:
            root.setLevel(level)
        return out.read_bytes()


class OnnxLayers:
    """
    A lean pass's layers in an ONNX Runtime session: call with x [N, D], get [N, D].

    ``smoothing`` (a call that gives, per layer, the query/key/value and intermediate inputs'
    SmoothQuant factors; made only if the graph is built) makes the graph int8; None keeps it
    fp32. ``cache_key`` names what the weights are (the encoder's fingerprint and layers);
    with ``cache_dir`` the graph is read from and written to that folder (:attr:`read_from`
    says when it was read).
    """

    def __init__(self, layers: Sequence[tuple], norms: Sequence[tuple], heads: int, dim: int,
                 eps: float, smoothing: Callable[[], Sequence[tuple]] | None = None,
                 cache_key: str = '', cache_dir: Path | None = None):
        self.precision = 'fp32' if smoothing is None else 'int8'

        def build() -> bytes:
            factors = None if smoothing is None else smoothing()
            graph = ort_graphs.export(_Layers(layers, norms, heads, dim, eps, factors),
                                      [torch.zeros(5, dim)], ['x'], ['h'],
                                      {'x': {0: 'tokens'}, 'h': {0: 'tokens'}})
            return graph if factors is None else \
                _quantise(graph, tuple(layers[0][3][0].shape))
        key = f'text_{cache_key}_{self.precision}' if cache_key else ''
        self.graph = ort_graphs.Graph(build, ort_graphs.cache_path(cache_dir, key, __file__))
        self.read_from = self.graph.read_from

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return self.graph.run(x=x)[0]
