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
exported here once to an ONNX graph (torch's TorchScript exporter, the torch the project pins)
and run by ONNX Runtime's CPU provider. fp32 computes the lean pass's sums (features within
1e-5 relative); int8 is the recipe of the torch int8 pass (SmoothQuant factors from the same
calibration turns, the query/key/value, attention output and first feed-forward projections
int8 with per-channel weights, the second feed-forward projection fp32), quantised by ONNX
Runtime's dynamic quantiser, which scales each call's input to unsigned 8 bits.

The graph is built at load (about a second) and kept in the text cache folder, named by all it
depends on (the encoder's fingerprint, the layers, the precision, the smoothing, the versions
of torch, ONNX Runtime and this file), so that a later start reads it; a folder that cannot be
written only costs the rebuild.
"""

from __future__ import annotations

import hashlib
import logging
import os
from pathlib import Path
import tempfile
from typing import Sequence
import warnings

import torch
from torch import nn
import torch.nn.functional as F


def available() -> bool:
    """Tell whether ONNX Runtime (and onnx, for the int8 quantiser) can be imported."""
    try:
        import onnx  # noqa: F401
        import onnxruntime  # noqa: F401
    except ImportError:
        return False
    return True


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


def _export(module: _Layers) -> bytes:
    """Export ``module`` to ONNX bytes, the token axis dynamic."""
    import io

    buffer = io.BytesIO()
    example = torch.zeros(5, module.dim)
    with torch.no_grad(), warnings.catch_warnings():
        # The TorchScript exporter is deprecated in favour of torch.export's, which needs
        # onnxscript; the pinned torch still ships it, and it traces this graph exactly.
        warnings.simplefilter('ignore')
        torch.onnx.export(module, (example,), buffer, input_names=['x'], output_names=['h'],
                          dynamic_axes={'x': {0: 'tokens'}, 'h': {0: 'tokens'}},
                          opset_version=17, dynamo=False)
    return buffer.getvalue()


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


def _cache_name(key: str) -> str:
    import onnxruntime

    own = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:12]
    versions = f'{key}|torch{torch.__version__}|ort{onnxruntime.__version__}|{own}'
    return f'{key.split("|")[0]}_{hashlib.sha256(versions.encode()).hexdigest()[:16]}.onnx'


class OnnxLayers:
    """
    A lean pass's layers in an ONNX Runtime session: call with x [N, D], get [N, D].

    ``smoothing`` (per layer, the query/key/value and intermediate inputs' SmoothQuant
    factors) makes the graph int8; None keeps it fp32. ``cache_key`` names what the weights
    are (the encoder's fingerprint and layers); with ``cache_dir`` the graph is read from and
    written to that folder (:attr:`read_from` says when it was read). ``threads`` is ONNX
    Runtime's intra-op thread count (default: torch's). Its threads sleep between calls (no
    spinning): a turn comes every few seconds, and a spinning pool takes the cores from the
    rest of a robot's stack.
    """

    def __init__(self, layers: Sequence[tuple], norms: Sequence[tuple], heads: int, dim: int,
                 eps: float, smoothing: Sequence[tuple] | None = None, cache_key: str = '',
                 cache_dir: Path | None = None, threads: int | None = None):
        import onnxruntime as ort

        self.precision = 'fp32' if smoothing is None else 'int8'
        path = None
        if cache_key and cache_dir is not None:
            path = Path(cache_dir) / 'onnx' / _cache_name(f'{cache_key}_{self.precision}')
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads or torch.get_num_threads())
        options.inter_op_num_threads = 1
        options.add_session_config_entry('session.intra_op.allow_spinning', '0')
        options.log_severity_level = 3
        self.session, self.read_from = None, None
        graph = self._read(path)
        if graph is not None:
            try:
                self.session = ort.InferenceSession(graph, options,
                                                    providers=['CPUExecutionProvider'])
                self.read_from = path
            except Exception:                 # noqa: B902 a damaged file: built again below
                self.session = None
        if self.session is None:
            graph = _export(_Layers(layers, norms, heads, dim, eps, smoothing))
            if smoothing is not None:
                graph = _quantise(graph, tuple(layers[0][3][0].shape))
            self.session = ort.InferenceSession(graph, options,
                                                providers=['CPUExecutionProvider'])
            self._write(path, graph)

    @staticmethod
    def _read(path: Path | None) -> bytes | None:
        try:
            return path.read_bytes() if path is not None and path.is_file() else None
        except OSError:
            return None

    @staticmethod
    def _write(path: Path | None, graph: bytes) -> None:
        if path is None:
            return
        part = None
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=path.parent, suffix='.part', delete=False) as f:
                part = f.name
                f.write(graph)
            os.replace(part, path)          # whole or absent: never half a graph
        except OSError:                     # an unwritable cache costs the rebuild only
            if part is not None:
                Path(part).unlink(missing_ok=True)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        out = self.session.run(None, {'x': x.detach().float().contiguous().numpy()})[0]
        return torch.from_numpy(out)
