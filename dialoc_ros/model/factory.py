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

"""Build a localizer model by ``config.arch``: the one place that knows every architecture."""

from __future__ import annotations

from dialoc_ros.model.base import TurnByTurn
from dialoc_ros.model.config import ModelConfig
from dialoc_ros.model.dialoc import DiaLoc
from dialoc_ros.model.lingunet import LingUNet

ARCHITECTURES = {'dialoc': DiaLoc, 'lingunet': LingUNet}


def build_model(config: ModelConfig) -> TurnByTurn:
    """Build the model named by ``config.arch`` ('dialoc' or 'lingunet')."""
    return ARCHITECTURES[config.arch](config)
