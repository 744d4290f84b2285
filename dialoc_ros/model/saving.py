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

"""Writing torch files so that a run killed mid-write never leaves a half-written one."""

from __future__ import annotations

import os
from pathlib import Path
import tempfile
from typing import Any

import torch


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
