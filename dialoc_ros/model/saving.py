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

"""Torch files: written so that a killed run leaves none half-written, read with clear errors."""

from __future__ import annotations

import os
from pathlib import Path
import tempfile
from typing import Any

import torch

BUNDLED = Path(__file__).resolve().parents[1] / 'checkpoints' / 'dialoc_e_tiny_cpu.pt'


class CheckpointError(ValueError):
    """
    A checkpoint is missing, unreadable, or does not fit; the message names the file.

    ``reason`` is what is wrong without the file's name, for a caller that words its own line.
    """

    def __init__(self, message: str, reason: str | None = None):
        super().__init__(message)
        self.reason = message if reason is None else reason


def resolve(path: str | Path) -> Path:
    """Turn ``'default'`` into the bundled checkpoint; other paths are kept."""
    return BUNDLED if str(path) == 'default' else Path(path)


def write_atomic(path: Path, payload: Any) -> None:
    """
    ``torch.save`` ``payload`` to ``path`` through a temporary file, never half-written.

    The temporary file is this writer's own, so two processes writing the same file at once
    (two evaluations filling one text-feature cache) each finish, the last rename winning.
    """
    path = Path(path)
    handle, name = tempfile.mkstemp(dir=path.parent, prefix=f'{path.name}.', suffix='.tmp')
    os.close(handle)
    tmp = Path(name)
    try:
        torch.save(payload, tmp)
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)


def load_file(path: Path) -> Any:
    """Load a torch file (tensors and plain data only), or raise a CheckpointError."""
    if not path.is_file():
        hint = ' (the bundled checkpoint is missing: reinstall the package)' \
            if path == BUNDLED else ''
        raise CheckpointError(f'checkpoint {path}: file not found{hint}', 'file not found')
    try:
        # TorchVersion is a str subclass; early checkpoints stored it as is.
        with torch.serialization.safe_globals([torch.torch_version.TorchVersion]):
            return torch.load(path, map_location='cpu', weights_only=True)
    except Exception as e:  # torch raises several types for corrupt files
        reason = f'not a readable torch file ({e})'
        raise CheckpointError(f'checkpoint {path}: {reason}', reason) from None
