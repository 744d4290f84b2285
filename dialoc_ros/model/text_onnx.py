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
memory-mapped file of which only the looked-up rows are resident; its transformer layers
(``text._LeanLayers``, the same arithmetic as the lean pass: ``text.bert_layer``) are exported
here once to an ONNX graph and run by ONNX Runtime's CPU provider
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
from typing import Callable

from dialoc_ros.model import ort_graphs
import torch
from torch import nn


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

    ``module`` makes the module to export (``text._LeanLayers``, smoothed for int8), called only
    if the graph is built; ``int8`` quantises the graph (all projections but the second
    feed-forward one, whose weight has ``inter_shape``). ``cache_key`` names what the weights
    are (the encoder's fingerprint and layers); with ``cache_dir`` the graph is read from and
    written to that folder (:attr:`read_from` says when it was read). ``source`` is the file
    that defines the module: its code is part of the cached graph's name.
    """

    def __init__(self, module: Callable[[], nn.Module], dim: int, inter_shape: tuple[int, int],
                 int8: bool, cache_key: str = '', cache_dir: Path | None = None,
                 source: str = ''):
        self.precision = 'int8' if int8 else 'fp32'

        def build() -> bytes:
            graph = ort_graphs.export(module(), [torch.zeros(5, dim)], ['x'], ['h'],
                                      {'x': {0: 'tokens'}, 'h': {0: 'tokens'}})
            return _quantise(graph, inter_shape) if int8 else graph
        key = f'text_{cache_key}_{self.precision}' if cache_key else ''
        self.graph = ort_graphs.Graph(build, ort_graphs.cache_path(
            cache_dir, key, __file__, *([source] if source else [])))
        self.read_from = self.graph.read_from

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return self.graph.run(x=x)[0]
