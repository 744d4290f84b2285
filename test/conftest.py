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

"""Shared fixtures: the hand-written WAY dataset that mirrors the real schema."""

from pathlib import Path
import shutil
from typing import Any

import pytest
from way_fixture import write_way_fixture


@pytest.fixture(scope='session')
def template(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """Write the fixture dataset once per session."""
    return write_way_fixture(tmp_path_factory.mktemp('template') / 'way')


@pytest.fixture
def way(template: dict[str, Any], tmp_path: Path) -> dict[str, Any]:
    """Give each test its own copy of the fixture dataset, free to corrupt."""
    root = tmp_path / 'way'
    shutil.copytree(template['root'], root)
    return {**template, 'root': root}


@pytest.fixture(scope='session')
def tiny_synth(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Generate a tiny synthetic benchmark once per session (seed 1)."""
    from dialoc_ros.data.synth.generate import generate, PRESETS

    root = tmp_path_factory.mktemp('synth') / 'tiny'
    generate(root, seed=1, config=PRESETS['tiny'], progress=False)
    return root


@pytest.fixture(scope='session')
def text_encoder():
    """Load the frozen MiniLM text encoder once per session."""
    from dialoc_ros.model.text import TextEncoder

    return TextEncoder()


@pytest.fixture(scope='session')
def tiny_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Save an untrained model of the test preset: the node's plumbing needs no skill."""
    import torch

    from dialoc_ros.model import checkpoint
    from dialoc_ros.model.factory import build_model
    from dialoc_ros.model.config import preset

    torch.manual_seed(0)
    config = preset('test')
    path = tmp_path_factory.mktemp('ckpt') / 'tiny.pt'
    checkpoint.save(path, build_model(config.model), config)
    return path


def pytest_configure(config: pytest.Config) -> None:
    """Register the markers of the copyright and xmllint checks (flake8's come with it)."""
    for name in ('copyright', 'xmllint'):
        config.addinivalue_line('markers', f'{name}: the ament {name} check')
