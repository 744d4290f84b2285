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
ONNX Runtime sessions on graphs exported from torch modules, built once and kept on disk.

The text encoder's layers (:mod:`dialoc_ros.model.text_onnx`) and a DiaLoc turn's state update
(:mod:`dialoc_ros.model.step_onnx`) run this way in the localizer session. A graph is exported
with torch's TorchScript exporter (the pinned torch ships it; torch.export's needs onnxscript)
and kept in the cache folder under a name that hashes all it depends on: the caller's key (the
weights it was made from), the versions of torch and ONNX Runtime and the source of the module
that defines the graph; a damaged or unwritable file costs a rebuild, nothing else. Sessions run
on the CPU provider with torch's thread count, and their threads sleep between calls rather
than spin (a turn comes every few seconds; a spinning pool takes the cores from the rest of a
robot's stack, and it timed slower here too).
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path
import tempfile
from typing import Callable, Sequence
import warnings

from dialoc_ros.model import RUNTIMES
import torch


def available() -> bool:
    """
    Tell whether ONNX Runtime (and onnx, for the int8 quantiser) are installed.

    Found, not imported: onnx (and protobuf) are needed only to build a graph, and a session
    whose graphs are cached never loads them (about 20 MB of the node's memory).
    """
    from importlib.util import find_spec

    return all(find_spec(name) is not None for name in ('onnx', 'onnxruntime'))


def resolve_runtime(runtime: str, device: str | torch.device = 'cpu') -> str:
    """
    Return what runs for ``runtime`` (one of ``dialoc_ros.localizer.RUNTIMES``).

    'auto' is 'onnxruntime' on the CPU where it can be imported, else 'torch'; 'onnxruntime'
    off the CPU is 'torch' (the CUDA pass stays torch's). ValueError for an unknown name or
    'onnxruntime' asked where it is not installed.
    """
    if runtime not in RUNTIMES:
        raise ValueError(f'runtime {runtime!r}: expected one of {", ".join(RUNTIMES)}')
    if runtime == 'torch' or torch.device(device).type != 'cpu':
        return 'torch'
    if available():
        return 'onnxruntime'
    if runtime == 'onnxruntime':
        raise ValueError('runtime onnxruntime: onnxruntime (and onnx) are not installed; '
                         'pip install -r requirements.txt, or use the torch runtime')
    return 'torch'


def export(module: torch.nn.Module, example: Sequence[torch.Tensor], inputs: Sequence[str],
           outputs: Sequence[str], dynamic_axes: dict | None = None) -> bytes:
    """Export ``module`` called on ``example`` to ONNX bytes (opset 17)."""
    buffer = io.BytesIO()
    # nn.MultiheadAttention's fused inference path has no ONNX form: traced through its
    # plain one (the same arithmetic).
    fast = torch.backends.mha.get_fastpath_enabled()
    torch.backends.mha.set_fastpath_enabled(False)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            warnings.simplefilter('ignore')   # the exporter's deprecation, the tracer's notes
            torch.onnx.export(module, tuple(example), buffer, input_names=list(inputs),
                              output_names=list(outputs), dynamic_axes=dynamic_axes or {},
                              opset_version=17, dynamo=False)
    finally:
        torch.backends.mha.set_fastpath_enabled(fast)
    return buffer.getvalue()


def cache_path(cache_dir: Path | None, key: str, *sources: str) -> Path | None:
    """Name the cached graph for ``key`` made by the code in files ``sources``; None: none."""
    if cache_dir is None or not key:
        return None
    import onnxruntime

    own = hashlib.sha256(Path(__file__).read_bytes())
    for source in sorted(set(sources)):
        own.update(Path(source).read_bytes())
    own = own.hexdigest()[:12]
    text = f'{key}|torch{torch.__version__}|ort{onnxruntime.__version__}|{own}'
    stem = ''.join(c if c.isalnum() or c in '._-' else '_' for c in key)[:60]
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    return Path(cache_dir) / 'onnx' / f'{stem}_{digest}.onnx'


class Graph:
    """
    One exported graph in an ONNX Runtime session: ``run(name=tensor, ...)`` gives its outputs.

    ``build`` makes the graph's bytes when ``path`` (from :func:`cache_path`) holds none, or
    holds a file ONNX Runtime cannot load; the new graph is then written there (whole or not at
    all). :attr:`read_from` is the path when the graph was read back, else None.
    """

    def __init__(self, build: Callable[[], bytes], path: Path | None = None,
                 threads: int | None = None):
        import onnxruntime as ort

        self._options = ort.SessionOptions()
        self._options.intra_op_num_threads = int(threads or torch.get_num_threads())
        self._options.inter_op_num_threads = 1
        self._options.add_session_config_entry('session.intra_op.allow_spinning', '0')
        self._options.log_severity_level = 3
        # No memory arena: it kept 2 to 3 MB a graph more than a turn's activations need (a
        # turn's are small), and the session holds several graphs.
        self._options.enable_cpu_mem_arena = False
        self.read_from: Path | None = None
        self.session = None
        self._inputs: set[str] | None = None
        cached = _read(path)
        if cached is not None:
            try:
                self.session = self._open(cached)
                self.read_from = path
            except Exception:                 # noqa: B902 a damaged file: built again below
                self.session = None
        if self.session is None:
            graph = build()
            self.session = self._open(graph)
            _write(path, graph)

    def _open(self, graph: bytes):
        import onnxruntime as ort

        return ort.InferenceSession(graph, self._options, providers=['CPUExecutionProvider'])

    def run(self, **inputs: torch.Tensor) -> list[torch.Tensor]:
        """
        Run the graph on its inputs by name (CPU tensors, float ones as fp32).

        An input the exporter left out of the graph (one no output depends on, as a DiaLoc-e
        step's state when every turn reads the map alone) is not fed.
        """
        if self._inputs is None:
            self._inputs = {i.name for i in self.session.get_inputs()}
        feeds = {name: (t.detach().float() if t.is_floating_point() else t.detach())
                 .contiguous().numpy() for name, t in inputs.items() if name in self._inputs}
        return [torch.from_numpy(out) for out in self.session.run(None, feeds)]


def _read(path: Path | None) -> bytes | None:
    try:
        return path.read_bytes() if path is not None and path.is_file() else None
    except OSError:
        return None


def _write(path: Path | None, graph: bytes) -> None:
    if path is None:
        return
    part = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path.parent, suffix='.part', delete=False) as f:
            part = f.name
            f.write(graph)
        os.replace(part, path)              # whole or absent: never half a graph
    except OSError:                         # an unwritable cache costs the rebuild only
        if part is not None:
            Path(part).unlink(missing_ok=True)
